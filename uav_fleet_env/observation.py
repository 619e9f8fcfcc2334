"""Observation and state layouts, built in one place so no API computes an index by hand.

Healths are clipped to [0, 1] (a failed component reads 0; the raw, possibly negative, value is in
the info); mission distances are divided by ``max_distance`` so every entry lies in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .core import ComponentLayout, DegradationParams, FleetSimulator, MissionParams

MISSION_FEATURES = ("upcoming_hover_distance", "upcoming_cruise_distance")


def state_dim(n_uavs: int, n_components: int) -> int:
    return n_uavs * n_components + len(MISSION_FEATURES)


def agent_obs_dim(n_uavs: int, n_components: int, observe_fleet: bool) -> int:
    own = n_components + len(MISSION_FEATURES)
    return own + n_uavs * n_components if observe_fleet else own


def fleet_state(
    health: np.ndarray, hover: np.ndarray, cruise: np.ndarray, max_distance: float
) -> np.ndarray:
    """(B, N*C + 2) float32: all healths UAV by UAV, then the upcoming hover and cruise."""
    b = health.shape[0]
    out = np.empty((b, health.shape[1] * health.shape[2] + 2), dtype=np.float32)
    out[:, :-2] = health.reshape(b, -1).clip(0.0, 1.0)  # (clipped in float64, as with out=)
    out[:, -2] = np.divide(hover, max_distance)
    out[:, -1] = np.divide(cruise, max_distance)
    return out


def agent_observations(
    health: np.ndarray,
    hover: np.ndarray,
    cruise: np.ndarray,
    max_distance: float,
    observe_fleet: bool,
) -> np.ndarray:
    """(B, N, obs_dim) float32: each UAV's own healths, the upcoming mission, [all healths]."""
    b, n, c = health.shape
    out = np.empty((b, n, agent_obs_dim(n, c, observe_fleet)), dtype=np.float32)
    out[:, :, :c] = health.clip(0.0, 1.0)  # (clipped in float64, as with out=)
    out[:, :, c] = np.divide(hover, max_distance)[:, None]
    out[:, :, c + 1] = np.divide(cruise, max_distance)[:, None]
    if observe_fleet:
        out[:, :, c + 2 :] = out[:, :, :c].reshape(b, 1, n * c)
    return out


@dataclass(frozen=True)
class FleetObservation:
    """What a policy sees before one mission, for a batch of ``B`` fleets.

    Fleets that are done (``active == False``) are frozen: a policy must still return a valid
    row for them (it is validated, then ignored by the simulator).
    """

    health: np.ndarray
    """(B, N, C) observed component healths, clipped to [0, 1] (1 = new, 0 = failed)."""
    hover: np.ndarray
    """(B,) hover distance of the upcoming mission, distance units."""
    cruise: np.ndarray
    """(B,) cruise distance of the upcoming mission, distance units."""
    active: np.ndarray
    """(B,) bool: the fleet is still flying."""
    mission: MissionParams
    """The published mission generator (distance range, cruise-fraction range)."""
    layout: ComponentLayout
    """Which component index is a hover/pusher bearing/coil."""
    degradation: DegradationParams
    """The published degradation model (population ranges), not the per-episode draws."""
    sim: FleetSimulator | None = None
    """The simulator itself: only handed to policies with ``privileged = True``."""

    @property
    def max_distance(self) -> float:
        """Upper end of the mission distance, distance units (scales the centralized state)."""
        return self.mission.max_distance

    @property
    def mean_cruise_fraction(self) -> float:
        """Mean cruise fraction of future missions (the range's midpoint: it is uniform)."""
        return float(np.mean(self.mission.cruise_fraction_range))

    @property
    def batch_size(self) -> int:
        return self.health.shape[0]

    @property
    def n_uavs(self) -> int:
        return self.health.shape[1]

    def state(self) -> np.ndarray:
        """(B, N*C + 2) float32 centralized state, exactly the env's ``state()``."""
        return fleet_state(self.health, self.hover, self.cruise, self.max_distance)


def fleet_observation(sim: FleetSimulator, privileged: bool = False) -> FleetObservation:
    """What a policy sees of ``sim`` before its next mission; the simulator only if privileged."""
    return FleetObservation(
        health=np.clip(sim.health, 0.0, 1.0),
        hover=sim.mission_hover,
        cruise=sim.mission_cruise,
        active=~sim.done,
        mission=sim.mission_params,
        layout=sim.layout,
        degradation=sim.degradation,
        sim=sim if privileged else None,
    )
