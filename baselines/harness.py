"""Paired evaluation of allocation policies through the batched simulator.

Every policy runs the same episode seeds (``episode_seeds(seed, episodes)``), and the simulator's
random streams never depend on the actions, so every policy meets the same initial fleets, hidden
parameters, missions and wear noise (common random numbers). Episode ``j`` is exactly
``uav_fleet_v0.parallel_env(...).reset(seed=episode_seeds(seed, episodes)[j])``. Paired
differences therefore cancel the episode-to-episode spread, and their intervals are far narrower
than those of the per-policy means.

**Metrics per episode.** ``missions``: successful missions before the first failure;
``missions_paper``: the paper's count, which adds the failing mission (``missions + 1``, except
for truncated episodes, which have no failing mission); ``distance``: distance of the successful
missions (the paper's objective); the ``(uav, component)`` that crossed 0 first.

**Truncation.** An episode still flying after ``max_cycles`` missions is cut there
(:data:`DEFAULT_MAX_CYCLES`, far above the ~50-350 missions fleets of 4-12 UAVs last): it
counts ``max_cycles`` successful missions, no failing one, and is reported in ``truncated``.

Every allocation a policy returns is validated (:func:`uav_fleet_env.allocation.check_allocation`
plus the batch shape): NaN, inf, negative entries, a wrong length or rows not summing to 1 raise
``ValueError`` naming the policy and the problem.

>>> from baselines.harness import evaluate
>>> r = evaluate(["equal", "proportional"], n_uavs=4, max_distance=200, episodes=20, seed=0)
>>> rec = r.paired_records()[0]
>>> rec["policy"], rec["vs"], rec["diff_mean"] < 0
('equal', 'proportional', True)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uav_fleet_env.allocation import check_allocation
from uav_fleet_env.batched import FleetBatch, v0_fleets
from uav_fleet_env.core import DegradationParams, FleetSimulator, MissionParams, episode_seeds
from uav_fleet_env.core.maintenance import MaintainedFleets, MaintenanceParams
from uav_fleet_env.observation import FleetObservation, fleet_observation

from .availability import AvailabilityObservation, FleetPolicy
from .bound import BOUND, renewal_bound
from .outcomes import AVAILABILITY_FIELDS, AvailabilityMetrics, EpisodeMetrics
from .policy import Policy
from .registry import make_fleet_policy, make_policies
from .stats import Summary, mean_ci, paired_ci

DEFAULT_MAX_CYCLES = 10_000
"""Missions after which an episode is truncated (see the module docstring)."""
DEFAULT_BATCH_SIZE = 1000
"""Episodes stepped at once; results do not depend on it (policies act row by row)."""
EPISODE_RESULT_BYTES = 33
"""Memory one policy's :class:`EpisodeMetrics` take per episode (int64, bool, float64, 2 int64)."""
MAX_RESULT_BYTES = 4 * 2**30
"""Per-episode results (and seeds) :func:`evaluate` may hold; more is refused up front instead of
failing hours later with the machine out of memory. Paired statistics need every episode's
outcome of every policy, so a larger study is several calls with different seeds."""

Progress = Callable[[int], None]
"""Called with the number of episodes a policy has just finished (for progress bars)."""


def checked_act(policy: Policy, obs: FleetObservation, who: str) -> np.ndarray:
    """``policy.act(obs)`` validated as (B, N) rows on the simplex; ``ValueError`` otherwise."""
    try:
        raw = policy.act(obs)
    except ValueError as e:
        raise ValueError(f"{who} failed to act: {e}") from e
    alloc = check_allocation(raw, obs.n_uavs, who=who)
    if alloc.shape != (obs.batch_size, obs.n_uavs):
        raise ValueError(
            f"{who} returned an allocation of shape {alloc.shape}; expected "
            f"({obs.batch_size}, {obs.n_uavs}): one row per fleet of the batch"
        )
    return alloc


FleetFactory = Callable[[int], FleetBatch[FleetSimulator]]
"""``make_fleets(k)``: a :class:`~uav_fleet_env.batched.FleetBatch` of ``k`` slots, one per
episode, with the evaluation's env configuration and ``max_cycles = max_cycles``."""


def fleet_factory(
    n_uavs: int,
    max_distance: float | None,
    *,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    degradation: DegradationParams | dict | None = None,
    mission: MissionParams | dict | None = None,
    n_hover_motors: int = 4,
) -> FleetFactory:
    """The batched env every evaluation steps, validated once here."""
    kwargs: dict[str, Any] = dict(
        n_uavs=n_uavs,
        max_cycles=max_cycles,
        max_distance=max_distance,
        n_hover_motors=n_hover_motors,
        degradation=degradation,
        mission=mission,
    )
    v0_fleets(1, **kwargs)
    return lambda k: v0_fleets(k, **kwargs)


def run_policy(
    policy: Policy,
    make_fleets: FleetFactory,
    seeds: Sequence[int] | np.ndarray,
    *,
    batch_size: int = DEFAULT_BATCH_SIZE,
    who: str | None = None,
    progress: Progress | None = None,
    on_mission: Callable[[FleetSimulator, np.ndarray], None] | None = None,
) -> EpisodeMetrics:
    """Run ``policy`` on one episode per seed, ``batch_size`` episodes at a time, each chunk in
    one batched env without auto-reset: a fleet whose episode ended stays frozen (its rows are
    still validated, then ignored) until the chunk's last episode ends or is truncated.

    ``on_mission(sim, allocation)``, if given, is called before every mission (for traces).
    """
    who = who or f"policy {policy.name!r}"
    parts = []
    for start in range(0, len(seeds), batch_size):
        chunk = [int(s) for s in seeds[start : start + batch_size]]
        fleets = make_fleets(len(chunk))
        sim = fleets.sim
        fleets.reset(seed=chunk)
        policy.reset(len(chunk), sim.n_uavs)
        distance = np.zeros(len(chunk))
        failed_at = np.full((len(chunk), 2), -1)
        for _ in range(fleets.max_cycles):
            if sim.done.all():
                break
            alloc = checked_act(policy, fleet_observation(sim, policy.privileged), who)
            if on_mission is not None:
                on_mission(sim, alloc)
            out, _, _ = fleets.step(alloc)
            distance += out.reward
            failed_at[out.terminated] = out.first_failure[out.terminated]
        failed = sim.terminated.copy()
        parts.append(
            EpisodeMetrics(
                missions=sim.missions_flown - failed,
                failed=failed,
                distance=distance,
                failed_uav=failed_at[:, 0],
                failed_component=failed_at[:, 1],
            )
        )
        if progress is not None:
            progress(len(chunk))
    return EpisodeMetrics.concatenate(parts)


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _ci(s: Summary) -> list[float | None]:
    return [_json_float(s.ci95[0]), _json_float(s.ci95[1])]


@dataclass
class EvaluationResult:
    """All policies' per-episode metrics for one (fleet size, max distance) configuration."""

    n_uavs: int
    max_distance: float
    seed: int
    episodes: int
    max_cycles: int
    component_names: tuple[str, ...]
    metrics: dict[str, EpisodeMetrics] = field(default_factory=dict)
    privileged: dict[str, bool] = field(default_factory=dict)

    @property
    def policies(self) -> list[str]:
        return list(self.metrics)

    def summary(self, policy: str, metric: str = "missions") -> Summary:
        """Mean, std and 95 % t interval of ``metric`` (an :class:`EpisodeMetrics` field)."""
        return mean_ci(getattr(self._get(policy), metric))

    def paired(self, policy: str, vs: str, metric: str = "missions") -> Summary:
        """Mean paired difference ``policy - vs`` over the same episodes, with its 95 % interval."""
        return paired_ci(getattr(self._get(policy), metric), getattr(self._get(vs), metric))

    def failure_shares(self, policy: str) -> np.ndarray:
        """(C,) fraction of failed episodes whose first failure was each component."""
        m = self._get(policy)
        counts = np.bincount(m.failed_component[m.failed], minlength=len(self.component_names))
        return counts / max(int(m.failed.sum()), 1)

    def _get(self, policy: str) -> EpisodeMetrics:
        if policy not in self.metrics:
            raise KeyError(f"no policy {policy!r} in this result; it has {self.policies}")
        return self.metrics[policy]

    def _key(self) -> dict[str, Any]:
        return {"n_uavs": self.n_uavs, "max_distance": self.max_distance}

    def results_records(self) -> list[dict[str, Any]]:
        """One JSON-ready record per policy (the ``"results"`` list of the CLI's file)."""
        out = []
        for name, m in self.metrics.items():
            s, sp, sd = (mean_ci(x) for x in (m.missions, m.missions_paper, m.distance))
            shares = self.failure_shares(name)
            out.append(
                {
                    **self._key(),
                    "policy": name,
                    "privileged": self.privileged.get(name, False),
                    "episodes": s.n,
                    "missions_mean": s.mean,
                    "missions_std": _json_float(s.std),
                    "missions_ci95": _ci(s),
                    "missions_paper_mean": sp.mean,
                    "missions_paper_ci95": _ci(sp),
                    "distance_mean": sd.mean,
                    "distance_std": _json_float(sd.std),
                    "distance_ci95": _ci(sd),
                    "truncated": int(m.truncated.sum()),
                    "first_failure_share": {
                        c: float(v) for c, v in zip(self.component_names, shares, strict=True)
                    },
                }
            )
        return out

    def paired_records(self) -> list[dict[str, Any]]:
        """One record per ordered pair of policies: ``policy - vs`` in successful missions."""
        out = []
        for a in self.metrics:
            for b in self.metrics:
                if a == b:
                    continue
                d = self.paired(a, b)
                out.append(
                    {
                        **self._key(),
                        "policy": a,
                        "vs": b,
                        "episodes": d.n,
                        "diff_mean": d.mean,
                        "diff_std": _json_float(d.std),
                        "diff_ci95": _ci(d),
                    }
                )
        return out


def _check_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name}={value!r} must be an integer >= {minimum}")
    return int(value)


def _as_policies(policies: Mapping[str, Policy] | Iterable[str]) -> dict[str, Policy]:
    if isinstance(policies, Mapping):
        named = dict(policies)
    elif isinstance(policies, str):
        raise TypeError("policies must be a dict of name -> Policy or a list of names, not a str")
    else:
        named = make_policies(policies)
    if not named:
        raise ValueError("evaluate needs at least one policy")
    for name, p in named.items():
        if not callable(getattr(p, "act", None)) or not callable(getattr(p, "reset", None)):
            raise TypeError(
                f"policy {name!r} is a {type(p).__name__}: it needs act(obs) and "
                "reset(batch, n_uavs) (subclass baselines.Policy, or wrap a function in "
                "baselines.StatePolicy)"
            )
    return named


def evaluate(
    policies: Mapping[str, Policy] | Iterable[str],
    n_uavs: int,
    max_distance: float,
    episodes: int,
    seed: int,
    *,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    batch_size: int = DEFAULT_BATCH_SIZE,
    degradation: DegradationParams | dict | None = None,
    mission: MissionParams | dict | None = None,
    n_hover_motors: int = 4,
    progress: Progress | None = None,
) -> EvaluationResult:
    """Run every policy on the same ``episodes`` episode seeds derived from ``seed``.

    Args:
        policies: ``{name: Policy}`` (any object with ``act``/``reset``, e.g. a
            :class:`~baselines.policy.StatePolicy` around a trained agent) or registry names.
        n_uavs: UAVs per fleet (>= 1).
        max_distance: upper end of the mission distance, distance units (the paper: 200, 100).
        episodes: paired episodes per policy (>= 1).
        seed: root seed; episode ``j`` uses ``episode_seeds(seed, episodes)[j]``.
        max_cycles: truncation (see the module docstring).
        batch_size: episodes stepped at once (memory/speed only).
        degradation, mission: model parameters as for the env (``max_distance`` wins).
        n_hover_motors: hover motors per UAV.
        progress: called with the episodes finished after each batch of each policy.
    """
    named = _as_policies(policies)
    n_uavs = _check_int("n_uavs", n_uavs)
    episodes = _check_int("episodes", episodes)
    max_cycles = _check_int("max_cycles", max_cycles)
    batch_size = _check_int("batch_size", batch_size)
    seed = _check_int("seed", seed, minimum=0)
    make_fleets = fleet_factory(
        n_uavs,
        max_distance,
        max_cycles=max_cycles,
        degradation=degradation,
        mission=mission,
        n_hover_motors=n_hover_motors,
    )
    sim = make_fleets(1).sim
    need = episodes * (4 + len(named) * EPISODE_RESULT_BYTES)
    if need > MAX_RESULT_BYTES:
        raise ValueError(
            f"episodes={episodes} with {len(named)} policies would hold {need / 2**30:.1f} GiB of "
            f"per-episode results (limit {MAX_RESULT_BYTES / 2**30:.0f} GiB, "
            "baselines.harness.MAX_RESULT_BYTES); evaluate fewer episodes per call, e.g. several "
            "calls with different seeds"
        )
    # The same seeds as episode_seeds(seed, episodes), kept as uint32: a list of Python ints
    # costs 36 bytes an episode (3.6 GB at 1e8 episodes) before any episode runs.
    seeds = np.random.SeedSequence(seed).generate_state(episodes)
    result = EvaluationResult(
        n_uavs=n_uavs,
        max_distance=float(sim.mission_params.max_distance),
        seed=seed,
        episodes=episodes,
        max_cycles=max_cycles,
        component_names=sim.layout.names,
    )
    for name, policy in named.items():
        result.metrics[name] = run_policy(
            policy,
            make_fleets,
            seeds,
            batch_size=batch_size,
            who=f"policy {name!r}",
            progress=progress,
        )
        result.privileged[name] = bool(getattr(policy, "privileged", False))
    return result


@dataclass
class HealthTrace:
    """One episode, mission by mission."""

    health: np.ndarray
    """(T + 1, N, C) raw healths before each mission and after the last (negative = failed)."""
    allocation: np.ndarray
    """(T, N) the allocation of each mission."""
    failed_uav: int
    failed_component: int
    component_names: tuple[str, ...]

    @property
    def missions(self) -> int:
        """Missions flown, the failing one included."""
        return self.allocation.shape[0]


def trace_episode(
    policy: Policy,
    n_uavs: int,
    max_distance: float,
    seed: int,
    episode: int = 0,
    *,
    episodes: int | None = None,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    **sim_kwargs: Any,
) -> HealthTrace:
    """Health trajectories of episode ``episode`` of ``evaluate(..., seed=seed)``.

    ``episodes`` is the evaluation's episode count (episode seeds depend on it only through
    their number: ``episode_seeds(seed, n)[j]`` is the same for every ``n > j``).
    """
    n = (episode + 1) if episodes is None else _check_int("episodes", episodes)
    if not 0 <= episode < n:
        raise ValueError(f"episode={episode} must lie in [0, {n})")
    kwargs = {k: sim_kwargs.pop(k) for k in ("n_hover_motors", "degradation", "mission")
              if k in sim_kwargs}  # fmt: skip
    if sim_kwargs:
        raise TypeError(f"trace_episode got unknown keyword argument(s) {sorted(sim_kwargs)}")
    make = fleet_factory(
        _check_int("n_uavs", n_uavs), max_distance, max_cycles=max_cycles, **kwargs
    )
    fleets = make(1)
    healths, allocs = [], []

    def record(s: FleetSimulator, alloc: np.ndarray) -> None:
        healths.append(s.health[0].copy())
        allocs.append(alloc[0].copy())

    m = run_policy(policy, lambda _: fleets, [episode_seeds(seed, n)[episode]], on_mission=record)
    sim = fleets.sim
    healths.append(sim.health[0].copy())
    return HealthTrace(
        health=np.stack(healths),
        allocation=np.stack(allocs),
        failed_uav=int(m.failed_uav[0]),
        failed_component=int(m.failed_component[0]),
        component_names=sim.layout.names,
    )


# -- the harness of uav_fleet_v1 ----------------------------------------------------------------
def run_fleet_policy(
    policy: FleetPolicy,
    n_uavs: int,
    params: MaintenanceParams,
    seeds: np.ndarray,
    degradation: DegradationParams | None = None,
    mission: MissionParams | None = None,
) -> AvailabilityMetrics:
    """Every episode of ``seeds`` (one batch) flown by ``policy`` to its end."""
    sim = MaintainedFleets(n_uavs, params, degradation=degradation, mission=mission)
    b = len(seeds)
    sim.reset([int(s) for s in seeds])
    policy.reset(b, n_uavs)
    totals = {k: np.zeros(b) for k in ("ret", "mission", "repair", "maint", "up", "demand")}
    failures = np.zeros(b, dtype=np.int64)
    maint = np.zeros(b, dtype=np.int64)
    missions = np.zeros(b, dtype=np.int64)
    spent, decisions = 0.0, 0
    while not sim.done.all():
        live = ~sim.done
        obs = AvailabilityObservation.of(sim)
        t0 = time.perf_counter()
        weights, requests = policy.act(obs)
        spent += time.perf_counter() - t0
        decisions += 1
        totals["up"] += np.where(live, obs.up.mean(axis=1), 0.0)
        out = sim.step(np.asarray(weights, dtype=float), np.asarray(requests, dtype=bool))
        act = out.active
        totals["ret"] += np.where(act, out.reward, 0.0)
        totals["demand"] += np.where(act, out.distance, 0.0)
        totals["mission"] += np.where(act, out.mission_reward, 0.0)
        totals["repair"] += np.where(act, out.repair_costs, 0.0)
        totals["maint"] += np.where(act, out.maintenance_costs, 0.0)
        failures += (out.failed & act[:, None]).sum(axis=1)
        maint += (out.maintenance_started & act[:, None]).sum(axis=1)
        missions += act
    return AvailabilityMetrics(
        ret=totals["ret"],
        mission_reward=totals["mission"],
        repair_costs=totals["repair"],
        maintenance_costs=totals["maint"],
        failures=failures,
        maintenance=maint,
        availability=totals["up"] / np.maximum(missions, 1),
        missions=missions,
        demand=totals["demand"],
        seconds=spent,
        decisions=decisions * b,
    )


def evaluate_availability(
    policies: Mapping[str, FleetPolicy | str] | list[str],
    n_uavs: int,
    params: MaintenanceParams,
    episodes: int,
    seed: int,
    batch: int = 250,
    mission: MissionParams | None = None,
    progress: Callable[[str], object] | None = None,
) -> dict[str, AvailabilityMetrics]:
    """Every policy on the same ``episodes`` episodes of ``seed`` (``episode_seeds``), in the
    order given; the name :data:`~baselines.bound.BOUND` (or a value ``"bound"``) is the upper
    bound of those episodes, read off their hidden state and future (PRIVILEGED,
    :func:`~baselines.bound.renewal_bound`). ``progress(name)`` after each policy (a long
    evaluation says where it is)."""
    if not isinstance(policies, Mapping):
        policies = {name: name if name == BOUND else make_fleet_policy(name) for name in policies}
    seeds = np.asarray(episode_seeds(seed, episodes), dtype=np.uint32)
    out: dict[str, AvailabilityMetrics] = {}
    for name, policy in policies.items():
        if isinstance(policy, str):
            if policy != BOUND:
                raise ValueError(
                    f"policy {name!r} is the string {policy!r}: a name stands for the upper "
                    f"bound only ({BOUND!r}); pass a FleetPolicy (baselines.registry."
                    "make_fleet_policy) for a registry name"
                )
            out[name] = renewal_bound(n_uavs, params, seeds, mission=mission)
        else:
            parts = [
                run_fleet_policy(policy, n_uavs, params, seeds[i : i + batch], mission=mission)
                for i in range(0, episodes, batch)
            ]
            arrays = {
                f: np.concatenate([getattr(p, f) for p in parts]) for f in AVAILABILITY_FIELDS
            }
            out[name] = AvailabilityMetrics(
                **arrays,
                seconds=sum(p.seconds for p in parts),
                decisions=sum(p.decisions for p in parts),
            )
        if progress is not None:
            progress(name)
    return out


def summary_records(results: Mapping[str, AvailabilityMetrics]) -> list[dict[str, Any]]:
    """Mean and 95 % CI per policy of every per-episode total."""
    rows = []
    for name, m in results.items():
        row: dict[str, Any] = {"policy": name, "episodes": len(m.ret)}
        for f in (*AVAILABILITY_FIELDS, "controllable_cost"):
            s = mean_ci(getattr(m, f))
            row[f"{f}_mean"], row[f"{f}_ci95"] = s.mean, list(s.ci95)
        row["seconds_per_decision"] = m.seconds_per_decision
        rows.append(row)
    return rows


def paired(a: AvailabilityMetrics, b: AvailabilityMetrics) -> Summary:
    """Paired difference of the returns ``a - b`` on the same episodes, with its 95 % CI."""
    return paired_ci(a.ret, b.ret)
