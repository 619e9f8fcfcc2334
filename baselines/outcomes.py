"""What the harness keeps of every episode a policy flies: :class:`EpisodeMetrics` for
``uav_fleet_v0`` (missions until the first failure), :class:`AvailabilityMetrics` for
``uav_fleet_v1`` (returns, costs, failures, visits). Their own module, so that what produces them
besides the harness (the upper bound, :mod:`baselines.bound`) does not import the harness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class EpisodeMetrics:
    """Per-episode outcomes of one policy, each array of length ``episodes``."""

    missions: np.ndarray
    """int: successful missions."""
    failed: np.ndarray
    """bool: the episode ended with a failure (False: truncated at ``max_cycles``)."""
    distance: np.ndarray
    """float: distance of the successful missions, distance units."""
    failed_uav: np.ndarray
    """int: the UAV whose component crossed 0 first, -1 if truncated."""
    failed_component: np.ndarray
    """int: that component's index, -1 if truncated."""

    @property
    def missions_paper(self) -> np.ndarray:
        """The paper's count: env steps including the failing mission."""
        return self.missions + self.failed

    @property
    def truncated(self) -> np.ndarray:
        return ~self.failed

    @staticmethod
    def concatenate(parts: list[EpisodeMetrics]) -> EpisodeMetrics:
        return EpisodeMetrics(
            *(np.concatenate([getattr(p, k) for p in parts]) for k in EpisodeMetrics._fields())
        )

    @staticmethod
    def _fields() -> tuple[str, ...]:
        return ("missions", "failed", "distance", "failed_uav", "failed_component")


@dataclass
class AvailabilityMetrics:
    """Per-episode totals of one policy (arrays ``(episodes,)``)."""

    ret: np.ndarray
    mission_reward: np.ndarray
    repair_costs: np.ndarray
    maintenance_costs: np.ndarray
    failures: np.ndarray
    maintenance: np.ndarray
    availability: np.ndarray
    """Mean share of the fleet up over the episode's missions."""
    missions: np.ndarray
    demand: np.ndarray
    """The distance of the episode's missions (the same for every policy, common random
    numbers, where episodes last the horizon; under ``attrition`` an episode ends with its
    fleet)."""
    seconds: float = 0.0
    decisions: int = 0

    @property
    def seconds_per_decision(self) -> float:
        return self.seconds / max(self.decisions, 1)

    @property
    def controllable_cost(self) -> np.ndarray:
        """(episodes,) what the policy's decisions cost: the distance of the missions not
        flown (lost to failures, downtime and the range cap) plus the repair and maintenance
        costs, ``demand - ret``."""
        return self.demand - self.ret


AVAILABILITY_FIELDS = (
    "ret",
    "mission_reward",
    "repair_costs",
    "maintenance_costs",
    "failures",
    "maintenance",
    "availability",
    "missions",
    "demand",
)
"""The per-episode arrays of :class:`AvailabilityMetrics`."""
