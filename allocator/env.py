"""The batched fleet as the allocator sees it: :class:`~uav_fleet_env.batched.FleetBatch` with the
allocator's feature memory and action mapping (``allocator.features``) wrapped around it.

One ``step(action)`` maps the policy's simplex actions to allocations (directly, or as a residual
on the prior), flies one mission in every fleet, folds it into the feature memory, and starts new
episodes where one ended (auto-reset, as Gymnasium's ``SameStep``). Episode seeds come from the
caller (``next_seeds``) so the trainer keeps one stream of training episodes, apart from its
agent's and its evaluation's streams.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from allocator.features import FeatureConfig, FleetFeatures
from uav_fleet_env.batched import FleetBatch

SeedSource = Callable[[int], list[np.random.SeedSequence]]
"""``next_seeds(n)``: seeds of the next ``n`` episodes to start."""


@dataclass
class AllocatorStep:
    """What one step of every fleet gave."""

    obs: np.ndarray
    """(B, obs_dim) float32 features to act on next (a new episode's first where one ended)."""
    reward: np.ndarray
    """(B,) distance of each completed mission, 0 for a failed one (unscaled)."""
    terminated: np.ndarray
    """(B,) bool: the mission failed a component."""
    truncated: np.ndarray
    """(B,) bool: the episode reached ``max_cycles`` missions without failing."""
    final_obs: np.ndarray
    """(B, obs_dim) the features after the mission, before any reset: the transition's next
    observation (a truncated episode bootstraps from it)."""
    ended: np.ndarray
    """(k,) int: the slots whose episode ended this step (and were reset)."""
    missions: np.ndarray
    """(k,) int: successful missions of each ended episode."""


class AllocatorEnv:
    """``num_envs`` fleets of ``features.n_uavs`` UAVs seen through the allocator's features."""

    def __init__(
        self, features: FeatureConfig, num_envs: int, max_cycles: int, next_seeds: SeedSource
    ) -> None:
        n_uavs, max_distance = features.fleet
        self.fleets = FleetBatch(
            num_envs,
            n_uavs,
            max_cycles=max_cycles,
            max_distance=max_distance,
            n_hover_motors=features.n_hover_motors,
            degradation=None,
            mission=None,
        )
        self.features = FleetFeatures(features, self.fleets.sim.degradation)
        self._next_seeds = next_seeds

    @property
    def num_envs(self) -> int:
        return self.fleets.num_envs

    def reset(self) -> np.ndarray:
        """Start an episode in every slot; return its (B, obs_dim) features."""
        self.fleets.reset(seed=self._next_seeds(self.num_envs))
        self.features.reset(self.fleets.observation())
        return self.features.observe(self.fleets.observation())

    def observe(self) -> np.ndarray:
        """(B, obs_dim) features of the fleets as they are (a second call gives the same)."""
        return self.features.observe(self.fleets.observation())

    def step(self, action: np.ndarray) -> AllocatorStep:
        fleets, sim = self.fleets, self.fleets.sim
        alloc = self.features.allocation(action)
        hover, cruise = sim.mission_hover.copy(), sim.mission_cruise.copy()
        out, terminated, truncated = fleets.step(alloc)
        self.features.record(alloc, hover, cruise)
        final_obs = self.features.observe(fleets.observation())
        ended = np.flatnonzero(terminated | truncated)
        missions = sim.missions_completed[ended].copy()
        obs = final_obs
        if ended.size:
            fleets.reset_slots(ended, self._next_seeds(ended.size))
            self.features.reset(fleets.observation(), ended)
            # Features of every slot again (as a fresh observe would give): the memory of the
            # slots that go on has already folded this mission in, so theirs do not change.
            obs = self.features.observe(fleets.observation())
        return AllocatorStep(obs, out.reward, terminated, truncated, final_obs, ended, missions)

    def state_dict(self) -> dict:
        return {"fleets": self.fleets.state_dict(), "features": self.features.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.fleets.load_state_dict(state["fleets"])
        self.features.load_state_dict(state["features"])
