"""What every learner script of the MARL benchmark shares: the scenarios, the adapters that put a
trained library policy into the paired harness, the normalised score, the cell record and the
command line.

Every learner is evaluated by the project's harness, never by the library's own evaluation: v0
cells by :func:`baselines.harness.evaluate`, v1 cells by
:func:`baselines.harness.evaluate_availability`, on the episodes of ``--eval-seed`` (0 by
default: the seed of ``results/baselines.json`` and ``results/v1_calibration.json``), next to the
two policies that fix the score's scale on those very episodes. So the learner meets the same
initial fleets, hidden parameters, missions and wear noise as every baseline (common random
numbers), and its score and its paired differences are exact comparisons.

**Normalised score** of a policy on a scenario: ``(m - m_zero) / (m_one - m_zero)`` with ``m`` its
mean metric over the evaluation episodes, ``zero`` the equal split (``equal``; v1:
``equal+rtf``, equal shares and run to failure) and ``one`` the privileged reference (``oracle``;
v1 ``maintenance``: ``oracle+life10``, the calibration's ceiling, which reads the hidden state
and is not a bound: docs/availability.md; v1 ``prescriptive``: the upper bound ``bound``,
:mod:`baselines.bound`, which no policy's mean exceeds). The metric is successful missions per
episode on v0 and the return (distance flown on completed missions minus repair and
maintenance costs) on v1.

**Action encoding** (``--action-encoding``, every learner): ``weight`` is the env's default, a share
weight in ``Box(0, 1)`` (all weights 0: the equal split); ``logit`` is the env's
``action_encoding="logit"``, a share logit in ``Box(-5, 5)`` whose softmax over the UAVs that fly
is the allocation (:mod:`uav_fleet_env.allocation`). The adapters clip the learner's action to the
Box it trained on and decode it as the env does.

This module imports no learning library: the scripts hand it plain functions ``observations ->
actions`` (numpy in, numpy out), so it runs, and is tested, in the core environment.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import math
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.availability import AvailabilityObservation, FleetPolicy
from baselines.bound import BOUND
from baselines.harness import AvailabilityMetrics, evaluate, evaluate_availability
from baselines.policy import Policy
from baselines.registry import DEFAULT_POLICIES, default_policies, make_fleet_policy, make_policies
from baselines.results_io import write_file
from baselines.stats import mean_ci, paired_ci
from uav_fleet_env.allocation import (
    ACTION_ENCODINGS,
    actions_to_weights,
    share_bounds,
    weights_to_allocation,
)
from uav_fleet_env.core.maintenance import MaintenanceParams, scenario_params
from uav_fleet_env.observation import (
    FleetObservation,
    agent_observations,
    maintained_agent_observations,
    maintained_state,
)

MAX_DISTANCE = 200.0
"""Upper end of the mission distance in every cell (the README's tables)."""
V0_TRAIN_MAX_CYCLES = 1000
"""v0's default truncation (fleets of 4-8 UAVs fail after ~50-110 missions: never reached)."""
DEFAULT_EVAL_EPISODES = 1000
DEFAULT_EVAL_SEED = 0
RECORD_VERSION = 2
"""2: ``config["action_encoding"]`` and ``share_weights`` with the Box's bounds (``at_low``,
``at_high``; version 1 had weights only, ``at_0``, ``at_1``)."""
DEFAULT_ACTION_ENCODING = "weight"
"""The learners' default ``--action-encoding``: the env's. ``logit`` did not help IPPO on v0-n4
(docs/marl_benchmark.md: its logits drift to the Box's lower corner, the equal split again)."""

ActFn = Callable[[np.ndarray], np.ndarray]
"""``(K, obs_dim) float32 -> (K, action_dim)``: a trained policy's deterministic action."""


@dataclass(frozen=True)
class Scenario:
    """One column group of the table: an env, a fleet size and (v1) a scenario."""

    name: str
    env: str
    """``uav_fleet_v0`` or ``uav_fleet_v1``."""
    n_uavs: int
    v1_scenario: str | None = None

    @property
    def is_v1(self) -> bool:
        return self.env == "uav_fleet_v1"

    @property
    def metric(self) -> str:
        """What a cell reports: ``missions`` (v0) or ``return`` (v1)."""
        return "return" if self.is_v1 else "missions"

    @property
    def params(self) -> MaintenanceParams:
        if self.v1_scenario is None:
            raise ValueError(f"{self.name} is a uav_fleet_v0 scenario: it has no v1 parameters")
        return scenario_params(self.v1_scenario)

    @property
    def zero(self) -> str:
        """The policy whose score is 0."""
        return "equal+rtf" if self.is_v1 else "equal"

    @property
    def one(self) -> str:
        """The privileged policy (or, where the scenario has one, the upper bound) whose score is
        1: the bound where the scenario's baselines hold it (``prescriptive``)."""
        if self.is_v1:
            return BOUND if BOUND in self.baselines() else "oracle+life10"
        return "oracle"

    def baselines(self) -> list[str]:
        """Every baseline the table shows for this scenario (the committed results' lists)."""
        if self.is_v1:
            assert self.v1_scenario is not None
            return default_policies(self.v1_scenario, self.params.preventive)
        return list(DEFAULT_POLICIES)

    def policies(self, names: Sequence[str]) -> dict[str, Any]:
        """The baselines ``names`` as the harness flies them (v1: fleet policies, the bound
        by its name: :func:`_per_episode` reads it off the episodes)."""
        if self.is_v1:
            return {n: BOUND if n == BOUND else make_fleet_policy(n) for n in names}
        return make_policies(list(names))

    def env_kwargs(self, **extra: Any) -> dict[str, Any]:
        """Keyword arguments of ``uav_fleet_v0/_v1.parallel_env`` for training."""
        kw: dict[str, Any] = {"n_uavs": self.n_uavs, "max_distance": MAX_DISTANCE}
        if self.is_v1:
            # "mask": a fixed agent set that ends together, which every library here can drive
            # (docs/integrations.md, "agent_death"); a down UAV observes it is down.
            kw |= {"scenario": self.v1_scenario, "agent_death": "mask"}
        else:
            kw["max_cycles"] = V0_TRAIN_MAX_CYCLES
        return kw | extra

    def make_parallel_env(self, **extra: Any) -> Any:
        from uav_fleet_env import uav_fleet_v0, uav_fleet_v1

        module = uav_fleet_v1 if self.is_v1 else uav_fleet_v0
        return module.parallel_env(**self.env_kwargs(**extra))


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("v0-n4", "uav_fleet_v0", 4),
        Scenario("v0-n8", "uav_fleet_v0", 8),
        Scenario("v1-maintenance-n4", "uav_fleet_v1", 4, "maintenance"),
        Scenario("v1-maintenance-n8", "uav_fleet_v1", 8, "maintenance"),
        Scenario("v1-prescriptive-n8", "uav_fleet_v1", 8, "prescriptive"),
    )
}


def get_scenario(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {sorted(SCENARIOS)}")
    return SCENARIOS[name]


# -- observations the learners saw, rebuilt from the harness's batch ------------------------------
def v0_agent_observations(obs: FleetObservation) -> np.ndarray:
    """(B, N, C + 2) float32: every UAV's ``uav_fleet_v0`` observation (``observe_fleet=False``),
    exactly what the ParallelEnv and the native SB3 vec env give each agent."""
    return agent_observations(obs.health, obs.hover, obs.cruise, obs.max_distance, False)


class ActionStats:
    """How often the learner's deterministic share actions sit on the Box's bounds (``low``,
    ``high``): with weights, all at 0 is the env's equal split, all at 1 too (a policy can hide
    from its own exploration noise there, docs/marl_benchmark.md); with logits a bound is an
    extreme share."""

    def __init__(self, encoding: str = "weight") -> None:
        self.encoding = encoding
        self.bounds = share_bounds(encoding)
        self.n = self.low = self.high = 0
        self.total = 0.0

    def add(self, w: np.ndarray) -> None:
        self.n += w.size
        self.low += int(np.count_nonzero(w <= self.bounds[0]))
        self.high += int(np.count_nonzero(w >= self.bounds[1]))
        self.total += float(w.sum())

    def record(self) -> dict[str, Any]:
        n = max(self.n, 1)
        return {"encoding": self.encoding, "bounds": list(self.bounds), "weights": self.n,
                "at_low": self.low / n, "at_high": self.high / n,
                "mean": self.total / n}  # fmt: skip


def action_bounds(encoding: str, action_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of one agent's action: the share's Box, then (v1) the request's ``[0, 1]``."""
    lo, hi = share_bounds(encoding)
    return np.array([lo, 0.0][:action_dim]), np.array([hi, 1.0][:action_dim])


def _shared_actions(
    act: ActFn, obs: np.ndarray, action_dim: int, encoding: str = "weight"
) -> np.ndarray:
    """One shared policy on every agent of every fleet: (B, N, D) -> (B, N, action_dim),
    clipped to the action space (weights ``[0, 1]``, logits ``[-5, 5]``; the request ``[0, 1]``)
    as SB3, TorchRL and RLlib clip before the env."""
    b, n, d = obs.shape
    out = np.asarray(act(obs.reshape(b * n, d)), dtype=np.float64).reshape(b, n, action_dim)
    if not np.isfinite(out).all():
        raise ValueError("the learner returned NaN or inf actions")
    if encoding == "weight":
        return np.clip(out, 0.0, 1.0)
    return np.clip(out, *action_bounds(encoding, action_dim))


class SharedAgentPolicy(Policy):
    """A parameter-shared per-UAV policy (IPPO, MAPPO's actor) as a v0 harness policy: each UAV's
    share action from its own observation, decoded and normalised as the env does it."""

    def __init__(self, act: ActFn, name: str, encoding: str = "weight") -> None:
        self.act_fn = act
        self.name = name
        self.encoding = encoding
        self.stats = ActionStats(encoding)

    def act(self, obs: FleetObservation) -> np.ndarray:
        w = _shared_actions(self.act_fn, v0_agent_observations(obs), 1, self.encoding)[..., 0]
        self.stats.add(w[obs.active])
        return weights_to_allocation(actions_to_weights(w, self.encoding))


class CentralPolicy(Policy):
    """A centralized controller (SAC on ``uav_fleet/UAVFleetAllocation-v0``): all share actions
    from the env's ``state()``, decoded and normalised as the env does it."""

    def __init__(self, act: ActFn, name: str, encoding: str = "weight") -> None:
        self.act_fn = act
        self.name = name
        self.encoding = encoding
        self.stats = ActionStats(encoding)

    def act(self, obs: FleetObservation) -> np.ndarray:
        w = np.asarray(self.act_fn(obs.state()), dtype=np.float64)
        if not np.isfinite(w).all():
            raise ValueError("the learner returned NaN or inf actions")
        w = np.clip(w, *share_bounds(self.encoding))
        self.stats.add(w[obs.active])
        return weights_to_allocation(actions_to_weights(w, self.encoding))


class _LearnedFleetPolicy(FleetPolicy):
    """A trained learner's act function as a v1 harness policy, with its share actions' stats."""

    def __init__(self, act: ActFn, name: str, encoding: str = "weight") -> None:
        self.act_fn = act
        self.name = name
        self.encoding = encoding
        self.stats = ActionStats(encoding)


class SharedAgentFleetPolicy(_LearnedFleetPolicy):
    """A parameter-shared per-UAV policy on ``uav_fleet_v1`` as a v1 harness policy: action
    ``[w, m]`` per UAV, ``w`` the share action (weight or logit, decoded as the env decodes it),
    a maintenance request iff ``m > 0.5``; the simulator ignores down UAVs' weights and requests
    and normalises over the UAVs that fly, as the env does."""

    def act(self, obs: AvailabilityObservation) -> tuple[np.ndarray, np.ndarray]:
        a = _shared_actions(self.act_fn, maintained_agent_observations(obs.sim), 2, self.encoding)
        self.stats.add(a[~obs.sim.done][..., 0])
        return actions_to_weights(a[..., 0], self.encoding), a[..., 1] > 0.5


class CentralFleetPolicy(_LearnedFleetPolicy):
    """A centralized controller on ``uav_fleet/MaintainedFleetAllocation-v0`` (SAC) as a v1 harness
    policy: the flat action ``[w_0..w_{N-1}, m_0..m_{N-1}]`` from the fleet's ``state()``, the
    share actions decoded as the env decodes them, a request iff ``m_i > 0.5``."""

    def act(self, obs: AvailabilityObservation) -> tuple[np.ndarray, np.ndarray]:
        state = maintained_state(obs.sim)
        n = obs.sim.up.shape[1]
        a = np.asarray(self.act_fn(state), dtype=np.float64).reshape(len(state), 2, n)
        if not np.isfinite(a).all():
            raise ValueError("the learner returned NaN or inf actions")
        w = np.clip(a[:, 0], *share_bounds(self.encoding))
        self.stats.add(w[~obs.sim.done])
        return actions_to_weights(w, self.encoding), np.clip(a[:, 1], 0.0, 1.0) > 0.5


# -- evaluation and score -------------------------------------------------------------------------
def normalised_score(value: float, zero: float, one: float) -> float:
    """``(value - zero) / (one - zero)``: 0 for the equal split, 1 for the privileged policy."""
    if not math.isfinite(one - zero) or one == zero:
        raise ValueError(f"no scale: the reference policies score {zero!r} and {one!r}")
    return (value - zero) / (one - zero)


def _summary(x: np.ndarray) -> dict[str, Any]:
    s = mean_ci(x)
    return {"mean": s.mean, "ci95": [_finite(s.ci95[0]), _finite(s.ci95[1])], "n": s.n}


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _per_episode(scenario: Scenario, policies: Mapping[str, Any], episodes: int, seed: int):
    """{name: per-episode metric} and {name: extra per-episode arrays} on the same episodes."""
    if scenario.is_v1:
        res: dict[str, AvailabilityMetrics] = evaluate_availability(
            dict(policies), scenario.n_uavs, scenario.params, episodes, seed
        )
        metric = {k: m.ret for k, m in res.items()}
        extra = {
            k: {
                "missions_flown": m.missions,
                "failures": m.failures,
                "maintenance": m.maintenance,
                "availability": m.availability,
            }
            for k, m in res.items()
        }
        return metric, extra
    r = evaluate(dict(policies), scenario.n_uavs, MAX_DISTANCE, episodes, seed)
    metric = {k: r.metrics[k].missions.astype(float) for k in r.policies}
    extra = {k: {"distance": r.metrics[k].distance} for k in r.policies}
    return metric, extra


def evaluate_policies(
    scenario: Scenario, policies: Mapping[str, Any], episodes: int, seed: int
) -> dict[str, Any]:
    """``policies`` (name -> harness policy) and the two reference policies on the same
    ``episodes`` episodes of ``seed``: each one's metric (mean, 95 % CI over episodes), score and
    paired difference to the reference policies."""
    if scenario.zero in policies or scenario.one in policies:
        named = dict(policies)
    else:
        refs = scenario.policies([scenario.zero, scenario.one])
        named = {**policies, **refs}
    t0 = time.perf_counter()
    metric, extra = _per_episode(scenario, named, episodes, seed)
    zero, one = float(metric[scenario.zero].mean()), float(metric[scenario.one].mean())
    out: dict[str, Any] = {}
    for name, x in metric.items():
        row: dict[str, Any] = {
            scenario.metric: _summary(x),
            "score": normalised_score(float(x.mean()), zero, one),
        }
        for ref in (scenario.zero, scenario.one):
            if ref != name:
                d = paired_ci(x, metric[ref])
                row[f"minus_{ref}"] = {"mean": d.mean, "ci95": [_finite(v) for v in d.ci95]}
        row |= {k: float(np.mean(v)) for k, v in extra[name].items()}
        stats = getattr(named[name], "stats", None)
        if isinstance(stats, ActionStats):
            row["share_weights"] = stats.record()
        out[name] = row
    return {
        "harness": "baselines.harness.evaluate_availability"
        if scenario.is_v1
        else "baselines.harness.evaluate",
        "episodes": episodes,
        "seed": seed,
        "metric": scenario.metric,
        "zero": scenario.zero,
        "one": scenario.one,
        "seconds": round(time.perf_counter() - t0, 2),
        "policies": out,
    }


# -- the cell record ------------------------------------------------------------------------------
def library_versions(*packages: str) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for p in ("numpy", "torch", "gymnasium", "pettingzoo", *packages):
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = None
    return out


def command_line(module: str, argv: Sequence[str] | None) -> str:
    """The command that reproduces the cell, relative to the repository root."""
    args = list(sys.argv[1:] if argv is None else argv)
    return shlex.join(["python", "-m", module, *args])


def cell_record(
    *,
    learner: str,
    library: str,
    scenario: Scenario,
    seed: int,
    env_steps: int,
    agent_steps: int,
    train_seconds: float,
    evaluation: dict[str, Any],
    command: str,
    config: dict[str, Any],
    observation: str,
    action: str,
    reward: str,
    versions: dict[str, str | None],
    notes: Sequence[str] = (),
) -> dict[str, Any]:
    """The JSON document of one (learner, scenario, seed) run."""
    me = evaluation["policies"][learner]
    return {
        "record_version": RECORD_VERSION,
        "learner": learner,
        "library": library,
        "scenario": scenario.name,
        "env": scenario.env,
        "n_uavs": scenario.n_uavs,
        "seed": seed,
        "env_steps": int(env_steps),
        "agent_steps": int(agent_steps),
        "train_seconds": round(train_seconds, 1),
        "eval_seconds": evaluation["seconds"],
        "metric": scenario.metric,
        "score": me["score"],
        f"{scenario.metric}_mean": me[scenario.metric]["mean"],
        f"{scenario.metric}_ci95": me[scenario.metric]["ci95"],
        "evaluation": evaluation,
        "observation": observation,
        "action": action,
        "reward": reward,
        "config": config,
        "command": command,
        "versions": versions,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "finished": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "notes": list(notes),
    }


def write_new(path: Path, doc: dict[str, Any]) -> None:
    """Write ``doc`` to ``path`` (parents made), refusing to replace a file: a cell's record is
    its measurement, and the table driver skips cells that have one."""
    try:
        write_file(path, json.dumps(doc, indent=2, allow_nan=False) + "\n", replace=False)
    except FileExistsError:
        raise FileExistsError(f"{path} exists; delete it to run the cell again") from None


# -- the command line -----------------------------------------------------------------------------
def learner_parser(
    description: str, default_steps: int, steps_help: str
) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--scenario", required=True, help=f"one of {sorted(SCENARIOS)}")
    p.add_argument("--seed", type=int, default=0, help="training seed, >= 0 (default 0)")
    p.add_argument(
        "--steps", type=int, default=default_steps, help=f"{steps_help} (default {default_steps})"
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=DEFAULT_EVAL_EPISODES,
        help=f"paired evaluation episodes, >= 1 (default {DEFAULT_EVAL_EPISODES})",
    )
    p.add_argument(
        "--eval-seed",
        type=int,
        default=DEFAULT_EVAL_SEED,
        help="the harness's root seed (default 0: the committed baselines' episodes)",
    )
    p.add_argument("--out", type=Path, required=True, help="the cell's JSON (must not exist)")
    p.add_argument(
        "--action-encoding",
        choices=ACTION_ENCODINGS,
        default=DEFAULT_ACTION_ENCODING,
        help="the envs' action_encoding: 'weight' (share weights in [0, 1], the env's default) or "
        f"'logit' (share logits in [-5, 5], softmax); default {DEFAULT_ACTION_ENCODING!r}",
    )
    return p


def action_description(encoding: str, distribution: str) -> str:
    """A cell record's ``action`` for a per-UAV learner."""
    lo, hi = share_bounds(encoding)
    share = (
        "share logit (softmax over the UAVs that fly)" if encoding == "logit" else "share weight"
    )
    return (
        f"{share} in [{lo:g}, {hi:g}] (v1: [{share.split(' (')[0]}, maintenance request > 0.5]), "
        f"{distribution}"
    )


def check_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> Scenario:
    """Validate the shared arguments before any training (``p.error`` exits with status 2)."""
    if args.scenario not in SCENARIOS:
        p.error(f"unknown --scenario {args.scenario!r}; choose one of {sorted(SCENARIOS)}")
    for name in ("steps", "episodes"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    for name in ("seed", "eval_seed"):
        if getattr(args, name) < 0:
            p.error(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    if args.out.exists():
        p.error(f"--out {args.out} exists; delete it to run the cell again")
    if args.out.suffix != ".json":
        p.error(f"--out {args.out} must be a .json file")
    return SCENARIOS[args.scenario]


class Stopwatch:
    def __init__(self) -> None:
        self.t0 = time.perf_counter()

    def seconds(self) -> float:
        return time.perf_counter() - self.t0


def summary_line(rec: dict[str, Any]) -> str:
    """One line about a finished cell (the scripts print it; the table driver echoes it)."""
    m = rec["metric"]
    return (
        f"{rec['learner']} {rec['scenario']} seed {rec['seed']}: score {rec['score']:.3f}, "
        f"{m} {rec[m + '_mean']:.2f}, {rec['env_steps']} env steps, {rec['train_seconds']} s"
    )
