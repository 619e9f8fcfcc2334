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

from allocator.features import FeatureConfig, FleetFeatures, uav_features
from uav_fleet_env.batched import v0_fleets
from uav_fleet_env.observation import FleetObservation, fleet_observation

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
        self.fleets = v0_fleets(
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
        self._residual = features.action == "residual"
        self.final_prior: np.ndarray | None = None

    def _observation(self) -> FleetObservation:
        return fleet_observation(self.fleets.sim)

    @property
    def num_envs(self) -> int:
        return self.fleets.num_envs

    def reset(self) -> np.ndarray:
        """Start an episode in every slot; return its (B, obs_dim) features."""
        self.fleets.reset(seed=self._next_seeds(self.num_envs))
        self.features.reset(self._observation())
        return self.features.observe(self._observation())

    def observe(self) -> np.ndarray:
        """(B, obs_dim) features of the fleets as they are (a second call gives the same)."""
        return self.features.observe(self._observation())

    def step(self, action: np.ndarray) -> AllocatorStep:
        fleets, sim = self.fleets, self.fleets.sim
        alloc = self.features.allocation(action)
        hover, cruise = sim.mission_hover.copy(), sim.mission_cruise.copy()
        out, terminated, truncated = fleets.step(alloc)
        self.features.record(alloc, hover, cruise)
        final_obs = self.features.observe(self._observation())
        # the residual prior on final_obs (a reset below replaces it): the set view reads it
        self.final_prior = self.features.prior_shares.copy() if self._residual else None
        ended = np.flatnonzero(terminated | truncated)
        missions = sim.missions_completed[ended].copy()
        obs = final_obs
        if ended.size:
            fleets.reset_slots(ended, self._next_seeds(ended.size))
            self.features.reset(self._observation(), ended)
            # Features of every slot again (as a fresh observe would give): the memory of the
            # slots that go on has already folded this mission in, so theirs do not change.
            obs = self.features.observe(self._observation())
        return AllocatorStep(obs, out.reward, terminated, truncated, final_obs, ended, missions)

    def state_dict(self) -> dict:
        return {"fleets": self.fleets.state_dict(), "features": self.features.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.fleets.load_state_dict(state["fleets"])
        self.features.load_state_dict(state["features"])


def slot_counts(n_uavs_list: tuple[int, ...] | list[int], num_envs: int) -> list[int]:
    """Fleet slots per size: ``num_envs`` split as evenly as possible over ``n_uavs_list``, the
    first sizes taking the remainder; a ``ValueError`` names a split that cannot be made."""
    if not n_uavs_list or min(n_uavs_list) < 1:
        raise ValueError(f"n_uavs_list must be non-empty, each >= 1, got {n_uavs_list}")
    if num_envs < len(n_uavs_list):
        raise ValueError(
            f"num_envs={num_envs} cannot give each of the {len(n_uavs_list)} fleet sizes a slot"
        )
    base, extra = divmod(num_envs, len(n_uavs_list))
    return [base + (i < extra) for i in range(len(n_uavs_list))]


class SetAllocatorEnv:
    """Fleets of several sizes at once, seen one row per UAV (the set allocator's view).

    The ``num_envs`` fleet slots are split as evenly as possible over ``n_uavs_list`` (the first
    sizes get the remainder), one :class:`AllocatorEnv` per size. Observations are
    ``(B, N_max, uav_dim)`` (``allocator.features.uav_features``) with the rows past a fleet's
    size all zero, their up flag included; actions are ``(B, N_max)`` with zero past the size.
    Slot order: the sizes in the order given, each size's fleets in order.
    """

    def __init__(
        self, features: FeatureConfig, n_uavs_list: tuple[int, ...], num_envs: int,
        max_cycles: int, next_seeds: SeedSource,
    ) -> None:  # fmt: skip
        counts = slot_counts(n_uavs_list, num_envs)
        self.n_uavs_list = tuple(n_uavs_list)
        self.n_max = max(n_uavs_list)
        self.groups = [
            AllocatorEnv(features.for_fleet(n), count, max_cycles, next_seeds)
            for n, count in zip(n_uavs_list, counts, strict=True)
        ]
        self.uav_dim = features.uav_dim
        self._starts = np.cumsum([0, *counts])

    @property
    def num_envs(self) -> int:
        return int(self._starts[-1])

    @property
    def sizes(self) -> np.ndarray:
        """(B,) the fleet size of each slot."""
        return np.repeat(self.n_uavs_list, np.diff(self._starts))

    def _view(self, g: int, flat: np.ndarray, prior: np.ndarray | None) -> np.ndarray:
        config = self.groups[g].features.config
        out = np.zeros((flat.shape[0], self.n_max, self.uav_dim), np.float32)
        out[:, : config.size] = uav_features(flat, config, prior)
        return out

    def _prior(self, g: int) -> np.ndarray | None:
        f = self.groups[g].features
        return f.prior_shares if f.config.action == "residual" else None

    def reset(self) -> np.ndarray:
        return np.concatenate(
            [self._view(g, env.reset(), self._prior(g)) for g, env in enumerate(self.groups)]
        )

    def observe(self) -> np.ndarray:
        return np.concatenate(
            [self._view(g, env.observe(), self._prior(g)) for g, env in enumerate(self.groups)]
        )

    def step(self, action: np.ndarray) -> AllocatorStep:
        action = np.asarray(action)
        if action.shape != (self.num_envs, self.n_max):
            raise ValueError(
                f"actions must have shape {(self.num_envs, self.n_max)}, got {action.shape}"
            )
        steps = []
        for g, env in enumerate(self.groups):
            a = action[self._starts[g] : self._starts[g + 1], : env.features.n_uavs]
            t = env.step(a)
            final = self._view(g, t.final_obs, env.final_prior)
            steps.append((t, final, self._view(g, t.obs, self._prior(g))))
        return AllocatorStep(
            obs=np.concatenate([o for _, _, o in steps]),
            reward=np.concatenate([t.reward for t, _, _ in steps]),
            terminated=np.concatenate([t.terminated for t, _, _ in steps]),
            truncated=np.concatenate([t.truncated for t, _, _ in steps]),
            final_obs=np.concatenate([f for _, f, _ in steps]),
            ended=np.concatenate([t.ended + self._starts[g] for g, (t, _, _) in enumerate(steps)]),
            missions=np.concatenate([t.missions for t, _, _ in steps]),
        )

    def state_dict(self) -> dict:
        return {"groups": [env.state_dict() for env in self.groups]}

    def load_state_dict(self, state: dict) -> None:
        for env, s in zip(self.groups, state["groups"], strict=True):
            env.load_state_dict(s)
