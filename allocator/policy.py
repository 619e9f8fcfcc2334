"""A trained allocator as a deployable policy: observation features + the actor, deterministic.

``AllocatorPolicy`` keeps the per-episode feature memory (the observed wear history) and returns
the Dirichlet mean (or the family's deterministic action) as the allocation.
"""

from __future__ import annotations

import os

import numpy as np

from allocator.features import FeatureConfig, FleetFeatures
from allocator.sac import SACAgent
from baselines.policies import FleetObservation, Policy


class AllocatorPolicy(Policy):
    """Allocations from a trained agent for a batch of fleets (deterministic by default).

    A ``baselines.Policy``: the paired harness evaluates it exactly like every baseline.
    """

    name = "allocator"
    privileged = False

    def __init__(self, agent: SACAgent, features: FeatureConfig, deterministic: bool = True):
        if agent.act_dim != features.n_uavs:
            raise ValueError(
                f"agent allocates over {agent.act_dim} UAVs but the features are for "
                f"{features.n_uavs}"
            )
        if agent.obs_dim != features.obs_dim:
            raise ValueError(
                f"agent expects {agent.obs_dim} features, config gives {features.obs_dim}"
            )
        self.agent = agent
        self.feature_config = features
        self.features = FleetFeatures(features)
        self.deterministic = deterministic
        self.n_uavs = features.n_uavs
        self._fresh = True  # the feature memory starts from the first observed healths

    @classmethod
    def from_checkpoint(
        cls, path: str | os.PathLike, fleet_size: int | None = None
    ) -> AllocatorPolicy:
        from allocator.checkpoint import load_policy

        agent, features, _ = load_policy(path)
        if fleet_size is not None and fleet_size != features.n_uavs:
            raise ValueError(
                f"checkpoint {path} is for a fleet of {features.n_uavs} UAVs, not {fleet_size}"
            )
        return cls(agent, features)

    def reset(self, batch: int, n_uavs: int) -> None:
        if n_uavs != self.n_uavs:
            raise ValueError(f"allocator trained for {self.n_uavs} UAVs asked to fly {n_uavs}")
        self._fresh = True  # the feature memory starts from the first observed healths

    def act(self, obs: FleetObservation) -> np.ndarray:
        """(B, N) allocation for the upcoming mission of every fleet."""
        if self._fresh:
            self.features.reset(obs)
            self._fresh = False
        features = self.agent.scaling.obs(self.features.observe(obs))
        action = self.agent.act(features, deterministic=self.deterministic)
        alloc = action.astype(np.float64)
        alloc /= alloc.sum(axis=1, keepdims=True)
        self.features.record(alloc * obs.active[:, None], obs.hover, obs.cruise)
        return alloc


def paired_evaluation(agent: SACAgent, features: FeatureConfig, episodes: int, seed: int) -> dict:
    """The deterministic allocator against ``proportional`` on the same episodes (harness)."""
    from baselines.harness import evaluate
    from baselines.policies import make_policy

    policy = AllocatorPolicy(agent, features)
    result = evaluate(
        {"allocator": policy, "proportional": make_policy("proportional")},
        fleet_size=features.n_uavs,
        max_distance=features.max_distance,
        episodes=episodes,
        seed=seed,
    )
    mine, theirs = result.summary("allocator"), result.summary("proportional")
    diff = result.paired("allocator", "proportional")
    return {
        "allocator_missions_mean": mine.mean,
        "proportional_missions_mean": theirs.mean,
        "diff_mean": diff.mean,
        "diff_ci95_lo": diff.ci95[0],
        "diff_ci95_hi": diff.ci95[1],
    }
