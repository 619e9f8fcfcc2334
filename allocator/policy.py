"""A trained allocator as a deployable policy: observation features + the actor, deterministic.

``AllocatorPolicy`` keeps the per-episode feature memory (the observed wear history) and turns
the family's deterministic action (the Dirichlet mean) into the allocation: the action itself
(direct) or its reweighting of a baseline's allocation (residual, ``allocator.features``).
``FleetController`` drives a ``uav_fleet_v0`` ParallelEnv with it. Both load a checkpoint file
(``from_checkpoint``) or a pretrained allocator shipped with the package by name
(``from_pretrained("uav_fleet_v0-n4")``, from any working directory; ``allocator.pretrained``).
The allocator is the centralized policy of Sahin, Gürsoy and Schuller, "Prescriptive Dirichlet
Task Allocation Policy with Deep Reinforcement Learning" (the Dirichlet SAC of section 3.4, on
the UAV fleet task of section 4.3); ``docs/allocator.md`` documents our version.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from allocator.features import FeatureConfig, FleetFeatures
from allocator.sac import SACAgent
from baselines.policy import Policy
from uav_fleet_env.core import DegradationParams
from uav_fleet_env.observation import FleetObservation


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
        from allocator import pretrained
        from allocator.checkpoint import load_policy

        stem = Path(path).name.removesuffix(pretrained.SUFFIX)
        if not Path(path).exists() and stem in pretrained.available():
            raise FileNotFoundError(
                f"checkpoint not found: {path}; {stem!r} is a pretrained allocator: load it by "
                f"name with from_pretrained({stem!r}), from any directory"
            )
        agent, features, _ = load_policy(path)
        if fleet_size is not None and fleet_size != features.n_uavs:
            raise ValueError(
                f"checkpoint {path} is for a fleet of {features.n_uavs} UAVs, not {fleet_size}"
            )
        return cls(agent, features)

    @classmethod
    def from_pretrained(cls, name: str, fleet_size: int | None = None) -> AllocatorPolicy:
        """A pretrained allocator shipped with the package, by name (``"uav_fleet_v0-n4"``).

        ``allocator.pretrained.available()`` lists the names; an unknown one raises
        ``ValueError`` naming the closest and all available ones.
        """
        from allocator import pretrained

        with pretrained.checkpoint(name) as path:
            return cls.from_checkpoint(path, fleet_size)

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
        alloc = self.features.allocation(action)
        self.features.record(alloc * obs.active[:, None], obs.hover, obs.cruise)
        return alloc


def paired_evaluation(agent: SACAgent, features: FeatureConfig, episodes: int, seed: int) -> dict:
    """The deterministic allocator against ``proportional`` on the same episodes (harness)."""
    from baselines.harness import evaluate
    from baselines.registry import make_policy

    policy = AllocatorPolicy(agent, features)
    fleet_size, max_distance = features.fleet
    result = evaluate(
        {"allocator": policy, "proportional": make_policy("proportional")},
        fleet_size=fleet_size,
        max_distance=max_distance,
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


class FleetController:
    """A trained allocator as the centralized controller of a ``uav_fleet_v0`` ParallelEnv.

    Reads only ``env.state()`` (every component's health and the upcoming mission), keeps the
    allocator's observed-wear memory across the episode and hands each UAV agent its share::

        env = uav_fleet_v0.parallel_env(n_uavs=4)
        controller = FleetController.from_pretrained("uav_fleet_v0-n4", env)
        env.reset(seed=0)
        while env.agents:
            env.step(controller(env))

    ``FleetController(path, env)`` takes a checkpoint file (or an ``AllocatorPolicy``) instead.
    Call it once per step: each call records its allocation as flown. The memory restarts by
    itself at the first mission of an episode (``env.num_moves == 0``).
    """

    def __init__(self, policy: AllocatorPolicy | str | os.PathLike, env) -> None:
        if not isinstance(policy, AllocatorPolicy):
            policy = AllocatorPolicy.from_checkpoint(policy)
        sim = env.unwrapped.sim
        if sim.n_uavs != policy.n_uavs:
            raise ValueError(f"the allocator is for {policy.n_uavs} UAVs, the env has {sim.n_uavs}")
        if sim.layout.n_hover_motors != policy.feature_config.n_hover_motors:
            raise ValueError(
                f"the allocator is for UAVs with {policy.feature_config.n_hover_motors} hover "
                f"motors, the env's have {sim.layout.n_hover_motors}"
            )
        if sim.degradation != DegradationParams():
            raise ValueError(
                "the allocator was trained on the published degradation model; the env uses "
                f"another one ({sim.degradation})"
            )
        trained, flown = policy.feature_config.max_distance, sim.mission_params.max_distance
        if trained != flown:
            raise ValueError(
                f"the allocator was trained at max_distance={trained}, env has {flown}"
            )
        self.policy = policy
        self._sim = sim
        # Published configuration only (the model's ranges and the layout), no hidden draws.
        self._mission, self._layout, self._degradation = (
            sim.mission_params,
            sim.layout,
            sim.degradation,
        )

    @classmethod
    def from_pretrained(cls, name: str, env) -> FleetController:
        """The controller of ``env`` flying the pretrained allocator ``name`` (any cwd)."""
        return cls(AllocatorPolicy.from_pretrained(name), env)

    def __call__(self, env) -> dict[str, np.ndarray]:
        """``{agent: share}`` actions for the env's upcoming mission."""
        if env.unwrapped.sim is not self._sim:
            raise ValueError("the controller was built for another env: make one per env")
        try:  # before the first reset the env has no episode: no state, no mission count
            state = np.asarray(env.state(), np.float64)
            moves = env.unwrapped.num_moves
        except (RuntimeError, AttributeError) as err:
            raise RuntimeError(
                "the env has no episode yet: reset the env first (env.reset())"
            ) from err
        if not env.unwrapped.agents:  # an allocation now would be recorded as flown
            raise RuntimeError("the env's episode has ended: reset the env first (env.reset())")
        if moves == 0:
            self.policy.reset(1, self.policy.n_uavs)
        n, max_distance = self.policy.n_uavs, self._mission.max_distance
        obs = FleetObservation(
            health=state[:-2].reshape(1, n, -1),
            hover=state[-2:-1] * max_distance,
            cruise=state[-1:] * max_distance,
            active=np.ones(1, bool),
            mission=self._mission,
            layout=self._layout,
            degradation=self._degradation,
        )
        alloc = self.policy.act(obs)[0]
        return {a: np.array([alloc[i]], np.float32) for i, a in enumerate(env.possible_agents)}
