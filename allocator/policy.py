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

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from allocator.features import (
    FeatureConfig,
    FleetFeatures,
    prognostic_features,
    scenario_columns,
    uav_features,
)
from allocator.maintained import MaintenanceHeadPolicy, check_scenario, residual_prior
from allocator.sac import SACAgent
from allocator.set_sac import SetSACAgent
from baselines.availability import (
    AvailabilityObservation,
    ComposedPolicy,
    FleetPolicy,
    RenewingWearFilter,
    flown_distance,
    flying_uavs,
)
from baselines.policy import Policy
from baselines.registry import make_fleet_policy
from uav_fleet_env.core import DegradationParams
from uav_fleet_env.core.maintenance import MaintainedFleets
from uav_fleet_env.observation import FleetObservation, fleet_state

Acting = Any
"""What flies: a :class:`SACAgent` or :class:`SetSACAgent` (training), or a
:class:`ShippedActor` (loaded): each has a ``kind`` ("mlp": ``obs_dim``, ``act_dim``; "set":
``uav_dim``, ``maintenance``), a ``scaling`` and ``act(obs, deterministic)``."""


class AllocatorPolicy(Policy):
    """Allocations from a trained agent for a batch of fleets (deterministic by default).

    A ``baselines.Policy``: the paired harness evaluates it exactly like every baseline.
    ``scenario``: the ``uav_fleet_v1`` scenario a maintenance head was trained on (its
    checkpoint's, set by :meth:`from_checkpoint`; :class:`FleetController` checks an env
    against it; None: not known, not checked).
    """

    name = "allocator"
    privileged = False

    def __init__(
        self, agent: Acting, features: FeatureConfig, deterministic: bool = True,
        scenario: str | None = None,
    ):  # fmt: skip
        self.scenario = scenario
        self.any_size = agent.kind == "set"
        self.maintenance = agent.kind == "set" and agent.maintenance is not None
        if agent.kind == "set":
            expect = features.uav_dim
            if self.maintenance:
                expect += scenario_columns(
                    scenario if scenario is not None else "maintenance",
                    features.action == "residual",
                )
            if agent.uav_dim != expect:
                raise ValueError(
                    f"set agent expects {agent.uav_dim} features per UAV, config gives {expect}"
                )
        elif agent.act_dim != features.n_uavs:
            raise ValueError(
                f"agent allocates over {agent.act_dim} UAVs but the features are for "
                f"{features.n_uavs}"
            )
        elif agent.obs_dim != features.obs_dim:
            raise ValueError(
                f"agent expects {agent.obs_dim} features, config gives {features.obs_dim}"
            )
        self.agent = agent
        self.feature_config = features
        self.features = FleetFeatures(features)
        self.deterministic = deterministic
        self.n_uavs: int = features.size
        self._fresh = True  # the feature memory starts from the first observed healths

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, n_uavs: int | None = None) -> AllocatorPolicy:
        from allocator import pretrained
        from allocator.checkpoint import load_actor

        stem = Path(path).name.removesuffix(pretrained.SUFFIX)
        if not Path(path).exists() and stem in pretrained.available():
            raise FileNotFoundError(
                f"checkpoint not found: {path}; {stem!r} is a pretrained allocator: load it by "
                f"name with from_pretrained({stem!r}), from any directory"
            )
        agent, features, train_cfg = load_actor(path)
        v1 = isinstance(train_cfg, dict) and train_cfg.get("env") == "uav_fleet_v1"
        scenario = train_cfg.get("scenario") if v1 else None
        if n_uavs is not None and n_uavs != features.n_uavs:
            if agent.kind != "set":
                raise ValueError(
                    f"checkpoint {path} is a fixed-size (arch mlp) allocator for a fleet of "
                    f"{features.n_uavs} UAVs, not {n_uavs}; only an arch 'set' allocator "
                    "flies any fleet size"
                )
            features = features.for_fleet(check_n_uavs(n_uavs))
        return cls(agent, features, scenario=scenario)

    @classmethod
    def from_pretrained(cls, name: str, n_uavs: int | None = None) -> AllocatorPolicy:
        """A pretrained allocator shipped with the package, by name (``"uav_fleet_v0-n4"``).

        ``allocator.pretrained.available()`` lists the names; an unknown one raises
        ``ValueError`` naming the closest and all available ones.
        """
        from allocator import pretrained

        with pretrained.checkpoint(name) as path:
            return cls.from_checkpoint(path, n_uavs)

    def resize(self, n_uavs: int) -> None:
        """Fly fleets of ``n_uavs`` from now on (a set allocator only; a fixed-size one refuses
        another size)."""
        if n_uavs == self.n_uavs:
            return
        if not self.any_size:
            raise ValueError(
                f"allocator trained for {self.n_uavs} UAVs (arch mlp, one fleet size) asked to "
                f"fly {n_uavs}; an arch 'set' allocator flies any size"
            )
        self.feature_config = self.feature_config.for_fleet(check_n_uavs(n_uavs))
        self.features = FleetFeatures(self.feature_config)
        self.n_uavs = n_uavs
        self._fresh = True

    def set_rows(self, remaining: np.ndarray, obs: FleetObservation, up: np.ndarray) -> np.ndarray:
        """(B, N, uav_dim) scaled set observations from estimated ``remaining`` distances
        (B, N, C) with only the UAVs ``up`` (B, N) to allocate (v1: the filter is the caller's)."""
        assert self.agent.kind == "set", "a set allocator's rows"
        extra, prior = prognostic_features(remaining, obs, self.feature_config, up)
        state = fleet_state(obs.health, obs.hover, obs.cruise, obs.mission.max_distance)
        flat = self.agent.scaling.obs(np.concatenate([state, extra.astype(np.float32)], axis=1))
        return uav_features(flat, self.feature_config, prior, up)

    def reset(self, batch: int, n_uavs: int) -> None:
        self.resize(n_uavs)
        self._fresh = True  # the feature memory starts from the first observed healths

    def act(self, obs: FleetObservation) -> np.ndarray:
        """(B, N) allocation for the upcoming mission of every fleet."""
        if self.maintenance:
            raise ValueError(
                "this allocator was trained on uav_fleet_v1 with a maintenance head: its rows "
                "read the hangar and the episode's horizon, which uav_fleet_v0 does not have; "
                "fly it on uav_fleet_v1 (FleetController, allocator.maintained)"
            )
        if self._fresh:
            self.features.reset(obs)
            self._fresh = False
        features = self.agent.scaling.obs(self.features.observe(obs))
        if self.agent.kind == "set":
            residual = self.feature_config.action == "residual"
            prior = self.features.prior_shares if residual else None
            features = uav_features(features, self.feature_config, prior)
        action = self.agent.act(features, deterministic=self.deterministic)
        alloc = self.features.allocation(action)
        self.features.record(alloc * obs.active[:, None], obs.hover, obs.cruise)
        return alloc


def check_n_uavs(n_uavs: int) -> int:
    """``n_uavs`` if it is an integer >= 1, else a ``ValueError`` that says so."""
    if isinstance(n_uavs, bool) or not isinstance(n_uavs, int | np.integer) or n_uavs < 1:
        raise ValueError(f"a fleet needs at least one UAV: fleet size {n_uavs!r}")
    return int(n_uavs)


def paired_evaluation(
    agent: SACAgent | SetSACAgent, features: FeatureConfig, episodes: int, seed: int,
    n_uavs_list: tuple[int, ...] | None = None,
) -> dict:  # fmt: skip
    """The deterministic allocator against ``proportional`` on the same episodes (harness).

    With several ``n_uavs_list`` (a set allocator), the same episodes' seeds at every size and
    each size's figures as ``n<N>_...`` columns; the unprefixed ones are the means over the
    sizes (the selection score of ``best.pt``)."""
    from baselines.harness import evaluate
    from baselines.registry import make_policy

    sizes = n_uavs_list if n_uavs_list is not None else (features.size,)
    out: dict[str, float] = {}
    per_size = []
    for n in sizes:
        result = evaluate(
            {"allocator": AllocatorPolicy(agent, features.for_fleet(n)),
             "proportional": make_policy("proportional")},
            n_uavs=n, max_distance=features.fleet[1], episodes=episodes, seed=seed,
        )  # fmt: skip
        mine, theirs = result.summary("allocator"), result.summary("proportional")
        diff = result.paired("allocator", "proportional")
        row = {
            "allocator_missions_mean": mine.mean,
            "proportional_missions_mean": theirs.mean,
            "diff_mean": diff.mean,
            "diff_ci95_lo": diff.ci95[0],
            "diff_ci95_hi": diff.ci95[1],
        }
        per_size.append(row)
        if len(sizes) > 1:
            out.update({f"n{n}_{k}": v for k, v in row.items()})
    if len(sizes) == 1:
        return per_size[0]
    # CI bounds do not average; the mean row keeps only the means
    keys = ("allocator_missions_mean", "proportional_missions_mean", "diff_mean")
    means = {k: float(np.mean([r[k] for r in per_size])) for k in keys}
    return {**means, **out}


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

    An arch ``set`` allocator flies a fleet of any size, and a ``uav_fleet_v1`` env too: each
    agent in ``env.agents`` gets ``[share, maintenance request]``, the shares over the UAVs
    that fly the mission (:class:`SetFleetPolicy`, maintenance by ``rule``); one trained on
    ``uav_fleet_v1`` makes its own requests (``allocator.maintained.MaintenanceHeadPolicy``),
    on the settings it was trained for (``allocator.maintained.check_scenario``): an env whose
    horizon, hangar slots or presence of preventive maintenance differ from its scenario's is
    refused (its rows read them: a ``ValueError`` naming each, the checkpoint's value and the
    env's), one whose costs, repair or maintenance times or range differ flies with a
    ``UserWarning`` naming each (the rows do not read them; the policy was learned for the
    checkpoint's).
    """

    def __init__(
        self, policy: AllocatorPolicy | str | os.PathLike, env, rule: str = "life10"
    ) -> None:
        if not isinstance(policy, AllocatorPolicy):
            policy = AllocatorPolicy.from_checkpoint(policy)
        sim = env.unwrapped.sim
        self.v1 = isinstance(sim, MaintainedFleets) and not sim.params.failure_ends
        if self.v1 and not policy.any_size:
            raise ValueError(
                "a uav_fleet_v1 env needs an arch 'set' allocator (UAVs go down and come back); "
                "this one is a fixed-size MLP trained on uav_fleet_v0"
            )
        if policy.any_size:  # a set allocator flies the env's fleet, whatever its size
            policy.resize(sim.n_uavs)
        if sim.n_uavs != policy.n_uavs:
            raise ValueError(
                f"the allocator is for {policy.n_uavs} UAVs, the env has {sim.n_uavs} (arch mlp: "
                "one fleet size; an arch 'set' allocator flies any)"
            )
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
        if policy.maintenance and not self.v1:
            raise ValueError(
                "this allocator was trained on uav_fleet_v1 with a maintenance head: its rows "
                "read the hangar and the horizon, which a uav_fleet_v0 env does not have"
            )
        if policy.maintenance and self.v1 and policy.scenario is not None:
            check_scenario(policy.scenario, sim.params)
        self.policy = policy
        self.fleet_policy: FleetPolicy | None = None
        if self.v1:
            self.fleet_policy = (
                MaintenanceHeadPolicy(
                    policy.agent,  # type: ignore[arg-type]
                    policy.feature_config,
                    prior=residual_prior(policy.feature_config, policy.scenario),
                )
                if policy.maintenance
                else SetFleetPolicy(policy, rule)
            )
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
        if self.fleet_policy is not None:
            return self._v1_actions(env, moves)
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

    def _v1_actions(self, env, moves: int) -> dict[str, np.ndarray]:
        policy = self.fleet_policy
        assert policy is not None
        if moves == 0:
            policy.reset(1, self.policy.n_uavs)
        shares, maintain = policy.act(AvailabilityObservation.of(self._sim))
        index = {a: i for i, a in enumerate(env.possible_agents)}
        return {
            a: np.array([shares[0, index[a]], float(maintain[0, index[a]])], np.float32)
            for a in env.agents
        }


class SetFleetPolicy(FleetPolicy):
    """A set allocator flying ``uav_fleet_v1``: its shares over the UAVs that fly the upcoming
    mission, maintenance by a rule of :mod:`baselines.availability`.

    The allocator's features come from the renewing wear filter of the v1 baselines (a renewed
    part starts afresh) with the UAVs that are down or start maintenance masked out; the
    maintenance requests are those of ``wear_aware+<rule>`` (default ``life10``, the tuned rule
    of the ``maintenance`` scenario) on the same filter, so that against that baseline the
    paired difference is the allocation's alone. A fleet with no UAV to fly gets no shares.
    """

    privileged = False

    def __init__(self, policy: AllocatorPolicy, rule: str = "life10") -> None:
        if not policy.any_size:
            raise ValueError("uav_fleet_v1 needs an arch 'set' allocator (UAVs come and go)")
        composed = make_fleet_policy(f"wear_aware+{rule}")
        assert isinstance(composed, ComposedPolicy), "a rule name gives a composed policy"
        self.policy, self.rule = policy, composed
        self.name = f"set+{rule}"
        self._filter = RenewingWearFilter()

    def reset(self, batch: int, n_uavs: int) -> None:
        self.policy.resize(n_uavs)
        self.rule.reset(batch, n_uavs)
        self._filter.reset()

    def act(self, obs: AvailabilityObservation) -> tuple[np.ndarray, np.ndarray]:
        remaining = self._filter.remaining(obs)
        maintain = self.rule.maintenance(obs, remaining)
        flying = flying_uavs(maintain, obs)
        shares = np.zeros(flying.shape)
        some = np.asarray(flying.any(axis=1))
        if some.any():
            view = obs.v0_view()
            rows = self.policy.set_rows(remaining[some], _rows_of(view, some), flying[some])
            action = self.policy.agent.act(rows, deterministic=self.policy.deterministic)
            shares[some] = np.where(flying[some], action, 0.0)
        self._filter.record(flown_distance(shares, flying, obs), obs)
        return shares, maintain


def _rows_of(obs: FleetObservation, rows: np.ndarray) -> FleetObservation:
    """The fleets ``rows`` of a batch observation."""
    return dataclasses.replace(
        obs, health=obs.health[rows], hover=obs.hover[rows], cruise=obs.cruise[rows],
        active=obs.active[rows],
    )  # fmt: skip
