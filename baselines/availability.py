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
made by :func:`baselines.registry.make_fleet_policy`; the privileged ones start with ``oracle``.
:func:`baselines.harness.evaluate_availability` runs every policy on the same episodes (common
random numbers) and returns per-episode returns; paired differences and 95 % CIs come from
:mod:`baselines.stats` as for v0.
"""

from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from uav_fleet_env.allocation import masked_allocation, water_fill
from uav_fleet_env.core.demand import DemandParams
from uav_fleet_env.core.maintenance import QUEUED, MaintainedFleets
from uav_fleet_env.observation import FleetObservation

from . import oracle
from .fluid import new_uav_capacity, uav_capacity
from .forecast import (
    deadline_urgency,
    demand_threshold,
    forecast_deadlines,
    group_urgency,
    lookahead_urgency,
)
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
    forecast: np.ndarray
    """(B, H) forecast distances of the missions after the upcoming one (H = 0 without a
    demand process)."""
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
            forecast=sim.forecast(),
            sim=sim,
        )

    @property
    def down_for(self) -> np.ndarray:
        """(B, N) missions until back (0 if up, -1 if lost); computed when asked (it walks the
        hangar queue): the ``lookahead`` planner reads it (the observation shows it over
        ``back_scale``)."""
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

    def restart(self, obs: AvailabilityObservation, slots: np.ndarray) -> None:
        """New episodes in the fleets ``slots`` of the batch (trainers that auto-reset), after
        :meth:`remaining` read the last mission of every fleet: the restarted fleets start from
        the prior at their first healths, the others keep their estimates, and the next
        :meth:`remaining` of the same observation reads nothing new (no distance flown since)."""
        view = obs.v0_view()
        self._filter.restart(view, slots)
        f = self._filter._f
        assert f is not None and self._last is not None, "restart() before the first estimate"
        f.flown[...] = 0.0  # the mission just read; an update over 0 distance changes nothing
        self._last[slots] = view.health[slots]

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

    def state_dict(self) -> dict[str, Any]:
        """Everything :meth:`remaining` reads next (for checkpoints mid-episode)."""
        last = None if self._last is None else self._last.copy()
        return {"filter": self._filter.filter_state(), "last": last}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self._filter.load_filter_state(state["filter"])
        self._last = None if state["last"] is None else np.array(state["last"])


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
    return np.minimum(masked_allocation(weights, flying) * distance, obs.sim.uav_range)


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
    uav_range = obs.sim.uav_range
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
    mean_d = obs.sim.mean_distance
    p = float(np.mean(obs.sim.mission_params.cruise_fraction_range))
    n_up = np.maximum(obs.up.sum(axis=1), 1)
    h = (mean_d * (1 - p) / n_up)[:, None]
    c = (mean_d * p / n_up)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        by_hover = np.where(h > 0, hover_cap / h, np.inf)
        by_cruise = np.where(c > 0, cruise_cap / c, np.inf)
    return np.minimum(by_hover, by_cruise)


# -- the composed policy --------------------------------------------------------------------------
PARKING_RULES = ("deadline", "lull", "group", "margin")
"""The rules whose allocation parks a UAV (share 0) that cannot fly the upcoming mission at an
equal share by the estimate and is not going to the hangar now (no slot). Flying on at the
range-fill's life margin, such UAVs failed while they waited through a surge, their estimates
right. The older rules (``life``, ...) do not park, so their committed results stand bit for
bit; ``deadline<k>`` with one slot and one UAV due is ``life<k>`` with parking."""
ALLOCATIONS = (
    "equal", "proportional", "wear_aware", "stagger", "oracle", "oracle_stagger",
    "lookahead", "oracle_lookahead",
)  # fmt: skip
"""``lookahead`` (a planner: it allocates as ``wear_aware``, ``oracle_lookahead`` as
``oracle``) goes with the rule ``margin<k>`` only, and that rule with it."""
_KNOB = r"([0-9]+(?:\.[0-9]+)?)"
_RULE = re.compile(
    rf"^(rtf|health|life|periodic|deadline|margin|lull|group){_KNOB}?(?:/(surge)?{_KNOB})?$"
)
FORECAST_RULES = ("lull", "margin")
"""Rules that read the demand: only scenarios with a demand process take them."""


@dataclass
class ComposedPolicy(FleetPolicy):
    """An allocation rule over the up UAVs with a maintenance rule (module docstring)."""

    allocation: str
    rule: str
    knob: float = 0.0
    knob2: float = 0.0
    """The second knob of ``lull<a>/surge<b>`` and ``group<a>/<b>`` (``b``)."""
    name: str = ""
    privileged: bool = False
    _filter: RenewingWearFilter = field(default_factory=RenewingWearFilter, repr=False)
    _since: np.ndarray | None = field(default=None, repr=False)
    _renewals: np.ndarray | None = field(default=None, repr=False)
    _remaining: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"unknown allocation {self.allocation!r}; one of {ALLOCATIONS}")
        if (self.rule == "margin") != self.allocation.endswith("lookahead"):
            raise ValueError(
                f"{self.allocation}+{self.rule}: the lookahead planner's rule is margin<k>, and "
                "margin<k> is the lookahead planner's (lookahead+margin<k>)"
            )
        self.privileged = self.allocation.startswith("oracle")
        knob = "" if self.rule == "rtf" else f"{self.knob:g}"
        if self.rule == "lull":
            knob += f"/surge{self.knob2:g}"
        elif self.rule == "group":
            knob += f"/{self.knob2:g}"
        self.name = self.name or f"{self.allocation}+{self.rule}{knob}"

    def reset(self, batch: int, n_uavs: int) -> None:
        self._filter.reset()
        self._since = np.zeros((batch, n_uavs), dtype=np.int64)
        self._renewals = None

    @property
    def wear_filter(self) -> RenewingWearFilter | None:
        return self._filter if self._needs_filter else None

    def reading(self, wear_filter: RenewingWearFilter) -> ComposedPolicy:
        """This rule with ``wear_filter`` for its own: a caller that flies something else
        (a residual on the rule) keeps one filter, reads the rule's :meth:`decide` and
        :meth:`planned` and records what flew in the filter itself."""
        return replace(self, _filter=wear_filter)

    @property
    def _needs_filter(self) -> bool:
        return not self.privileged and (
            self.allocation in ("wear_aware", "stagger", "lookahead")
            or self.rule in ("life", "deadline", "lull", "group")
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
        weights, requests = self._weights(obs, remaining), self.maintenance(obs, remaining)
        if self.rule in PARKING_RULES and remaining is not None:
            weights = self._park(weights, requests, obs, remaining)
        return weights, requests

    def _park(
        self,
        weights: np.ndarray,
        requests: np.ndarray,
        obs: AvailabilityObservation,
        remaining: np.ndarray,
    ) -> np.ndarray:
        """``weights`` with every UAV that cannot fly the upcoming mission at an equal share
        (by the estimate) and is not going to the hangar now parked: share 0, it waits for a
        slot without wearing, where another UAV of its fleet flies."""
        sim = obs.sim
        p = float(np.mean(sim.mission_params.cruise_fraction_range))
        upcoming = (obs.hover + obs.cruise)[:, None]
        flying = flying_uavs(requests, obs)
        dead = forecast_deadlines(
            remaining, sim.layout, flying, upcoming, p, sim.uav_range, sim.mean_distance
        )
        park = flying & (dead < 1)
        kept = np.where(park, 0.0, weights)
        flies = (np.where(flying, kept, 0.0) > 0).any(axis=1, keepdims=True)
        return np.where(flies, kept, weights)

    def commit(
        self, weights: np.ndarray, maintain: np.ndarray, obs: AvailabilityObservation
    ) -> np.ndarray:
        """The share weights to fly with requests ``maintain`` (:meth:`planned`); the filter
        is told what each UAV flies of them. Once per decision, after :meth:`decide`."""
        weights = self.planned(weights, maintain, obs)
        if self._needs_filter:
            self._filter.record(flown_distance(weights, flying_uavs(maintain, obs), obs), obs)
        return weights

    def planned(
        self, weights: np.ndarray, maintain: np.ndarray, obs: AvailabilityObservation
    ) -> np.ndarray:
        """The share weights :meth:`decide`'s ``weights`` fly with requests ``maintain``
        (:func:`range_filled`), the filter not told: for a caller that flies something else
        (a residual on this rule) and records that (:attr:`wear_filter`)."""
        flying = flying_uavs(maintain, obs)
        # the wear-aware allocations cap a UAV by its remaining life too (LIFE_MARGIN)
        life = None if self.allocation in ("equal", "proportional") else self._remaining
        return range_filled(weights, flying, obs, life)

    def maintenance(self, obs: AvailabilityObservation, remaining: Any) -> np.ndarray:
        """(B, N) bool requests of this policy's rule, at most the hangar's free slots, most
        urgent first; ``remaining``: the (B, N, C) estimate the ``life`` rule reads (another
        allocation, e.g. a trained one, may pass its own filter's). Call once per decision:
        the ``periodic`` rule counts the calls."""
        return _most_urgent(self._urgency(obs, remaining), obs)

    def restore(self, remaining: np.ndarray) -> None:
        """Mid-episode (a checkpoint): the estimate its last :meth:`decide` read, so that
        :meth:`planned` caps as it did."""
        self._remaining = np.array(remaining)

    def estimate(self) -> np.ndarray:
        """The remaining distance (B, N, C) the last :meth:`decide` used."""
        return self._filter_estimate()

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
        # (lookahead, oracle_lookahead: wear_aware's and oracle's shares)
        left = np.clip(missions_left(remaining, obs), 1e-3, 1e6)
        return 1.0 / left if self.allocation.endswith("stagger") else left

    def _demand(self, obs: AvailabilityObservation) -> DemandParams:
        demand = obs.sim.params.demand
        if demand is None:
            raise ValueError(
                f"{self.name} reads the demand forecast; this scenario has no demand process "
                "(use scenario='prescriptive')"
            )
        return demand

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
        elif self.rule == "deadline":
            p = obs.sim.params
            visit = p.maintenance_time or 1
            left = missions_left(remaining, obs)
            urgency = deadline_urgency(left, obs.up, obs.sim.hangar_capacity, visit, self.knob)
        elif self.rule == "group":
            left = missions_left(remaining, obs)
            urgency = group_urgency(left, obs.up, self.knob, self.knob2)
        elif self.rule == "lull":
            distance = obs.hover + obs.cruise
            left = missions_left(remaining, obs)
            urgency = demand_threshold(left, distance, self._demand(obs), self.knob, self.knob2)
        elif self.rule == "margin":
            urgency = self._lookahead(obs, remaining)
        else:  # periodic
            assert self._since is not None
            urgency = np.where(self._since >= self.knob, -self._since.astype(float), np.inf)
        if self._since is not None:
            self._since += obs.up
        return urgency

    def _lookahead(self, obs: AvailabilityObservation, remaining: np.ndarray) -> np.ndarray:
        self._demand(obs)  # (refuses a scenario without a demand process)
        sim = obs.sim
        visit = sim.params.maintenance_time or 1
        if sim.forecast_length < 2 * visit + self.knob:
            raise ValueError(
                f"{self.name} plans visits over the forecast: it needs a forecast of at least "
                f"2 maintenance_time + margin = {2 * visit + self.knob:g} missions, this "
                f"scenario's is {sim.forecast_length} (demand forecast)"
            )
        distances = np.concatenate([(obs.hover + obs.cruise)[:, None], obs.forecast], axis=1)
        # no mission after the episode's end (its horizon is public)
        left = sim.params.max_cycles - obs.missions_elapsed
        distances = np.where(np.arange(distances.shape[1]) < left[:, None], distances, 0.0)
        p = float(np.mean(sim.mission_params.cruise_fraction_range))
        dead = forecast_deadlines(
            remaining, sim.layout, obs.up, distances, p, sim.uav_range, sim.mean_distance
        )
        # a new UAV's life, in missions at an average mission's equal share: what a mission of
        # life cut short by an early visit is worth is the visit's cost over it
        new_h, new_c = new_uav_capacity(sim.layout, sim.degradation)
        per = sim.mean_distance / sim.n_uavs
        life = min(
            new_h / (per * (1 - p)) if p < 1 else math.inf,
            new_c / (per * p) if p > 0 else math.inf,
        )
        return lookahead_urgency(
            dead, distances, obs.up, obs.down_for, sim.status == QUEUED,
            sim.params.repair_time or 1, sim.uav_range,
            sim.hangar_capacity, visit, self.knob, sim.params.maintenance_cost / life,
        )  # fmt: skip


def _most_urgent(urgency: np.ndarray, obs: AvailabilityObservation) -> np.ndarray:
    """Requests for the most urgent up UAVs, no more than the hangar's free slots."""
    urgency = np.where(obs.up, urgency, np.inf)
    want = np.isfinite(urgency)
    if not want.any():
        return want
    rank = np.argsort(np.argsort(urgency, axis=1, kind="stable"), axis=1)
    return want & (rank < obs.free_slots[:, None])
