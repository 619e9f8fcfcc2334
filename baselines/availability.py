"""Baselines, ceilings and the paired harness of ``uav_fleet_v1`` (fleets whose availability
changes): an allocation rule over the UAVs that are up, paired with a maintenance rule.

A :class:`FleetPolicy` sees a batch of fleets (:class:`AvailabilityObservation`: healths, who is
up, the upcoming mission, the hangar) and returns share weights ``(B, N)`` and maintenance
requests ``(B, N)``; the simulator (:class:`uav_fleet_env.core.maintenance.MaintainedFleets`)
drops the weights of UAVs that do not fly and normalises the rest.

Allocation rules (over the UAVs that are up):

- ``equal``; ``proportional`` (to each UAV's weakest health); ``wear_aware`` (in proportion to
  each UAV's remaining distance estimated by v0's Kalman wear filter, restarted for the parts a
  renewal replaced: :class:`RenewingWearFilter`); ``stagger`` (in proportion to the *inverse*
  of that estimate: the UAV nearest its maintenance flies most, so that the fleet's remaining
  lives stay apart and maintenance visits come one at a time instead of all together);
- ``oracle`` and ``oracle_stagger``: PRIVILEGED CEILINGS, ``wear_aware`` and ``stagger`` on
  the true remaining distance (the hidden parameters); their maintenance rule reads the truth
  too.

Every allocation is water-filled under the range cap (:func:`range_filled`): a UAV flies at
most ``uav_range`` per mission, so where its share of the mission ``D`` would exceed
``uav_range / D`` the excess goes to the UAVs with slack instead of being lost (the wear-aware
ones give a UAV at most half of what its estimate says it has left); and the wear filter is
told what each UAV flew (:func:`flown_distance`).

Maintenance rules (requests are made for the most urgent UAVs only, as many as the hangar has
free slots; a request is never made for a UAV that is down):

- ``rtf``: run to failure (never request);
- ``health<h>``: request when a UAV's weakest component health is below ``h``;
- ``life<k>``: request when a UAV's remaining distance is below ``k`` of its missions at an
  average mission's equal share (the filter's estimate; the truth for ``oracle``);
- ``periodic<T>``: request after ``T`` missions flown since the UAV's last renewal.

Policies are named ``<allocation>+<maintenance>`` (``wear_aware+life10``, ``oracle+life10``),
see :func:`make_fleet_policy`; the privileged ones start with ``oracle``.
:func:`evaluate_availability` runs every policy on the same episodes
(common random numbers) and returns per-episode returns; paired differences and 95 % CIs come
from :mod:`baselines.stats` as for v0.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from uav_fleet_env.allocation import masked_allocation, water_fill
from uav_fleet_env.core import episode_seeds
from uav_fleet_env.core.maintenance import MaintainedFleets, MaintenanceParams
from uav_fleet_env.core.params import DegradationParams, MissionParams
from uav_fleet_env.observation import FleetObservation

from . import oracle
from .fluid import uav_capacity
from .stats import Summary, mean_ci, paired_ci
from .wear_filter import WearAwarePolicy


@dataclass
class AvailabilityObservation:
    """What a v1 policy sees of a batch of ``B`` fleets (arrays ``(B, ...)``)."""

    health: np.ndarray
    """(B, N, C) component healths (raw: a failed part below 0 until it is renewed)."""
    up: np.ndarray
    """(B, N) bool: the UAV flies the upcoming mission unless it starts maintenance."""
    hover: np.ndarray
    """(B,) hover distance of the upcoming mission."""
    cruise: np.ndarray
    """(B,) cruise distance of the upcoming mission."""
    free_slots: np.ndarray
    """(B,) hangar slots free for a maintenance request now."""
    renewals: np.ndarray
    """(B, N) renewals of each UAV so far."""
    missions_elapsed: np.ndarray
    """(B,) missions of the episode so far."""
    sim: MaintainedFleets
    """The simulator: its parameters are public; only privileged policies read its hidden state."""

    @classmethod
    def of(cls, sim: MaintainedFleets) -> AvailabilityObservation:
        hover, cruise = sim.upcoming_legs()
        occupied = sim.hangar_occupancy + sim.queue_length
        return cls(
            health=sim.health,
            up=sim.up,
            hover=hover,
            cruise=cruise,
            free_slots=np.maximum(sim.hangar_capacity - occupied, 0),
            renewals=np.array(sim.renewals),
            missions_elapsed=sim.missions_elapsed,
            sim=sim,
        )

    @property
    def down_for(self) -> np.ndarray:
        """(B, N) missions until back (0 if up, -1 if lost); computed when asked (it walks the
        hangar queue), no policy here needs it."""
        return self.sim.down_for()

    def v0_view(self) -> FleetObservation:
        """The same fleets as v0's :class:`FleetObservation` (for v0's filters)."""
        s = self.sim
        return FleetObservation(
            health=np.clip(self.health, 0.0, 1.0),
            hover=self.hover,
            cruise=self.cruise,
            active=np.ones(len(self.hover), dtype=bool),
            layout=s.layout,
            degradation=s.degradation,
            mission=s.mission_params,
        )


class FleetPolicy(ABC):
    """Share weights and maintenance requests for a batch of v1 fleets."""

    name: str = "policy"
    privileged: bool = False

    def reset(self, batch: int, n_uavs: int) -> None:  # noqa: B027 - optional hook
        """Forget previous episodes."""

    @abstractmethod
    def act(self, obs: AvailabilityObservation) -> tuple[np.ndarray, np.ndarray]:
        """((B, N) share weights, (B, N) bool maintenance requests)."""

    @property
    def wear_filter(self) -> RenewingWearFilter | None:
        """The wear filter behind this policy's estimates (None: it reads none)."""
        return None


# -- remaining distance: the filter's estimate, or the truth --------------------------------------
class RenewingWearFilter:
    """v0's per-component Kalman wear filter (:class:`~baselines.wear_filter.WearAwarePolicy`)
    restarted for every component whose health went up (a renewal replaced it): a new part has
    new hidden parameters, and its history says nothing about them."""

    def __init__(self) -> None:
        self._filter = WearAwarePolicy(lookahead_weight=0.0)
        self._last: np.ndarray | None = None

    def reset(self) -> None:
        self._filter = WearAwarePolicy(lookahead_weight=0.0)
        self._last = None

    def remaining(self, obs: AvailabilityObservation) -> np.ndarray:
        """(B, N, C) estimated remaining distance (updates the filter with the last mission)."""
        view = obs.v0_view()
        last, self._last = self._last, view.health.copy()
        f = self._filter._f
        if f is None or last is None or last.shape != view.health.shape:
            return self._filter.estimated_remaining(view)
        # The update ignores the renewed parts (their health went up: no wear to read), then
        # they start afresh: health 1, the published prior of a new part.
        renewed = view.health > last + 1e-12
        if renewed.any():
            fresh = self._filter._start(view, float(np.log(view.degradation.pre_onset_growth)))
            f.flown[renewed] = 0.0
            for name, value in vars(fresh).items():
                if name != "flown":
                    getattr(f, name)[renewed] = value[renewed]
        return self._filter.estimated_remaining(view)

    def record(self, flown: np.ndarray, obs: AvailabilityObservation) -> None:
        """(B, N) distance each UAV flew on the mission just decided (:func:`flown_distance`),
        split into hover and cruise at the mission's mix as the simulator flies it."""
        total = obs.hover + obs.cruise
        frac = np.divide(flown, total[:, None], out=np.zeros_like(flown), where=total[:, None] > 0)
        hover = frac * obs.hover[:, None]
        cruise = frac * obs.cruise[:, None]
        is_hover = obs.sim.layout.is_hover
        self._filter.record_flown(np.where(is_hover, hover[..., None], cruise[..., None]))

    def filter_state(self) -> dict[str, np.ndarray] | None:
        """The filter's arrays (``flown``: (B, N, C) the distance each component flew on the
        mission last recorded), or None before the first estimate."""
        return self._filter.filter_state()


def flying_uavs(requests: np.ndarray, obs: AvailabilityObservation) -> np.ndarray:
    """(B, N) bool: the UAVs that fly the upcoming mission given maintenance ``requests``
    (B, N): the up UAVs less the requests the simulator accepts (the up UAVs' in index order,
    up to the hangar's free slots; none where the scenario has no preventive maintenance)."""
    if not obs.sim.params.preventive:
        return obs.up
    asked = np.asarray(requests, bool) & obs.up
    return obs.up & ~(asked & (np.cumsum(asked, axis=1) <= obs.free_slots[:, None]))


def flown_distance(
    weights: np.ndarray, flying: np.ndarray, obs: AvailabilityObservation
) -> np.ndarray:
    """(B, N) distance each UAV flies of the upcoming mission with share ``weights`` when the
    UAVs ``flying`` fly: the simulator's normalisation over them, then its range cap
    ``min(a_i D, uav_range)``. What every wear filter must be told each UAV flew."""
    distance = (obs.hover + obs.cruise)[:, None]
    return np.minimum(masked_allocation(weights, flying) * distance, obs.sim.params.uav_range)


LIFE_MARGIN = 0.5
"""Where the range cap binds, a UAV takes at most this fraction of the distance its remaining
life estimate says it can still fly (:func:`range_filled`). Plain water-filling hands the
excess to every UAV with range slack, the one about to fail while it waits for the hangar
included, which cost ``wear_aware+life10`` failures at 4 UAVs on ``maintenance``; 0.5 and 0.25
removed them and 1.0 did not (a round value, compared on seed-0 episodes, not tuned further)."""


def range_filled(
    weights: np.ndarray,
    flying: np.ndarray,
    obs: AvailabilityObservation,
    remaining: np.ndarray | None = None,
) -> np.ndarray:
    """``weights`` (B, N) water-filled under the range cap where it binds: in those fleets the
    shares over the UAVs ``flying``, none above its cap while another has slack
    (:func:`~uav_fleet_env.allocation.water_fill`); every other fleet keeps ``weights`` bit for
    bit, so results where the cap never binds are unchanged. The cap is ``uav_range / D``,
    and with a (B, N, C) remaining-distance estimate ``remaining`` also :data:`LIFE_MARGIN` of
    the share of this mission each UAV can fly before it fails by that estimate; where the
    caps cannot carry the mission, every UAV flies its cap and the rest is lost."""
    uav_range = obs.sim.params.uav_range
    if math.isinf(uav_range):
        return weights
    distance = obs.hover + obs.cruise
    cap = np.divide(uav_range, distance, out=np.full(distance.shape, np.inf), where=distance > 0)
    share = masked_allocation(weights, flying)
    binds = (share > cap[:, None]).any(axis=1)
    if not binds.any():
        return weights
    caps = np.broadcast_to(cap[:, None], share.shape)
    if remaining is not None:
        hover_cap, cruise_cap = uav_capacity(remaining, obs.sim.layout)
        with np.errstate(divide="ignore", invalid="ignore"):
            life = np.minimum(
                np.where(obs.hover[:, None] > 0, hover_cap / obs.hover[:, None], np.inf),
                np.where(obs.cruise[:, None] > 0, cruise_cap / obs.cruise[:, None], np.inf),
            )
        caps = np.minimum(caps, np.maximum(LIFE_MARGIN * life, 1e-12))  # water_fill: caps > 0
    filled = water_fill(share, caps)
    # Caps that cannot carry the mission: the simulator would scale every share back up to the
    # mission, a life-capped UAV's too. The rest goes to the UAVs at their range instead (they
    # fly the range; the rest is lost), or, where none is, is flown under the range alone.
    short = 1.0 - filled.sum(axis=1, keepdims=True)
    if remaining is not None and (short > 1e-12).any():
        at_range = (filled > 0) & (caps >= cap[:, None])
        n_range = at_range.sum(axis=1, keepdims=True)
        lost = np.where(at_range, short / np.maximum(n_range, 1), 0.0)
        total = filled.sum(axis=1, keepdims=True)
        flown = water_fill(filled / np.where(total > 0, total, 1.0), cap[:, None])
        filled = np.where(short > 1e-12, np.where(n_range > 0, filled + lost, flown), filled)
    return np.where(binds[:, None], filled, weights)


def true_remaining(obs: AvailabilityObservation) -> np.ndarray:
    """(B, N, C) expected remaining distance from the hidden parameters (PRIVILEGED)."""
    return oracle.true_remaining(obs.sim)


def missions_left(remaining: np.ndarray, obs: AvailabilityObservation) -> np.ndarray:
    """(B, N) missions each UAV can still fly at an average mission's equal share among the
    UAVs that are up (the binding one of hover and cruise; the published mission means)."""
    hover_cap, cruise_cap = uav_capacity(remaining, obs.sim.layout)
    m = obs.sim.mission_params
    mean_d = 0.5 * (m.min_distance + m.max_distance)
    p = float(np.mean(m.cruise_fraction_range))
    n_up = np.maximum(obs.up.sum(axis=1), 1)
    h = (mean_d * (1 - p) / n_up)[:, None]
    c = (mean_d * p / n_up)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        by_hover = np.where(h > 0, hover_cap / h, np.inf)
        by_cruise = np.where(c > 0, cruise_cap / c, np.inf)
    return np.minimum(by_hover, by_cruise)


# -- the composed policy --------------------------------------------------------------------------
ALLOCATIONS = ("equal", "proportional", "wear_aware", "stagger", "oracle", "oracle_stagger")
_KNOB = r"([0-9]+(?:\.[0-9]+)?)"
_RULE = re.compile(rf"^(rtf|health|life|periodic){_KNOB}?$")


@dataclass
class ComposedPolicy(FleetPolicy):
    """An allocation rule over the up UAVs with a maintenance rule (module docstring)."""

    allocation: str
    rule: str
    knob: float = 0.0
    name: str = ""
    privileged: bool = False
    _filter: RenewingWearFilter = field(default_factory=RenewingWearFilter, repr=False)
    _since: np.ndarray | None = field(default=None, repr=False)
    _renewals: np.ndarray | None = field(default=None, repr=False)
    _remaining: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"unknown allocation {self.allocation!r}; one of {ALLOCATIONS}")
        self.privileged = self.allocation.startswith("oracle")
        knob = "" if self.rule == "rtf" else f"{self.knob:g}"
        self.name = self.name or f"{self.allocation}+{self.rule}{knob}"

    def reset(self, batch: int, n_uavs: int) -> None:
        self._filter.reset()
        self._since = np.zeros((batch, n_uavs), dtype=np.int64)
        self._renewals = None

    @property
    def wear_filter(self) -> RenewingWearFilter | None:
        return self._filter if self._needs_filter else None

    @property
    def _needs_filter(self) -> bool:
        return not self.privileged and (
            self.allocation in ("wear_aware", "stagger") or self.rule == "life"
        )

    def act(self, obs: AvailabilityObservation) -> tuple[np.ndarray, np.ndarray]:
        weights, maintain = self.decide(obs)
        return self.commit(weights, maintain, obs), maintain

    def decide(self, obs: AvailabilityObservation) -> tuple[np.ndarray, np.ndarray]:
        """The rule's (B, N) share weights, not yet range-filled, and its (B, N) requests
        (updates the filter with the last mission). :meth:`commit` the decision flown."""
        remaining: np.ndarray | None
        if self.privileged:
            remaining = true_remaining(obs)
        else:
            remaining = self._filter.remaining(obs) if self._needs_filter else None
        self._remaining = remaining
        return self._weights(obs, remaining), self.maintenance(obs, remaining)

    def commit(
        self, weights: np.ndarray, maintain: np.ndarray, obs: AvailabilityObservation
    ) -> np.ndarray:
        """The share weights to fly with requests ``maintain`` (:func:`range_filled`); the
        filter is told what each UAV flies of them. Once per decision, after :meth:`decide`."""
        flying = flying_uavs(maintain, obs)
        # the wear-aware allocations cap a UAV by its remaining life too (LIFE_MARGIN)
        life = None if self.allocation in ("equal", "proportional") else self._remaining
        weights = range_filled(weights, flying, obs, life)
        if self._needs_filter:
            self._filter.record(flown_distance(weights, flying, obs), obs)
        return weights

    def maintenance(self, obs: AvailabilityObservation, remaining: Any) -> np.ndarray:
        """(B, N) bool requests of this policy's rule, at most the hangar's free slots, most
        urgent first; ``remaining``: the (B, N, C) estimate the ``life`` rule reads (another
        allocation, e.g. a trained one, may pass its own filter's). Call once per decision:
        the ``periodic`` rule counts the calls."""
        return _most_urgent(self._urgency(obs, remaining), obs)

    def _filter_estimate(self) -> np.ndarray:
        """The remaining distance (B, N, C) the last ``act`` used."""
        if self._remaining is None:
            raise RuntimeError("no estimate: act() first, with a rule or allocation that uses one")
        return self._remaining

    def _weights(self, obs: AvailabilityObservation, remaining: Any) -> np.ndarray:
        if self.allocation == "equal":
            return np.ones(obs.up.shape)
        if self.allocation == "proportional":
            return np.maximum(obs.health.min(axis=2), 0.0) + 1e-12
        left = np.clip(missions_left(remaining, obs), 1e-3, 1e6)
        return 1.0 / left if self.allocation.endswith("stagger") else left

    def _urgency(self, obs: AvailabilityObservation, remaining: Any) -> np.ndarray:
        if self._renewals is not None and self._since is not None:
            renewed = obs.renewals > self._renewals
            self._since[renewed] = 0
        self._renewals = obs.renewals.copy()
        inf = np.full(obs.up.shape, np.inf)
        if self.rule == "rtf":
            urgency = inf
        elif self.rule == "health":
            weakest = obs.health.min(axis=2)
            urgency = np.where(weakest < self.knob, weakest, np.inf)
        elif self.rule == "life":
            left = missions_left(remaining, obs)
            urgency = np.where(left < self.knob, left, np.inf)
        else:  # periodic
            assert self._since is not None
            urgency = np.where(self._since >= self.knob, -self._since.astype(float), np.inf)
        if self._since is not None:
            self._since += obs.up
        return urgency


def _most_urgent(urgency: np.ndarray, obs: AvailabilityObservation) -> np.ndarray:
    """Requests for the most urgent up UAVs, no more than the hangar's free slots."""
    urgency = np.where(obs.up, urgency, np.inf)
    want = np.isfinite(urgency)
    if not want.any():
        return want
    rank = np.argsort(np.argsort(urgency, axis=1, kind="stable"), axis=1)
    return want & (rank < obs.free_slots[:, None])


PLANNERS = ("rollout", "oracle_rollout")
"""Rollout planners (:mod:`baselines.planner`), named ``rollout+life<k>``."""


def make_fleet_policy(name: str) -> FleetPolicy:
    """``<allocation>+<rule><knob>``, e.g. ``equal+rtf``, ``wear_aware+life10``,
    ``oracle+life10``, or a planner ``rollout+life10`` / ``oracle_rollout+life10``; a clear
    ``ValueError`` for anything else."""
    allocation, sep, rule = name.partition("+")
    if allocation in PLANNERS:
        m = re.match(rf"^life{_KNOB}$", rule)
        if m is None:
            raise ValueError(f"{name!r}: a planner is {allocation}+life<k> (its base policy)")
        from .planner import RolloutPolicy

        return RolloutPolicy(float(m.group(1)), privileged=allocation == "oracle_rollout")
    m = _RULE.match(rule) if sep else None
    if m is None or allocation not in ALLOCATIONS:
        raise ValueError(
            f"unknown v1 policy {name!r}: expected <allocation>+<rule><knob> with allocation in "
            f"{ALLOCATIONS} and rule rtf, health<h>, life<k> or periodic<T> (e.g. "
            "'wear_aware+life10')"
        )
    kind, knob = m.group(1), m.group(2) or ""
    if (kind == "rtf") != (knob == ""):
        raise ValueError(f"{name!r}: rtf takes no knob, every other rule needs one")
    return ComposedPolicy(allocation, kind, float(knob) if knob else 0.0, name=name)


# -- the harness ------------------------------------------------------------------------------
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
    seconds: float = 0.0
    decisions: int = 0

    @property
    def seconds_per_decision(self) -> float:
        return self.seconds / max(self.decisions, 1)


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
    totals = {k: np.zeros(b) for k in ("ret", "mission", "repair", "maint", "up")}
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
        seconds=spent,
        decisions=decisions * b,
    )


def evaluate_availability(
    policies: Mapping[str, FleetPolicy] | list[str],
    n_uavs: int,
    params: MaintenanceParams,
    episodes: int,
    seed: int,
    batch: int = 250,
    mission: MissionParams | None = None,
    progress: Callable[[str], object] | None = None,
) -> dict[str, AvailabilityMetrics]:
    """Every policy on the same ``episodes`` episodes of ``seed`` (``episode_seeds``);
    ``progress(name)`` after each policy (a long evaluation says where it is)."""
    if not isinstance(policies, Mapping):
        policies = {name: make_fleet_policy(name) for name in policies}
    seeds = np.asarray(episode_seeds(seed, episodes), dtype=np.uint32)
    out: dict[str, AvailabilityMetrics] = {}
    for name, policy in policies.items():
        parts = [
            run_fleet_policy(policy, n_uavs, params, seeds[i : i + batch], mission=mission)
            for i in range(0, episodes, batch)
        ]
        arrays = {f: np.concatenate([getattr(p, f) for p in parts]) for f in _ARRAYS}
        out[name] = AvailabilityMetrics(
            **arrays,
            seconds=sum(p.seconds for p in parts),
            decisions=sum(p.decisions for p in parts),
        )
        if progress is not None:
            progress(name)
    return out


_ARRAYS = (
    "ret",
    "mission_reward",
    "repair_costs",
    "maintenance_costs",
    "failures",
    "maintenance",
    "availability",
    "missions",
)


def summary_records(results: Mapping[str, AvailabilityMetrics]) -> list[dict[str, Any]]:
    """Mean and 95 % CI per policy of every per-episode total."""
    rows = []
    for name, m in results.items():
        row: dict[str, Any] = {"policy": name, "episodes": len(m.ret)}
        for f in _ARRAYS:
            s = mean_ci(getattr(m, f))
            row[f"{f}_mean"], row[f"{f}_ci95"] = s.mean, list(s.ci95)
        row["seconds_per_decision"] = m.seconds_per_decision
        rows.append(row)
    return rows


def paired(a: AvailabilityMetrics, b: AvailabilityMetrics) -> Summary:
    """Paired difference of the returns ``a - b`` on the same episodes, with its 95 % CI."""
    return paired_ci(a.ret, b.ret)


__all__ = [
    "AvailabilityObservation",
    "ComposedPolicy",
    "FleetPolicy",
    "RenewingWearFilter",
    "evaluate_availability",
    "flown_distance",
    "flying_uavs",
    "make_fleet_policy",
    "paired",
    "range_filled",
    "run_fleet_policy",
    "summary_records",
]


# -- the named sets ---------------------------------------------------------------------------
FAMILIES: dict[str, tuple[str, tuple[float, ...]]] = {
    "equal+health": ("knob: weakest health", (0.2, 0.3, 0.4, 0.5, 0.6)),
    "equal+periodic": ("knob: missions flown", (30, 45, 60, 80, 100)),
    "wear_aware+life": ("knob: missions left", (4, 6, 10, 15, 20, 30)),
    "stagger+life": ("knob: missions left", (6, 10, 15, 20, 30)),
    "oracle+life": ("knob: missions left (true)", (2, 4, 6, 10, 15, 20)),
    "oracle_stagger+life": ("knob: missions left (true)", (4, 6, 10, 15, 20, 30)),
}
"""Tuned families of policies with their knob grids (``scripts/calibrate_v1.py``)."""

UNTUNED = (
    "equal+rtf",
    "proportional+rtf",
    "wear_aware+rtf",
    "stagger+rtf",
    "oracle+rtf",
    "oracle_stagger+rtf",
)
"""Policies without a knob, in every scenario."""

TUNED_KNOBS: dict[str, dict[str, float]] = {
    "maintenance": {
        "equal+health": 0.5,
        "equal+periodic": 30,
        "wear_aware+life": 10,
        "stagger+life": 30,
        "oracle+life": 10,
        "oracle_stagger+life": 30,
    },
}
"""The pick of ``scripts/calibrate_v1.py`` per scenario with preventive maintenance (one knob
per family for every fleet size, tuned on held-out seed-1 episodes; ``results/v1_calibration.json``
holds the search). Scenarios without preventive maintenance have no knob to tune."""


def default_policies(scenario: str, preventive: bool) -> list[str]:
    """The policies ``baselines.evaluate --env uav_fleet_v1`` runs for ``scenario``."""
    names = list(UNTUNED)
    if preventive:
        knobs = TUNED_KNOBS.get(scenario)
        if knobs is None:
            raise ValueError(f"scenario {scenario!r} has no tuned knobs in TUNED_KNOBS")
        names += [f"{family}{knobs[family]:g}" for family in FAMILIES]
    return names


# -- the command line's document (``python -m baselines.evaluate --env uav_fleet_v1``) ----------
def family(name: str) -> str:
    """A policy name without its knob (``wear_aware+life10`` -> ``wear_aware+life``)."""
    return re.sub(r"[0-9.]+$", "", name)


def availability_records(
    results: Mapping[str, AvailabilityMetrics], n_uavs: int, scenario: str, max_distance: float
) -> dict[str, list[dict[str, Any]]]:
    """``{"results": [...], "paired": [...]}`` of one configuration (every ordered pair)."""
    key = {"n_uavs": n_uavs, "scenario": scenario, "max_distance": max_distance}
    rows = []
    for row in summary_records(results):
        name = row.pop("policy")
        rows.append({**key, "policy": name, "family": family(name),
                     "privileged": make_fleet_policy(name).privileged, **row})  # fmt: skip
    pairs = []
    for a, ma in results.items():
        for b, mb in results.items():
            if a != b:
                d = paired(ma, mb)
                pairs.append({**key, "policy": a, "vs": b, "diff_mean": d.mean,
                              "diff_ci95": list(d.ci95)})  # fmt: skip
    return {"results": rows, "paired": pairs}


def _done(n: int, d: float, t0: float, name: str) -> None:
    print(f"N={n} D<{d:g}: {name} done ({time.perf_counter() - t0:.0f} s)", flush=True)


def availability_document(args: Any, command: str) -> dict[str, Any]:
    """The JSON document of ``baselines.evaluate --env uav_fleet_v1`` (same shape as v0's)."""
    import uav_fleet_env
    from uav_fleet_env.core.maintenance import scenario_params

    params = scenario_params(args.scenario)
    t0 = time.perf_counter()
    out: dict[str, list[dict[str, Any]]] = {"results": [], "paired": []}
    for n in args.n_uavs_list:
        for d in args.max_distances:
            res = evaluate_availability(
                args.policies,
                n,
                params,
                args.episodes,
                args.seed,
                mission=MissionParams(max_distance=d),
                progress=None if args.no_progress else partial(_done, n, d, time.perf_counter()),
            )
            recs = availability_records(res, n, args.scenario, d)
            out["results"] += recs["results"]
            out["paired"] += recs["paired"]
    return {
        "config": {
            "env": "uav_fleet_v1",
            "scenario": args.scenario,
            "scenario_params": dataclasses.asdict(params),
            "n_uavs_list": list(args.n_uavs_list),
            "max_distances": list(args.max_distances),
            "episodes": args.episodes,
            "seed": args.seed,
            "policies": list(args.policies),
            "return": "distance flown on completed missions minus repair and maintenance costs",
        },
        "version": uav_fleet_env.__version__,
        "command": command,
        "wall_seconds": round(time.perf_counter() - t0, 1),
        **out,
    }


def availability_table(doc: Mapping[str, Any]) -> str:
    """Markdown: return mean ± 95 % CI half-width per fleet size and policy family."""
    fams: list[str] = []
    rows: dict[tuple[int, float], dict[str, str]] = {}
    for r in doc["results"]:
        lo, hi = r["ret_ci95"]
        cell = (
            f"{r['ret_mean']:.0f} ± {(hi - lo) / 2:.0f}"
            if np.isfinite(lo)
            else f"{r['ret_mean']:.0f}"
        )
        rows.setdefault((r["n_uavs"], r["max_distance"]), {})[r["policy"]] = cell
        if r["policy"] not in fams:
            fams.append(r["policy"])
    head = ["fleet", "max distance", *fams]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (n, d), cells in sorted(rows.items()):
        lines.append(
            "| " + " | ".join([str(n), f"{d:g}", *(cells.get(f, "") for f in fams)]) + " |"
        )
    return "\n".join(lines)
