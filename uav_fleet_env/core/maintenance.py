"""The one core: ``B`` fleets of ``N`` UAVs stepped in lockstep, one mission per call, under a rule
set (:class:`MaintenanceParams`): every env, vector env, harness and trainer of the project runs
on :class:`MaintainedFleets`; a single env is a batch of one. Arrays are ``(B, N, C)``.

**Rule sets.** ``uav_fleet_v0``, the paper's task, is :data:`V0_RULES` (:class:`FleetSimulator`):
every UAV flies every mission and the first failure ends the episode. ``uav_fleet_v1``'s
scenarios (:data:`SCENARIOS`) give the fleet a life after a failure: UAVs are *up* or *down* (in
repair, in maintenance, queued for the hangar, or lost for good), and the episode runs
``max_cycles`` missions. A step is the same mission function of arrays for every rule set (the
shares, the range cap, :func:`~.dynamics.integrate_mission`) with the bookkeeping of each rule in
one method of :meth:`MaintainedFleets.step` (requests, pay, clocks, failures, returns and the
queue, the episode's end). The environment ``uav_fleet_v1``'s module docstring is the full
specification of the scenarios (order of events in a step, costs, renewals, the hangar queue).

**Status of a UAV** (:attr:`MaintainedFleets.status`, int8): ``UP`` (0) flies; ``REPAIR`` (1) and
``MAINTENANCE`` (2) hold a hangar slot, for ``clock`` more missions; ``QUEUED`` (3) failed and
waits for a slot (FIFO); ``LOST`` (4) failed where failures are not repaired (``repair_time`` is
None), never back.

**Random streams.** An episode seed spawns four streams: the fleet, the missions and the noise (a
v1 episode meets the fleet and the missions of the v0 episode of the same seed) and the
*renewal* stream (not under :data:`V0_RULES`, which renew nothing), whose child ``i`` is UAV
``i``'s own: its
``k``-th renewal (of any kind) uses the ``k``-th draw of that stream, and every draw is a whole new
UAV as :func:`~.streams.draw_fleets` draws one (initial healths, thresholds, severities, ``C``
components), whatever part of it is used. None of the streams depends on the actions, so every
policy meets the same missions, noise and new parts (common random numbers).
"""

from __future__ import annotations

import dataclasses
import difflib
import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from .demand import DemandParams, coerce_demand, draw_demand
from .dynamics import integrate_mission
from .memory import BYTES_PER_COMPONENT, MAX_BATCH_BYTES, MAX_FLEET_BYTES, check_fleet_memory
from .params import (
    ComponentLayout,
    DegradationParams,
    MissionParams,
    check_int,
    check_real,
    coerce,
    shown,
)
from .streams import MissionNoiseStreams, SeedLike, _legs, _readonly, draw_fleets

UP, REPAIR, MAINTENANCE, QUEUED, LOST = 0, 1, 2, 3, 4
STATUS_NAMES = ("up", "repair", "maintenance", "queued", "lost")
_HANGAR = frozenset((REPAIR, MAINTENANCE))
_FAILED = np.array([False, True, False, True, True])
"""By status: the UAV failed and is not renewed yet (repair, queued, lost): healths below 0."""

_F64 = np.dtype(np.float64)

SMALL_BATCH = 4096
"""Components in a batch below which a call costs more than the arithmetic on its arrays."""

MAINTENANCE_BYTES_PER_COMPONENT = 64
"""Estimated memory per component beyond ``BYTES_PER_COMPONENT``: the renewal mask and the
temporaries of the masked allocation and the range cap."""
MAINTENANCE_BYTES_PER_UAV = 128
"""Estimated memory per UAV of the availability arrays (status, clock, ticket, renewals, ...)."""

MAX_UAVS = MAX_FLEET_BYTES // (
    ComponentLayout(1).n_components * (BYTES_PER_COMPONENT + MAINTENANCE_BYTES_PER_COMPONENT)
    + MAINTENANCE_BYTES_PER_UAV
)
"""The most UAVs the memory guard lets a fleet have (``MAX_FLEET_BYTES`` at the smallest layout,
one hover motor: 4 components), 1 082 401; ``MAX_COST`` and ``MAX_MISSIONS`` are set for it."""

MAX_COST = 1e12
"""Upper bound of ``repair_cost`` and ``maintenance_cost``, distance units: a million of the
longest missions (``MAX_DISTANCE``), where the default repair costs 2000. A mission pays at most one
cost per UAV, so its reward stays above ``-MAX_COST * MAX_UAVS`` (about -1.1e18) and an episode's
return above ``-MAX_COST * MAX_UAVS * MAX_MISSIONS`` (about -1.1e30): finite, in float32 too
(where replay buffers store rewards)."""

MAX_MISSIONS = 10**12
"""Upper bound of ``max_cycles``, ``repair_time`` and ``maintenance_time``, missions: no episode or
hangar visit is that long, and below it every count of missions of the core fits its int64
arrays for any fleet up to ``MAX_UAVS``: the clocks, a queued UAV's missions until back (at most
``n_uavs * repair_time``) and the hangar queue's tickets (``missions_elapsed * n_uavs + i``)."""


def _check_missions(name: str, value: Any, optional: bool = False) -> int | None:
    """A number of missions: an integer in ``[1, MAX_MISSIONS]`` (or None where ``optional``)."""
    if value is None and optional:
        return None
    n = check_int(name, value)
    if n > MAX_MISSIONS:
        raise ValueError(
            f"{name}={shown(value)} exceeds MAX_MISSIONS={MAX_MISSIONS:.0e} missions: no episode "
            "or hangar visit is that long (and the fleet's mission counts must fit int64)"
        )
    return n


def _check_cost(name: str, value: Any) -> float:
    """A cost: a real number in ``[0, MAX_COST]``."""
    v = check_real(name, value)
    if v < 0:
        raise ValueError(f"{name}={v} must be >= 0 (a cost, in distance units)")
    if v > MAX_COST:
        raise ValueError(
            f"{name}={v} exceeds MAX_COST={MAX_COST:.0e} distance units (a million of the longest "
            "missions): the costs of a mission, one per UAV, must stay finite"
        )
    return v


def _check_range(value: Any) -> float:
    """``uav_range``: a real number > 0; ``inf`` (no cap) is allowed, NaN is not."""
    if isinstance(value, float | np.floating) and math.isinf(value):  # (only floats are inf)
        if value > 0:
            return math.inf
        raise ValueError(f"uav_range={value!r} must be > 0 (inf: no range cap)")
    v = check_real("uav_range", value)
    if not v > 0:
        raise ValueError(f"uav_range={v} must be > 0 (inf: no range cap)")
    return v


@dataclass(frozen=True)
class MaintenanceParams:
    """The maintenance regime of a fleet (the scenario). Every field is required: the named sets
    live in :data:`SCENARIOS` only; build one with :func:`scenario_params`."""

    max_cycles: int
    """Missions per episode (truncation), an integer in ``[1, MAX_MISSIONS]``."""
    repair_time: int | None
    """Missions a failed UAV spends in the hangar once it has a slot, in ``[1, MAX_MISSIONS]``;
    None: a failed UAV is lost for good (``attrition``)."""
    repair_cost: float
    """Cost of each failure (distance units), in ``[0, MAX_COST]``; paid in the failing mission
    (also when the UAV is lost)."""
    maintenance_time: int | None
    """Missions of preventive maintenance, in ``[1, MAX_MISSIONS]`` and < ``repair_time``; None:
    no preventive maintenance (requests are ignored)."""
    maintenance_cost: float
    """Cost of each preventive maintenance (distance units), in ``[0, MAX_COST]``; paid when it
    starts."""
    hangar_slots: int | None
    """UAVs in the hangar (repair or maintenance) at once, >= 1; None: unlimited."""
    uav_range: float
    """Distance one UAV flies at most per mission, > 0; ``inf``: no cap (with a demand process,
    the cap is the smaller of this and ``demand.fleet_range / n_uavs``)."""
    demand: DemandParams | None
    """The demand process (:mod:`~.demand`: lulls and surges, a forecast), or None: every
    mission's distance is the mission generator's, ``U(min_distance, max_distance)``."""
    failure_ends: bool = False
    """The first failure ends the episode (terminated): ``uav_fleet_v0``'s rule, the paper's
    task (:data:`V0_RULES`); it needs ``repair_time=None``. No named scenario sets it."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: store the validated, normalised values
        set_(self, "max_cycles", _check_missions("max_cycles", self.max_cycles))
        set_(self, "repair_time", _check_missions("repair_time", self.repair_time, True))
        m = _check_missions("maintenance_time", self.maintenance_time, True)
        set_(self, "maintenance_time", m)
        slots = self.hangar_slots
        set_(self, "hangar_slots", None if slots is None else check_int("hangar_slots", slots))
        set_(self, "repair_cost", _check_cost("repair_cost", self.repair_cost))
        set_(self, "maintenance_cost", _check_cost("maintenance_cost", self.maintenance_cost))
        set_(self, "uav_range", _check_range(self.uav_range))
        set_(self, "demand", coerce_demand(self.demand))
        if not isinstance(self.failure_ends, bool):
            raise TypeError(f"failure_ends must be a bool, got {self.failure_ends!r}")
        if self.failure_ends and self.repair_time is not None:
            raise ValueError(
                f"failure_ends=True with repair_time={self.repair_time}: an episode that ends at "
                "the first failure repairs nothing (repair_time=None)"
            )
        if self.demand is not None and self.demand.forecast > self.max_cycles:
            raise ValueError(
                f"demand forecast={self.demand.forecast} missions is beyond the horizon "
                f"max_cycles={self.max_cycles}: a forecast sees at most the episode"
            )
        m, r = self.maintenance_time, self.repair_time
        if m is not None and r is not None and m >= r:
            raise ValueError(
                f"maintenance_time={m} must be < repair_time={r}: preventive maintenance is "
                "the quicker visit"
            )

    @property
    def preventive(self) -> bool:
        """Whether preventive maintenance exists (``maintenance_time`` is not None)."""
        return self.maintenance_time is not None

    @property
    def repairable(self) -> bool:
        """Whether failed UAVs are repaired (``repair_time`` is not None), else lost."""
        return self.repair_time is not None

    @property
    def back_scale(self) -> int:
        """What ``missions until back`` is divided by in observations: ``repair_time``, else
        ``maintenance_time``, else 1."""
        return self.repair_time or self.maintenance_time or 1


SCENARIOS: dict[str, MaintenanceParams] = {
    # Set here and only here. `maintenance` is the setting of scripts/calibrate_v1.py's
    # candidates with the largest headroom (results/v1_calibration.json: none reaches the goal).
    "attrition": MaintenanceParams(
        max_cycles=1000, repair_time=None, repair_cost=0.0, maintenance_time=None,
        maintenance_cost=0.0, hangar_slots=None, uav_range=math.inf, demand=None,
    ),
    "repair": MaintenanceParams(
        max_cycles=300, repair_time=10, repair_cost=400.0, maintenance_time=None,
        maintenance_cost=0.0, hangar_slots=None, uav_range=math.inf, demand=None,
    ),
    "maintenance": MaintenanceParams(
        max_cycles=300, repair_time=10, repair_cost=2000.0, maintenance_time=3,
        maintenance_cost=300.0, hangar_slots=1, uav_range=80.0, demand=None,
    ),
    # The demand probe of issue 29 (docs/availability.md): `maintenance`'s hangar and repairs,
    # missions in lulls and surges seen 30 missions ahead, the range binding in surges; a visit
    # costs about what its downtime loses in a surge (scripts/calibrate_prescriptive.py's pick
    # of its two settings, results/prescriptive_calibration.json).
    "prescriptive": MaintenanceParams(
        max_cycles=300, repair_time=10, repair_cost=2000.0, maintenance_time=3,
        maintenance_cost=100.0, hangar_slots=1, uav_range=math.inf, demand=DemandParams(),
    ),
}  # fmt: skip
"""The named scenarios: ``attrition`` (failed UAVs are lost; the episode ends when none is left),
``repair`` (corrective repair only, unlimited hangar), ``maintenance`` (repair and preventive
maintenance sharing one hangar slot, a range cap per UAV), ``prescriptive`` (``maintenance``'s
hangar and repairs, visits at 100, demand in lulls and surges forecast 30 missions ahead, and a
range of ``200 / n_uavs`` per UAV: a surge needs every UAV up)."""

DEFAULT_SCENARIO = "maintenance"

V0_RULES = MaintenanceParams(
    max_cycles=MAX_MISSIONS, repair_time=None, repair_cost=0.0, maintenance_time=None,
    maintenance_cost=0.0, hangar_slots=None, uav_range=math.inf, demand=None, failure_ends=True,
)  # fmt: skip
"""``uav_fleet_v0``'s rules (the paper's task) on this core: the first failure ends the
episode, nothing is repaired, no maintenance, no range cap, no demand process and no horizon
(the views set ``max_cycles``: :class:`FleetSimulator`)."""


def scenario_params(name: str = DEFAULT_SCENARIO, **overrides: Any) -> MaintenanceParams:
    """The parameters of scenario ``name`` with some fields replaced (validated again).

    An unknown scenario is a ``ValueError`` and an unknown field a ``TypeError``, both with a
    did-you-mean hint.
    """
    if not isinstance(name, str):
        raise TypeError(f"scenario must be a str, one of {sorted(SCENARIOS)}, got {name!r}")
    if name not in SCENARIOS:
        hint = difflib.get_close_matches(name, list(SCENARIOS), n=1)
        extra = f"; did you mean {hint[0]!r}?" if hint else ""
        raise ValueError(f"unknown scenario {name!r}{extra} (choose one of {sorted(SCENARIOS)})")
    known = [f.name for f in dataclasses.fields(MaintenanceParams)]
    for key in overrides:
        if key not in known:
            hint = difflib.get_close_matches(str(key), known, n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else ""
            raise TypeError(f"unknown maintenance parameter {key!r}{extra} (valid: {known})")
    return dataclasses.replace(SCENARIOS[name], **overrides)


class _FromScenario:
    """Default of the scenario's fields: take the scenario's value."""

    _instance: _FromScenario | None = None

    def __new__(cls) -> _FromScenario:  # one object, also after unpickling
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "FROM_SCENARIO"

    def __reduce__(self) -> str:
        return "FROM_SCENARIO"


FROM_SCENARIO: Any = _FromScenario()
"""Default of ``max_cycles``, ``repair_time``, ... in the ``uav_fleet_v1`` envs' arguments and
:func:`build_maintained_fleets`: the value of the chosen scenario (None cannot say it: it means
"never"/"unlimited" for some of them)."""


def build_maintained_fleets(
    n_uavs: int,
    *,
    scenario: str = DEFAULT_SCENARIO,
    max_cycles: int = FROM_SCENARIO,
    repair_time: int | None = FROM_SCENARIO,
    repair_cost: float = FROM_SCENARIO,
    maintenance_time: int | None = FROM_SCENARIO,
    maintenance_cost: float = FROM_SCENARIO,
    hangar_slots: int | None = FROM_SCENARIO,
    uav_range: float = FROM_SCENARIO,
    demand: DemandParams | dict | None = FROM_SCENARIO,
    max_distance: float | None = None,
    n_hover_motors: int = 4,
    degradation: DegradationParams | dict | None = None,
    mission: MissionParams | dict | None = None,
) -> MaintainedFleets:
    """The core a ``uav_fleet_v1`` env runs on (not reset), from the env's keyword arguments,
    validated in the order and with the errors of ``uav_fleet_v1.parallel_env``: the scenario
    and its fields (:func:`scenario_params`), ``mission`` and ``max_distance`` (which replaces
    the mission's), ``degradation``, ``n_uavs`` and ``n_hover_motors``.

    Its signature is the one definition of the fleet's arguments: every ``uav_fleet_v1`` view
    (the ParallelEnv, the Gymnasium view and vector env, the agent batch) takes its own
    arguments and hands the rest (``**fleet``) here; :func:`fleet_arguments` gives them back."""
    given = {
        "max_cycles": max_cycles,
        "repair_time": repair_time,
        "repair_cost": repair_cost,
        "maintenance_time": maintenance_time,
        "maintenance_cost": maintenance_cost,
        "hangar_slots": hangar_slots,
        "uav_range": uav_range,
        "demand": demand,
    }
    params = scenario_params(scenario, **{k: v for k, v in given.items() if v is not FROM_SCENARIO})
    mission_p = coerce(MissionParams, mission, "mission")
    if max_distance is not None:
        fields_ = {**mission_p.__dict__, "max_distance": check_real("max_distance", max_distance)}
        mission_p = MissionParams(**fields_)
    fleets = MaintainedFleets(
        n_uavs,
        params,
        degradation=coerce(DegradationParams, degradation, "degradation"),
        mission=mission_p,
        layout=ComponentLayout(n_hover_motors),
    )
    fleets.scenario = scenario
    return fleets


def fleet_arguments(fleets: MaintainedFleets) -> dict[str, Any]:
    """The keyword arguments of :func:`build_maintained_fleets` that build ``fleets`` again
    (validated values: the scenario's fields spelt out, ``max_distance`` inside ``mission``)."""
    p = fleets.params
    return {
        "n_uavs": fleets.n_uavs,
        "scenario": fleets.scenario,
        # (failure_ends is v0's rule: no v1 scenario, and no v1 view's argument, sets it)
        **{f.name: getattr(p, f.name) for f in dataclasses.fields(p) if f.name != "failure_ends"},
        "n_hover_motors": fleets.layout.n_hover_motors,
        "degradation": fleets.degradation,
        "mission": fleets.mission_params,
    }


def spawn_maintained_streams(
    seed: SeedLike, renewals: bool = True
) -> tuple[
    np.random.Generator, np.random.Generator, np.random.Generator, np.random.SeedSequence | None
]:
    """(fleet, mission, noise) generators of an episode, as :func:`~.streams.spawn_streams` makes
    them, and the root of its renewal streams (child ``i``: UAV ``i``'s); without ``renewals``
    (:data:`V0_RULES`: nothing is ever renewed) only the three, as v0 always spawned them, so
    that a seed sequence used for several episodes spawns the same children as before."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    kids = ss.spawn(4 if renewals else 3)
    fleet, mission, noise = (np.random.Generator(np.random.PCG64(s)) for s in kids[:3])
    return fleet, mission, noise, kids[3] if renewals else None


def _uav_stream(root: np.random.SeedSequence, i: int) -> np.random.Generator:
    """UAV ``i``'s renewal generator: ``root.spawn(N)[i]``, without spawning the others."""
    child = np.random.SeedSequence(
        root.entropy, spawn_key=(*root.spawn_key, i), pool_size=root.pool_size
    )
    return np.random.Generator(np.random.PCG64(child))


@dataclass(slots=True)
class MaintenanceOutcome:
    """What one mission did to each fleet of the batch (arrays ``(B,)`` or ``(B, N)``)."""

    reward: np.ndarray
    """(B,) ``mission_reward - repair_costs - maintenance_costs``."""
    mission_reward: np.ndarray
    """(B,) covered distance if no flying UAV failed in the mission, else 0."""
    repair_costs: np.ndarray
    """(B,) ``repair_cost`` times the failures of this mission."""
    maintenance_costs: np.ndarray
    """(B,) ``maintenance_cost`` times the maintenance visits started this mission."""
    distance: np.ndarray
    """(B,) the mission's total distance D."""
    cruise_fraction: np.ndarray
    """(B,) the mission's cruise fraction p."""
    covered: np.ndarray
    """(B,) distance flown in total: ``sum_i min(a_i D, uav_range)`` (0 if no UAV flew)."""
    share: np.ndarray
    """(B, N) the allocation used: over the UAVs that flew (0 for the others)."""
    hover: np.ndarray
    """(B, N) hover distance each UAV flew."""
    cruise: np.ndarray
    """(B, N) cruise distance each UAV flew."""
    flown: np.ndarray
    """(B, N) distance each UAV flew, ``min(a_i D, uav_range)``."""
    flew: np.ndarray
    """(B, N) bool: the UAV was up and flew this mission (after maintenance requests)."""
    failed: np.ndarray
    """(B, N) bool: the UAV failed in this mission."""
    failed_component: np.ndarray
    """(B, N) int: its component that crossed 0 first, or -1."""
    first_failure: np.ndarray
    """(B, 2) int: (uav, component) that crossed 0 first in the fleet this mission, on the
    mission's timeline (``MissionParams.segment_order``), or (-1, -1)."""
    maintenance_started: np.ndarray
    """(B, N) bool: the UAV's preventive maintenance started (it did not fly)."""
    maintenance_refused: np.ndarray
    """(B, N) bool: it requested maintenance but no hangar slot was free (it flew)."""
    maintenance_ignored: np.ndarray
    """(B, N) bool: it requested maintenance in a scenario without it (it flew)."""
    returned: np.ndarray
    """(B, N) bool: it came back from the hangar at the end of this mission (renewed)."""
    terminated: np.ndarray
    """(B,) bool: every UAV is lost (the episode ends)."""
    truncated: np.ndarray
    """(B,) bool: the episode reached its horizon."""
    active: np.ndarray
    """(B,) bool: the fleet was still running (fleets already done are frozen)."""


_Generators = tuple[np.random.Generator, np.random.Generator]
"""The (mission, noise) generators of one episode."""

Failures = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""``(failed (B, N), fleets (k,), agents (k,), components below 0 (k, C), progress (k, C))`` of
the UAVs that failed in a mission, in row-major order (fleet, then agent index)."""


class MaintainedFleets:
    """B independent fleets of ``n_uavs`` UAVs with failures, repairs and maintenance.

    Each fleet ``b`` is an episode with its own seed; its initial state, hidden parameters,
    missions, wear noise and new parts never depend on the actions (see the module docstring).
    Fleets whose episode is over (``done``) stay frozen: further missions change nothing.
    """

    ON_SIMPLEX = False
    """What ``step(on_simplex=None)`` means: allocations are share weights, normalised over the
    UAVs that fly."""

    _STATE_ARRAYS = (
        "health", "factor", "threshold", "severity", "_status", "_clock", "_ticket", "_renewals",
        "_pending", "missions_elapsed", "terminated", "truncated", "total_failures",
        "total_maintenance", "mission_distance", "cruise_fraction", "_noise",
    )  # fmt: skip

    def __init__(
        self,
        n_uavs: int,
        params: MaintenanceParams | str | None = None,
        degradation: DegradationParams | dict | None = None,
        mission: MissionParams | dict | None = None,
        layout: ComponentLayout | dict | None = None,
    ) -> None:
        self.n_uavs = check_int("n_uavs", n_uavs)
        name = DEFAULT_SCENARIO if params is None else params
        if isinstance(name, str):
            params = scenario_params(name)
        if not isinstance(params, MaintenanceParams):
            raise TypeError(
                f"params must be a MaintenanceParams, a scenario name or None, got "
                f"{type(params).__name__}"
            )
        self.params: MaintenanceParams = params
        self.scenario: str | None = name if isinstance(name, str) else None
        """The named scenario the fleets were built from (:func:`build_maintained_fleets`), or
        None (built from a ``MaintenanceParams``)."""
        self.degradation: DegradationParams = coerce(DegradationParams, degradation, "degradation")
        self.mission_params: MissionParams = coerce(MissionParams, mission, "mission")
        self.layout: ComponentLayout = coerce(ComponentLayout, layout, "layout")
        n, c = self.n_uavs, self.layout.n_components
        demand = params.demand
        self._demand_bytes = 0 if demand is None else demand.episode_bytes(params.max_cycles)
        if demand is not None and self._demand_bytes > MAX_FLEET_BYTES:
            raise ValueError(
                f"the demand of one episode of max_cycles={params.max_cycles} missions (forecast "
                f"{demand.forecast}) needs {self._demand_bytes / 1024**3:.4g} GiB, above "
                f"MAX_FLEET_BYTES = {MAX_FLEET_BYTES / 1024**3:.4g} GiB (it is drawn whole at "
                "the episode's start): shorten the episode or the forecast"
            )
        check_fleet_memory(n, c, extra=self.extra_bytes(n, c) + self._demand_bytes)
        d = self.degradation
        bearing = self.layout.is_bearing
        b_mu, b_var = d.bearing_wear_moments
        c_mu, c_var = d.coil_wear_moments
        self._wear_mean = d.wear_scale * np.where(bearing, b_mu, c_mu)
        self._wear_var = d.wear_scale**2 * np.where(bearing, b_var, c_var)
        self._log_pre_growth = float(np.log(d.pre_onset_growth))
        self._is_hover = self.layout.is_hover
        h = self.layout.n_hover_motors
        # Motor module of each component: hover motor j (bearing j, coil j), then the pusher.
        self._module = np.concatenate([np.arange(h), np.arange(h), [h, h]])
        self._same_module = _readonly(self._module[:, None] == self._module[None, :])  # (C, C)
        self._slots = n if params.hangar_slots is None else min(params.hangar_slots, n)
        if demand is not None and demand.max_distance > self.mission_params.max_distance:
            raise ValueError(
                f"demand surge_distance={demand.surge_distance} reaches beyond max_distance="
                f"{self.mission_params.max_distance}, the distance scale of the observations: "
                "raise max_distance or shorten the surges"
            )
        self.uav_range: float = (
            params.uav_range if demand is None else min(params.uav_range, demand.fleet_range / n)
        )
        """Distance one UAV flies at most per mission (``params.uav_range``, and with a demand
        process at most ``demand.fleet_range / n_uavs``)."""
        self._demand: np.ndarray | None = None
        self._demand_noise: np.ndarray | None = None
        self._wear_full: tuple[np.ndarray, np.ndarray] = (self._wear_mean, self._wear_var)
        self._every_uav = np.ones((0, 0), dtype=bool)  # the outcomes' constants: reset() makes them
        self._streams: MissionNoiseStreams | None = None

    @staticmethod
    def extra_bytes(n_uavs: int, n_components: int) -> int:
        """Bytes of one fleet's maintenance state beyond v0's healths (the memory checks')."""
        return int(n_uavs) * (
            int(n_components) * MAINTENANCE_BYTES_PER_COMPONENT + MAINTENANCE_BYTES_PER_UAV
        )

    @property
    def n_components(self) -> int:
        return self.layout.n_components

    @property
    def batch_size(self) -> int:
        return 0 if self._streams is None else self.health.shape[0]

    @property
    def mean_distance(self) -> float:
        """The long-run mean mission distance (the demand's, else the mission generator's)."""
        if self.params.demand is not None:
            return self.params.demand.mean_distance
        m = self.mission_params
        return 0.5 * (m.min_distance + m.max_distance)

    @property
    def forecast_length(self) -> int:
        """Missions after the upcoming one a policy sees forecast (0 without a demand process)."""
        return 0 if self.params.demand is None else self.params.demand.forecast

    def forecast(self) -> np.ndarray:
        """(B, ``forecast_length``) float64, a new array: the forecast distances of the missions
        after the upcoming one (exact, or with the demand's ``forecast_noise``); 0 for the
        missions after the episode's end (there are none)."""
        if self._streams is None:
            raise RuntimeError("forecast() called before reset()")
        demand = self.params.demand
        b = self.batch_size
        if demand is None or not demand.forecast:
            return np.zeros((b, 0))
        assert self._demand is not None
        t = self.missions_elapsed[:, None] + np.arange(1, demand.forecast + 1)
        out = np.take_along_axis(self._demand, t, axis=1)
        if self._demand_noise is not None:
            z = self._demand_noise[np.arange(b), self.missions_elapsed]  # (B, H) float32
            out *= np.maximum(1.0 + demand.forecast_noise * z.astype(np.float64), 0.0)
        out[t >= self.params.max_cycles] = 0.0  # no mission after the episode's end
        return out

    # -- episodes ----------------------------------------------------------------------------
    def reset(self, seeds: Sequence[SeedLike]) -> None:
        """Start one episode per seed (``None`` draws fresh OS entropy)."""
        if len(seeds) < 1:
            raise ValueError("reset needs at least one episode seed")
        n, c = self.n_uavs, self.n_components
        per_fleet = n * c * BYTES_PER_COMPONENT + self.extra_bytes(n, c) + self._demand_bytes
        if len(seeds) * per_fleet > MAX_BATCH_BYTES:
            raise ValueError(
                f"a batch of {len(seeds)} fleets of {n} UAVs needs about "
                f"{len(seeds) * per_fleet / 1024**3:.4g} GiB, above MAX_BATCH_BYTES = "
                f"{MAX_BATCH_BYTES / 1024**3:.4g} GiB; step fewer fleets at once"
            )
        fleet, gens, roots = self._draw_episodes(seeds)
        b = len(seeds)
        self.health = fleet["health"]
        self.factor = fleet["factor"]
        self.threshold = fleet["threshold"]
        self.severity = fleet["severity"]
        self._log_severity = np.log(self.severity)
        if self._wear_full[0].shape != self.health.shape:
            mean, var = (
                _readonly(np.broadcast_to(x, self.health.shape).copy())
                for x in (self._wear_mean, self._wear_var)
            )
            self._wear_full = mean, var
        self._status = np.zeros((b, n), dtype=np.int8)
        self._fill_due = True  # whether the queue must be looked at after the next mission
        if self._every_uav.shape != (b, n):
            # Constant arrays of the outcomes, read-only, so that outcomes may hold them and
            # nobody can write into another's (kept over resets of the same batch shape).
            self._no_component = _readonly(np.full((b, n), -1, dtype=np.int64))
            self._no_pair = _readonly(np.full((b, 2), -1, dtype=np.int64))
            self._no_uav = _readonly(np.zeros((b, n), dtype=bool))
            self._no_fleet = _readonly(np.zeros(b, dtype=bool))
            self._no_cost = _readonly(np.zeros(b))
            self._every_uav = _readonly(np.ones((b, n), dtype=bool))
            self._every_fleet = _readonly(np.ones(b, dtype=bool))
        self._clock = np.zeros((b, n), dtype=np.int64)
        self._ticket = np.full((b, n), -1, dtype=np.int64)
        self._renewals = np.zeros((b, n), dtype=np.int64)
        self._pending = np.zeros((b, n, c), dtype=bool)
        self.missions_elapsed = np.zeros(b, dtype=np.int64)
        """(B,) missions of the episode so far."""
        self.terminated = np.zeros(b, dtype=bool)
        """(B,) every UAV is lost: the episode is over."""
        self.truncated = np.zeros(b, dtype=bool)
        """(B,) the episode reached ``max_cycles`` missions."""
        self.total_failures = np.zeros(b, dtype=np.int64)
        self.total_maintenance = np.zeros(b, dtype=np.int64)
        self._calm = True  # every fleet running, every UAV up (_refresh_calm)
        self._renewal_roots: list[np.random.SeedSequence | None] = roots
        self._renewal_gens: list[dict[int, np.random.Generator]] = [{} for _ in range(b)]
        self._streams = MissionNoiseStreams(gens, (n, c, 2), self.mission_params)
        self._demand = fleet.get("demand")
        self._demand_noise = fleet.get("demand_noise")
        self._draw_mission()

    def _draw_episodes(
        self, seeds: Sequence[SeedLike]
    ) -> tuple[dict[str, np.ndarray], list[_Generators], list[np.random.SeedSequence | None]]:
        """The initial fleets (stacked), the (mission, noise) generators and the renewal roots
        of new episodes, one per seed, each drawn from its own streams in the order given."""
        fleet_rngs, gens, roots, demands = [], [], [], []
        demand = self.params.demand
        for seed in seeds:
            ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
            spawned = ss.n_children_spawned  # (a sequence used before spawns children after)
            fleet_rng, mission_rng, noise_rng, renewal = spawn_maintained_streams(
                ss, renewals=not self.params.failure_ends
            )
            fleet_rngs.append(fleet_rng)
            gens.append((mission_rng, noise_rng))
            roots.append(renewal)
            if demand is not None:  # the child after the four: what ss.spawn(5)[4] would be
                child = np.random.SeedSequence(
                    ss.entropy, spawn_key=(*ss.spawn_key, spawned + 4), pool_size=ss.pool_size
                )
                ss.spawn(1)  # (counted, so that a later spawn of ss does not repeat it)
                rng = np.random.Generator(np.random.PCG64(child))
                length = self.params.max_cycles + demand.forecast + 1
                demands.append(draw_demand(rng, demand, length))
        fleet = draw_fleets(fleet_rngs, self.n_uavs, self.layout, self.degradation)
        if demands:
            fleet["demand"] = np.stack([d for d, _ in demands])
            if demands[0][1] is not None:
                fleet["demand_noise"] = np.stack([cast(np.ndarray, z) for _, z in demands])
        return fleet, gens, roots

    def reset_fleets(self, indices: Sequence[int] | np.ndarray, seeds: Sequence[SeedLike]) -> None:
        """Start new episodes in some slots of the batch only (auto-reset for vector envs).

        Slot ``indices[k]`` then runs exactly the episode that ``reset([seeds[k]])`` would: its
        UAVs and hidden parameters, the hangar (status, clocks, queue tickets, parts pending
        renewal), its counters and flags, its mission, noise and renewal streams and its upcoming
        mission. The other slots are left as they were, bit for bit.

        ``indices`` are slot numbers (ints; negative ones count from the end, as numpy's); a
        slot given twice is reset twice, in the order given (the last seed's episode stays; every
        seed is drawn from, as one ``reset_fleets`` call per pair would). Everything is checked
        before any slot changes: an index that is not an integer is a ``TypeError``, one out of
        the batch an ``IndexError``, as many indices as seeds a ``ValueError``, and a seed that
        ``numpy.random.SeedSequence`` refuses its error. ``reset_fleets([], [])`` does nothing.
        """
        if self._streams is None:
            raise RuntimeError("reset_fleets() called before reset()")
        slots = self._slot_indices(indices)
        if len(slots) != len(seeds):
            raise ValueError(f"{len(slots)} indices but {len(seeds)} seeds")
        if not slots:
            return
        fleet, gens, roots = self._draw_episodes(seeds)  # (every seed, in order: its streams)
        last = {i: k for k, i in enumerate(slots)}  # a slot given twice: its last episode
        keep = list(last.values())
        idx = np.array(list(last), dtype=np.intp)
        if len(keep) != len(slots):
            fleet = {name: value[keep] for name, value in fleet.items()}
            gens = [gens[k] for k in keep]
            roots = [roots[k] for k in keep]
        self._reset_slots(idx, fleet, gens, roots)

    def _slot_indices(self, indices: Sequence[int] | np.ndarray) -> list[int]:
        """``indices`` as slot numbers in ``[0, B)`` (see :meth:`reset_fleets` for the errors)."""
        b = self.batch_size
        if (
            type(indices) is list
            and all(type(i) is int for i in indices)
            and (not indices or (-b <= min(indices) and max(indices) < b))
        ):
            return [i % b for i in indices]  # the vector envs' auto-resets: checked at once
        if isinstance(indices, np.ndarray):
            if indices.ndim != 1:
                raise ValueError(
                    f"indices must be one-dimensional (one slot each), got shape {indices.shape}"
                )
            if indices.size and indices.dtype.kind not in "iu":
                raise TypeError(f"indices must be integers, got dtype {indices.dtype}")
            indices = indices.tolist()
        elif isinstance(indices, str | bytes) or not isinstance(indices, Sequence):
            raise TypeError(f"indices must be a sequence of slot numbers, got {indices!r:.80}")
        slots = []
        for i in indices:
            if isinstance(i, bool | np.bool_) or not isinstance(i, int | np.integer):
                raise TypeError(f"indices must be integers (slot numbers), got {i!r:.80}")
            if not -b <= i < b:
                raise IndexError(f"index {i} is out of bounds for axis 0 with size {b}")
            slots.append(int(i) % b)
        return slots

    def _reset_slots(
        self,
        idx: np.ndarray,
        fleet: dict[str, np.ndarray],
        gens: list[_Generators],
        roots: list[np.random.SeedSequence | None],
    ) -> None:
        """New episodes in the distinct slots ``idx`` (drawn by :meth:`_draw_episodes`): what
        :meth:`reset` sets for a fleet, written with one indexed assignment per array."""
        assert self._streams is not None
        for name in ("health", "factor", "threshold", "severity"):
            getattr(self, name)[idx] = fleet[name]
        self._log_severity[idx] = np.log(fleet["severity"])
        self._status[idx] = UP
        self._clock[idx] = 0
        self._ticket[idx] = -1
        self._renewals[idx] = 0
        self._pending[idx] = False
        self.missions_elapsed[idx] = 0
        self.terminated[idx] = False
        self.truncated[idx] = False
        self.total_failures[idx] = 0
        self.total_maintenance[idx] = 0
        for i, root in zip(idx.tolist(), roots, strict=True):
            self._renewal_roots[i] = root
            self._renewal_gens[i] = {}
        # (_fill_due stays: a new fleet has no queue, and the others' is as it was.)
        # The slots' upcoming missions come from their new streams, the rest of the buffered
        # chunk too (MissionNoiseStreams.replace_many).
        d, p, z = self._streams.replace_many(idx, gens)
        self.mission_distance[idx], self.cruise_fraction[idx], self._noise[idx] = d, p, z
        if self._demand is not None:
            self._demand[idx] = fleet["demand"]
            if self._demand_noise is not None:
                self._demand_noise[idx] = fleet["demand_noise"]
            self._apply_demand()
        self._hover, self._cruise = (
            _readonly(x) for x in _legs(self.mission_distance, self.cruise_fraction)
        )
        self._refresh_calm()

    def _refresh_calm(self) -> None:
        """Whether every fleet is running and every UAV is up: the usual mission's condition,
        kept so that a step needs no look at the arrays to know it (set again wherever the
        status or the episodes' flags change otherwise than by a usual mission)."""
        self._calm = not (
            np.count_nonzero(self._status)
            or np.count_nonzero(self.terminated)
            or np.count_nonzero(self.truncated)
        )

    @property
    def done(self) -> np.ndarray:
        """(B,) bool: the episode is over (terminated or truncated); a new array."""
        return self.terminated | self.truncated

    def _draw_mission(self) -> None:
        assert self._streams is not None
        self.mission_distance, self.cruise_fraction, self._noise = self._streams.next()
        if self._demand is None:
            self._hover, self._cruise = self._streams.legs()
        else:
            self._apply_demand()
            self._hover, self._cruise = (
                _readonly(x) for x in _legs(self.mission_distance, self.cruise_fraction)
            )

    def _apply_demand(self) -> None:
        """The upcoming missions' distances from the demand (the streams' cruise fractions and
        noise kept); a fleet whose episode is over stays at its last mission."""
        assert self._demand is not None
        rows = np.arange(len(self._demand))
        self.mission_distance = self._demand[rows, self.missions_elapsed]

    def upcoming_legs(self) -> tuple[np.ndarray, np.ndarray]:
        """``(mission_hover, mission_cruise)`` of the upcoming mission, (B,) read-only."""
        return self._hover, self._cruise

    # -- availability (read-only views) ------------------------------------------------------
    @property
    def status(self) -> np.ndarray:
        """(B, N) int8: ``UP``, ``REPAIR``, ``MAINTENANCE``, ``QUEUED`` or ``LOST`` (read-only)."""
        return _readonly(self._status.view())

    @property
    def up(self) -> np.ndarray:
        """(B, N) bool: the UAV flies the upcoming mission (unless it starts maintenance)."""
        return self._status == UP

    @property
    def clock(self) -> np.ndarray:
        """(B, N) missions left in the hangar (0 if not in it; read-only)."""
        return _readonly(self._clock.view())

    @property
    def renewals(self) -> np.ndarray:
        """(B, N) renewals so far of each UAV (the draws of its renewal stream used; read-only)."""
        return _readonly(self._renewals.view())

    @property
    def hangar_occupancy(self) -> np.ndarray:
        """(B,) UAVs in the hangar (repair or maintenance)."""
        s = self._status
        if not np.count_nonzero(s):
            return np.zeros(len(s), dtype=np.int64)
        return ((s == REPAIR) | (s == MAINTENANCE)).sum(axis=1)

    @property
    def queue_length(self) -> np.ndarray:
        """(B,) failed UAVs waiting for a hangar slot."""
        s = self._status
        if not np.count_nonzero(s):
            return np.zeros(len(s), dtype=np.int64)
        return (s == QUEUED).sum(axis=1)

    @property
    def hangar_capacity(self) -> int:
        """``hangar_slots``, or ``n_uavs`` when unlimited (None)."""
        return self._slots

    def down_for(self) -> np.ndarray:
        """(B, N) int64: upcoming missions the UAV will miss (0 if up, -1 if lost).

        Exact for queued UAVs too: the queue is FIFO, queued repairs take freed slots before any
        maintenance request can, and later failures queue behind, so each waits for the slots
        freed by the UAVs ahead of it."""
        out = self._clock.copy()
        s = self._status
        if not np.count_nonzero(s):
            return out
        out[s == LOST] = -1
        queued = s == QUEUED
        if np.count_nonzero(queued):
            r = self.params.repair_time
            assert r is not None
            for b in np.flatnonzero(queued.any(axis=1)).tolist():
                # (one fleet's few UAVs: Python numbers, quicker than numpy calls)
                status, clock = s[b].tolist(), self._clock[b].tolist()
                heap = [t for t, x in zip(clock, status, strict=True) if x in _HANGAR]
                heap += [0] * (self._slots - len(heap))  # (a free slot: none while queued)
                heapq.heapify(heap)
                order = self._queue_order(b, self._ticket[b].tolist(), status)
                waits = []
                for _ in order:  # the queue is non-empty only while the hangar is full
                    t = heapq.heapreplace(heap, heap[0] + r)  # the first slot to free
                    waits.append(t + r)
                out[b, order] = waits
        return out

    def _queue_order(
        self, b: int, ticket: list[int] | None = None, status: list[int] | None = None
    ) -> list[int]:
        """Fleet ``b``'s queued UAVs, first failed first (then lowest index); ``ticket`` and
        ``status``: that fleet's rows as lists, if at hand."""
        ticket = self._ticket[b].tolist() if ticket is None else ticket
        status = self._status[b].tolist() if status is None else status
        return sorted((i for i, x in enumerate(status) if x == QUEUED), key=ticket.__getitem__)

    _FLEET_STATE = (
        "health", "factor", "threshold", "severity", "_status", "_clock", "_ticket", "_renewals",
        "_pending", "missions_elapsed", "terminated", "truncated",
    )  # fmt: skip

    def assume(
        self,
        src: MaintainedFleets,
        index: np.ndarray,
        hidden: dict[str, np.ndarray] | None = None,
    ) -> None:
        """Put fleet ``j`` of this batch in the state of ``src``'s fleet ``index[j]`` (its UAVs,
        the hangar and the upcoming mission), keeping this batch's own random streams for
        everything after: copies for a planner that must not see ``src``'s future.
        ``hidden`` replaces the copies' ``factor``, ``threshold`` and ``severity`` (each
        ``(len(index), N, C)``: what a planner believes of the hidden parameters)."""
        index = np.asarray(index)
        if self._streams is None or len(index) != self.batch_size:
            raise ValueError(f"assume() needs a reset batch of {len(index)} fleets first")
        for name in self._FLEET_STATE:
            setattr(self, name, np.array(getattr(src, name)[index]))
        for name, value in (hidden or {}).items():
            if name not in ("factor", "threshold", "severity"):
                raise ValueError(f"hidden has {name!r}; only factor, threshold, severity")
            if np.shape(value) != self.health.shape:
                raise ValueError(f"hidden {name!r} has shape {np.shape(value)}, not "
                                 f"{self.health.shape}")  # fmt: skip
            setattr(self, name, np.array(value, dtype=float))
        self._log_severity = np.log(self.severity)
        if self._demand is not None:
            # The copies know what src's policy sees (the upcoming mission and the forecast,
            # noisy or not), and draw the rest of their demand themselves (their own paths:
            # the regime at the window's end need not go on after it).
            assert src._demand is not None
            t = self.missions_elapsed[:, None] + np.arange(1, self.forecast_length + 1)
            np.put_along_axis(self._demand, t, src.forecast()[index], axis=1)
            if self._demand_noise is not None:  # the copies' forecasts: exact, of their demand
                self._demand_noise = np.zeros_like(self._demand_noise)
        self.mission_distance = np.array(src.mission_distance[index])
        if self._demand is not None:
            self._demand[np.arange(len(index)), self.missions_elapsed] = self.mission_distance
        self.cruise_fraction = np.array(src.cruise_fraction[index])
        self._hover, self._cruise = (
            _readonly(x) for x in _legs(self.mission_distance, self.cruise_fraction)
        )
        self._refresh_calm()

    def hidden_state(self) -> dict[str, np.ndarray]:
        """Privileged view (for an oracle and analysis only), each (B, N, C): the hidden
        parameters of the components in place now (renewed ones included)."""
        return {
            "threshold": self.threshold,
            "severity": self.severity,
            "factor": self.factor,
            "wear_mean": np.broadcast_to(self._wear_mean, self.health.shape),
            "wear_var": np.broadcast_to(self._wear_var, self.health.shape),
            "pre_onset_growth": np.full(self.health.shape, self.degradation.pre_onset_growth),
        }

    # -- one mission -------------------------------------------------------------------------
    def step(
        self,
        allocation: np.ndarray,
        maintain: np.ndarray | None = None,
        *,
        on_simplex: bool | None = None,
    ) -> MaintenanceOutcome:
        """Fly the upcoming mission of every fleet.

        Args:
            allocation: (B, N) non-negative finite share weights, typically on the simplex over
                the up UAVs (trusted: the env validates them). Only the UAVs that fly count: the
                weights of the others (down, or starting maintenance now) are dropped and the
                rest normalised; all zero among them is an equal split among them.
            maintain: (B, N) bool preventive maintenance requests (None: none); only up UAVs'
                count.
            on_simplex: ``allocation`` is on the simplex already (v0's views and harness
                normalise it; with :data:`V0_RULES` every UAV of a running fleet flies): flown
                as given, not normalised again, which would change its last bits. None: the
                class's :attr:`ON_SIMPLEX` (False; :class:`FleetSimulator`'s True).

        Order of events: (2) requests take the free hangar slots (lowest index first), (3) the
        mission is flown by the up UAVs, clocks of UAVs in the hangar advance, (4) failed UAVs
        join the queue (or are lost), then (1) for the next mission, UAVs whose time is up come
        back renewed and queued repairs take the freed slots (FIFO).

        A UAV that does not fly (down, starting maintenance, or in a fleet whose episode is over)
        flies distance 0, which wears exactly 0 and leaves its factor as it is: its state is
        carried over, bit for bit, without its healths below 0 (if it failed) costing the
        integration anything (:meth:`_fly_some`); with nobody to fly nothing is integrated. The
        arrays ``health`` and ``factor`` are new ones after every mission (renewals then write
        into the new ones), as they always were.
        """
        if self._streams is None:
            raise RuntimeError("step() called before reset()")
        if on_simplex is None:
            on_simplex = self.ON_SIMPLEX
        b, n = self._status.shape
        if type(allocation) is not np.ndarray or allocation.dtype is not _F64:
            allocation = np.asarray(allocation, dtype=np.float64)
        if allocation.shape != (b, n):
            raise ValueError(f"allocation has shape {allocation.shape}; expected {(b, n)}")
        all_live = self._calm or not (
            np.count_nonzero(self.terminated) or np.count_nonzero(self.truncated)
        )
        live = self._every_fleet if all_live else ~(self.terminated | self.truncated)
        quiet = self._calm  # every UAV of every fleet flies, unless some start maintenance now
        if maintain is None:
            started = refused = ignored = self._no_uav
        else:
            started, refused, ignored = self._requests(maintain, live)
            quiet = quiet and not np.count_nonzero(started)
        fly: np.ndarray | None = None
        if quiet:
            share = allocation if on_simplex else self._shares(allocation)
        else:
            fly = self._status == UP
            if not all_live:
                fly &= live[:, None]
            if on_simplex:
                share = allocation * fly
            else:  # (with nobody to fly, _normalise's zeros)
                share = (
                    _masked_shares(allocation, fly) if np.count_nonzero(fly) else np.zeros((b, n))
                )
        hover, cruise = share * self._hover[:, None], share * self._cruise[:, None]
        per_uav, capped = share * self.mission_distance[:, None], None
        if self.uav_range != math.inf:
            hover, cruise, per_uav, capped = self._cap(share, hover, cruise, per_uav)
        if quiet:
            failures = self._fly_all(hover, cruise)
            if failures is None and capped is None:
                # The usual mission: every UAV flew, none failed, no cap, nobody in the hangar.
                return self._usual_outcome(share, hover, cruise, per_uav, started, refused, ignored)
            flew = self._every_uav.copy()
        else:
            assert fly is not None
            flew = fly
            if np.count_nonzero(fly):
                failures = self._fly_some(fly, hover, cruise)
            else:
                self._fly_none()
                failures = None
        pay = self._pay(flew, per_uav, capped, failures, started)
        in_hangar = None if quiet else self._advance_clocks(live, all_live)
        failed_component, first_failure = self._fail(failures)
        returned = self._return_and_queue(in_hangar, failures)
        terminated, truncated = self._episode_ends(live, all_live, failures)
        self._refresh_calm()
        outcome = MaintenanceOutcome(
            **pay,
            distance=self.mission_distance,
            cruise_fraction=self.cruise_fraction,
            share=share,
            hover=hover,
            cruise=cruise,
            flown=per_uav,
            flew=flew,
            failed=np.zeros((b, n), dtype=bool) if failures is None else failures[0],
            failed_component=failed_component,
            first_failure=first_failure,
            maintenance_started=started,
            maintenance_refused=refused,
            maintenance_ignored=ignored,
            returned=returned,
            terminated=terminated,
            truncated=truncated,
            active=live,
        )
        self._draw_mission()
        return outcome

    # The rules of a mission, in the order of events of step().
    def _requests(
        self, maintain: np.ndarray, live: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(2) Maintenance requests of up UAVs take the free hangar slots, lowest index first:
        ``(started, refused, ignored)``, each (B, N); the started ones leave for the hangar."""
        status = self._status
        b, n = status.shape
        started = refused = ignored = self._no_uav
        maintain = np.asarray(maintain, dtype=bool)
        if maintain.shape != (b, n):
            raise ValueError(f"maintain has shape {maintain.shape}; expected {(b, n)}")
        if not np.count_nonzero(maintain):
            return started, refused, ignored
        p = self.params
        requests = maintain & (status == UP) & live[:, None]
        if not p.preventive:
            return started, refused, requests
        if np.count_nonzero(requests):
            free = self._slots - self.hangar_occupancy
            rank = np.cumsum(requests, axis=1)  # lowest agent index served first
            started = requests & (rank <= free[:, None])
            refused = requests & ~started
            status[started] = MAINTENANCE
            assert p.maintenance_time is not None
            self._clock[started] = p.maintenance_time
            self._pending[started] = True  # the whole UAV is renewed
        return started, refused, ignored

    def _cap(
        self, share: np.ndarray, hover: np.ndarray, cruise: np.ndarray, flown: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """(3) The range cap on the legs each UAV flies (``flown = share D``): ``(hover, cruise,
        flown, capped)``, ``flown = min(share D, uav_range)`` and ``capped`` (B, N) where the cap
        bit (None: nowhere, and the legs as given)."""
        over = flown > self.uav_range
        if not np.count_nonzero(over):
            return hover, cruise, flown, None
        d = self.mission_distance[:, None]
        eff = np.where(over, self.uav_range / np.where(over, d, 1.0), share)
        capped = np.minimum(flown, self.uav_range)
        return eff * self._hover[:, None], eff * self._cruise[:, None], capped, over

    def _pay(
        self,
        flew: np.ndarray,
        per_uav: np.ndarray,
        capped: np.ndarray | None,
        failures: Failures | None,
        started: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """The mission's reward and costs (the outcome's fields of that name); counts the
        failures and the visits started."""
        b = len(flew)
        # covered distance: D where nothing is capped (exactly v0's reward), else the sum
        covered = np.where(flew.any(axis=1), self.mission_distance, 0.0)
        if capped is not None:
            rows = capped.any(axis=1)
            sums = per_uav.sum(axis=1)
            covered = np.where(rows, sums, covered)
        if failures is None:
            n_fail = np.zeros(b, dtype=np.int64)
            mission_reward = covered.copy()
        else:
            n_fail = np.bincount(failures[1], minlength=b)
            mission_reward = np.where(n_fail == 0, covered, 0.0)
            self.total_failures += n_fail
        if np.count_nonzero(started):
            n_started = started.sum(axis=1)
            self.total_maintenance += n_started
        else:
            n_started = np.zeros(b, dtype=np.int64)
        repair_costs = self.params.repair_cost * n_fail
        maintenance_costs = self.params.maintenance_cost * n_started
        return {
            "reward": mission_reward - repair_costs - maintenance_costs,
            "mission_reward": mission_reward,
            "repair_costs": repair_costs,
            "maintenance_costs": maintenance_costs,
            "covered": covered,
        }

    def _advance_clocks(self, live: np.ndarray, all_live: bool) -> np.ndarray | None:
        """End of the mission: the clocks of the UAVs in the hangar advance; returns where they
        are (None: nowhere)."""
        status = self._status
        in_hangar = (status == REPAIR) | (status == MAINTENANCE)
        if not all_live:
            in_hangar &= live[:, None]
        if not np.count_nonzero(in_hangar):
            return None
        self._clock -= in_hangar
        return in_hangar

    def _fail(self, failures: Failures | None) -> tuple[np.ndarray, np.ndarray]:
        """(4) Failed UAVs: their failed modules are marked for renewal, and they queue for the
        hangar (or are lost); returns the outcome's ``failed_component`` and
        ``first_failure``."""
        failed_component = self._no_component.copy()
        first_failure = self._no_pair.copy()
        if failures is None:
            return failed_component, first_failure
        _, fb, fi, neg, progress_failed = failures  # rows (k, C): fleet, then agent index
        if not self.params.failure_ends:  # (V0_RULES: the episode ends, nothing is renewed)
            # every component of a module with a component below 0
            self._pending[fb, fi] = neg @ self._same_module
        repairable = self.params.repairable
        self._status[fb, fi] = QUEUED if repairable else LOST
        if repairable:
            self._ticket[fb, fi] = self.missions_elapsed[fb] * self.n_uavs + fi
        when = self._timeline(progress_failed, fb)
        failed_component[fb, fi], first_failure = fleet_first_crossings(when, fb, fi, first_failure)
        return failed_component, first_failure

    def _return_and_queue(
        self, in_hangar: np.ndarray | None, failures: Failures | None
    ) -> np.ndarray:
        """(1) For the next mission: UAVs whose time is up come back renewed, then queued
        repairs take the free slots; returns the outcome's ``returned``."""
        returned: np.ndarray | None = None
        if in_hangar is not None:
            back = in_hangar & (self._clock == 0)
            if np.count_nonzero(back):
                returned = back
                self._renew(back)
        # A queue left by the previous mission found no free slot; only a return frees one, and
        # only a failure starts a queue where there was none.
        if failures is not None or returned is not None or self._fill_due:
            queued = self._status == QUEUED
            if np.count_nonzero(queued):
                self._fill_hangar(queued)
            self._fill_due = False
        return np.zeros(self._status.shape, dtype=bool) if returned is None else returned

    def _episode_ends(
        self, live: np.ndarray, all_live: bool, failures: Failures | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The episode's clock advances; ``(terminated, truncated)`` of this mission: a failure
        (:data:`V0_RULES`) or every UAV lost, or the horizon reached."""
        p = self.params
        self.missions_elapsed += live
        if failures is not None and p.failure_ends:
            terminated = np.zeros(len(live), dtype=bool)
            terminated[failures[1]] = True
            terminated &= live
            truncated = live & ~terminated & (self.missions_elapsed >= p.max_cycles)
        elif failures is not None and not p.repairable:
            terminated = live & (self._status == LOST).all(axis=1)
            truncated = live & ~terminated & (self.missions_elapsed >= p.max_cycles)
        else:  # nobody lost in this mission: a fleet all lost before is done already
            terminated = np.zeros(len(live), dtype=bool)
            truncated = self.missions_elapsed >= p.max_cycles
            if not all_live:
                truncated &= live
        self.terminated = self.terminated | terminated
        self.truncated = self.truncated | truncated
        return terminated, truncated

    def _fly_all(self, hover: np.ndarray, cruise: np.ndarray) -> Failures | None:
        """Integrate the mission of every UAV of the batch; return its failures (None: none)."""
        flown = np.where(self._is_hover, hover[..., None], cruise[..., None])
        health, factor, progress = integrate_mission(
            self.health,
            self.factor,
            self.threshold,
            self._log_severity,
            flown,
            self._noise,
            self._wear_full[0],
            self._wear_full[1],
            self._log_pre_growth,
        )
        self.health, self.factor = health, factor
        return _failures(health, progress)

    def _fly_none(self) -> None:
        """:meth:`_fly_all` where nobody flies: nothing changes (new arrays, as always)."""
        self.health, self.factor = self.health.copy(), self.factor.copy()

    def _fly_some(self, fly: np.ndarray, hover: np.ndarray, cruise: np.ndarray) -> Failures | None:
        """:meth:`_fly_all` where only the UAVs ``fly`` (B, N) fly.

        The others fly distance 0 (their shares are 0), which wears exactly 0 and leaves the
        factor as it is (``h - 0`` and ``f * (1 + 0)``, bit for bit): integrated with the batch,
        their state is carried over. But a UAV that failed and waits (repair, queue) or is lost
        has healths below 0, which keep the integration's failure branch busy at every mission:
        where they are many for the batch, or the batch is small (a few calls cost more than
        the arrays), the UAVs that do not fly are integrated at health 1 instead and their own
        healths put back after. The formulas are elementwise, so either way every UAV gets the
        very bits the integration of the whole batch gives it.
        """
        flown = np.where(self._is_hover, hover[..., None], cruise[..., None])
        waiting = np.count_nonzero(_FAILED.take(self._status))
        flying = None
        if waiting and (waiting * 8 >= fly.size or self.health.size <= SMALL_BATCH):
            flying = fly[..., None]
        health, factor, progress = integrate_mission(
            self.health if flying is None else np.where(flying, self.health, 1.0),
            self.factor,
            self.threshold,
            self._log_severity,
            flown,
            self._noise,
            self._wear_full[0],
            self._wear_full[1],
            self._log_pre_growth,
        )
        self.health = health if flying is None else np.where(flying, health, self.health)
        self.factor = factor
        return _failures(health, progress, None if flying is not None else fly)

    def _usual_outcome(
        self,
        share: np.ndarray,
        hover: np.ndarray,
        cruise: np.ndarray,
        flown: np.ndarray,
        started: np.ndarray,
        refused: np.ndarray,
        ignored: np.ndarray,
    ) -> MaintenanceOutcome:
        """The outcome (and the bookkeeping) of a mission every UAV of every fleet flew, none
        failed and none was capped: the general path's numbers, without its work (its
        constant arrays are the batch's read-only ones)."""
        d = self.mission_distance
        self.missions_elapsed += 1
        # d - 0.0 - 0.0 (the general path's operations) is d, bit for bit; one read-only copy
        # for the three (the distances are the streams' buffer)
        reward = d.copy()
        reward.flags.writeable = False
        no_uav, no_cost = self._no_uav, self._no_cost
        outcome = MaintenanceOutcome(  # (positional, in the fields' order: the usual mission)
            reward, reward, no_cost, no_cost, d, self.cruise_fraction, reward,
            share, hover, cruise, flown, self._every_uav, no_uav, self._no_component,
            self._no_pair, started, refused, ignored, no_uav, self._no_fleet,
            self.missions_elapsed >= self.params.max_cycles, self._every_fleet,
        )  # fmt: skip
        if np.count_nonzero(outcome.truncated):
            self.truncated = self.truncated | outcome.truncated
            self._calm = False
        self._draw_mission()
        return outcome

    def _shares(self, weights: np.ndarray) -> np.ndarray:
        """Normalise ``weights`` over every UAV (``weights / sum``, as v0)."""
        with np.errstate(over="ignore"):  # a sum beyond float64: _normalise's business
            total = np.add.reduce(weights, axis=1, keepdims=True)
        if _nonzero_finite(total):
            return weights / total
        return _normalise(weights, np.ones(weights.shape, dtype=bool))

    def _timeline(self, progress: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """When on the mission's timeline each component of the failed UAVs crossed 0
        (``progress`` (k, C) of failed UAVs in fleets ``rows``: the fraction of its own leg;
        ``inf``: never): the order in which a mission's crossings happen."""
        if self.mission_params.segment_order == "hover_first":
            pf = self.cruise_fraction[rows][:, None]
            return np.where(self._is_hover, (1.0 - pf) * progress, (1.0 - pf) + pf * progress)
        return progress

    def _renew(self, back: np.ndarray) -> None:
        """UAVs ``back`` leave the hangar: their marked components are new (health 1, factor
        ``initial_factor``, threshold and severity of the next draw of their renewal stream)."""
        fb, fi = np.nonzero(back)  # row-major, as the renewed components below
        gens = []
        for b, i in zip(fb.tolist(), fi.tolist(), strict=True):
            gen = self._renewal_gens[b].get(i)
            if gen is None:
                root = self._renewal_roots[b]
                assert root is not None, "a fleet under V0_RULES renews nothing"
                gen = self._renewal_gens[b][i] = _uav_stream(root, i)
            gens.append(gen)
        threshold, severity = self._renewal_draws(gens)  # whole UAVs: streams aligned
        mask = self._pending[fb, fi]  # (k, C): their components to renew
        renewed = self._pending & back[..., None]  # the same components, (B, N, C)
        new_severity = severity[mask]
        self.health[renewed] = 1.0
        self.factor[renewed] = self.degradation.initial_factor
        self.threshold[renewed] = threshold[mask]
        self.severity[renewed] = new_severity
        self._log_severity[renewed] = np.log(new_severity)
        self._pending[back] = False
        self._renewals[back] += 1
        self._status[back] = UP
        self._clock[back] = 0

    def _renewal_draws(self, gens: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """``(threshold, severity)``, each ``(len(gens), C)``: row ``j`` is the next whole new
        UAV of ``gens[j]``, what ``draw_fleets([gens[j]], 1, layout, degradation)`` draws, with
        the same generator calls in the same order (its initial healths are drawn and dropped:
        new parts have health 1) and the same elementwise arithmetic, without the rest of its
        work."""
        d = self.degradation
        c = self.layout.n_components
        threshold, u = np.empty((len(gens), c)), np.empty((len(gens), c))
        lo, hi = d.onset_threshold_range
        for j, gen in enumerate(gens):
            if d.initial_health_scheme == "sparse":
                gen.dirichlet(np.full(c, d.sparse_concentration), size=1)
            else:
                gen.uniform(*d.initial_health_range, size=(1, c))
            threshold[j] = gen.uniform(lo, hi, size=c)
            u[j] = gen.random(c)
        b_lo, b_hi = d.bearing_severity_range
        c_lo, c_hi = d.coil_severity_range
        severity = np.where(
            self.layout.is_bearing, b_lo + (b_hi - b_lo) * u, c_lo + (c_hi - c_lo) * u
        )
        return threshold, severity

    def _fill_hangar(self, queued: np.ndarray) -> None:
        """Queued repairs (``queued``, (B, N): the status is QUEUED) take the free slots, first
        failed first (then lowest index)."""
        r = self.params.repair_time
        assert r is not None
        s = self._status
        if self.params.hangar_slots is None:  # unlimited: every queued UAV finds a slot
            s[queued] = REPAIR
            self._clock[queued] = r
            self._ticket[queued] = -1
            return
        free = self._slots - ((s == REPAIR) | (s == MAINTENANCE)).sum(axis=1)
        rows = np.flatnonzero((free > 0) & queued.any(axis=1))
        if rows.size <= 2:  # a fleet or two: one at a time
            for b in rows.tolist():
                q = np.flatnonzero(queued[b])
                take = q[np.argsort(self._ticket[b, q], kind="stable")][: free[b]]
                s[b, take] = REPAIR
                self._clock[b, take] = r
                self._ticket[b, take] = -1
            return
        # Every row at once: each row's UAVs by ticket (tickets are distinct within a fleet),
        # the queued first; the first free[b] of them take the slots.
        never = np.iinfo(np.int64).max
        key = np.where(queued[rows], self._ticket[rows], never)
        order = np.argsort(key, axis=1, kind="stable")
        first = np.arange(self.n_uavs) < free[rows, None]
        k, j = np.nonzero(first & (np.take_along_axis(key, order, axis=1) != never))
        fleets, agents = rows[k], order[k, j]
        s[fleets, agents] = REPAIR
        self._clock[fleets, agents] = r
        self._ticket[fleets, agents] = -1

    # -- saving ------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """The whole batch state (arrays, generator states) for exact resumption."""
        if self._streams is None:
            raise RuntimeError("state_dict() called before reset()")
        state: dict = {k.lstrip("_"): np.array(getattr(self, k)) for k in self._STATE_ARRAYS}
        state["streams"] = self._streams.state_dict()
        state["renewal_roots"] = [
            None if r is None else (r.entropy, tuple(r.spawn_key), r.pool_size)
            for r in self._renewal_roots
        ]
        state["renewal_generators"] = [
            {i: g.bit_generator.state for i, g in gens.items()} for gens in self._renewal_gens
        ]
        for name in ("_demand", "_demand_noise"):
            value = getattr(self, name)
            state[name.lstrip("_")] = None if value is None else value.copy()
        return state

    def _check_demand_state(self, state: dict, b: int) -> None:
        """Refuse, before anything changes, a state whose demand arrays are not these fleets'
        (another scenario, forecast, horizon or forecast noise)."""
        demand = self.params.demand
        want: dict[str, tuple[int, ...] | None] = {"demand": None, "demand_noise": None}
        if demand is not None:
            length = self.params.max_cycles + demand.forecast + 1
            want["demand"] = (b, length)
            if demand.forecast_noise > 0 and demand.forecast > 0:
                want["demand_noise"] = (b, length, demand.forecast)
        for name, shape in want.items():
            value = state.get(name)
            got = None if value is None else tuple(np.shape(value))
            if got != shape:
                have = "none" if got is None else f"shape {got}"
                need = "none" if shape is None else f"shape {shape}"
                raise ValueError(
                    f"state's {name} arrays ({have}) are not these fleets' ({need}): it was "
                    "saved with another scenario, demand forecast, horizon or forecast noise"
                )

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output into fleets of the same configuration."""
        shape = np.shape(state["health"])
        if shape[1:] != (self.n_uavs, self.n_components):
            raise ValueError(
                f"state is for fleets of shape {shape[1:]}, these fleets have "
                f"({self.n_uavs}, {self.n_components})"
            )
        self._check_demand_state(state, shape[0])
        self.reset([0] * shape[0])  # buffers and generators of the right shape
        for k in self._STATE_ARRAYS:
            setattr(self, k, np.array(state[k.lstrip("_")]))
        self._log_severity = np.log(self.severity)
        for name in ("demand", "demand_noise"):
            value = state.get(name)
            setattr(self, f"_{name}", None if value is None else np.array(value))
        assert self._streams is not None
        self._streams.load_state_dict(state["streams"])
        self._renewal_roots = [
            None if r is None else np.random.SeedSequence(r[0], spawn_key=r[1], pool_size=r[2])
            for r in state["renewal_roots"]
        ]
        self._renewal_gens = []
        for b, gens in enumerate(state["renewal_generators"]):
            restored = {}
            root = self._renewal_roots[b]
            for i, s in gens.items():
                assert root is not None, "a fleet under V0_RULES renews nothing"
                g = _uav_stream(root, int(i))
                g.bit_generator.state = s
                restored[int(i)] = g
            self._renewal_gens.append(restored)
        self._hover, self._cruise = (
            _readonly(x) for x in _legs(self.mission_distance, self.cruise_fraction)
        )
        self._refresh_calm()


class FleetSimulator(MaintainedFleets):
    """``uav_fleet_v0``'s fleets, the paper's task: these fleets under :data:`V0_RULES`. Every
    UAV flies every mission and the first failure ends the episode (``terminated``); the
    allocation is on the simplex (the views and the harness normalise it) and flies as given.
    ``max_cycles`` truncates episodes as the views do (None: no horizon)."""

    def __init__(
        self,
        n_uavs: int,
        degradation: DegradationParams | dict | None = None,
        mission: MissionParams | dict | None = None,
        layout: ComponentLayout | dict | None = None,
        max_cycles: int | None = None,
    ) -> None:
        rules = V0_RULES if max_cycles is None else replace(V0_RULES, max_cycles=max_cycles)
        super().__init__(n_uavs, rules, degradation, mission, layout)

    ON_SIMPLEX = True
    """Allocations are on the simplex (the views and the harness normalise them)."""

    @property
    def mission_hover(self) -> np.ndarray:
        """(B,) hover distance of the upcoming mission (a new array)."""
        return _legs(self.mission_distance, self.cruise_fraction)[0]

    @property
    def mission_cruise(self) -> np.ndarray:
        """(B,) cruise distance of the upcoming mission (a new array)."""
        return _legs(self.mission_distance, self.cruise_fraction)[1]

    @property
    def missions_flown(self) -> np.ndarray:
        """(B,) missions flown, the failing one included (the paper's count)."""
        return self.missions_elapsed

    @property
    def missions_completed(self) -> np.ndarray:
        """(B,) missions completed successfully."""
        return self.missions_elapsed - self.terminated


def fleet_first_crossings(
    when: np.ndarray, fb: np.ndarray, fi: np.ndarray, out: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The first crossing of each failed UAV and of each fleet: ``when`` (k, C) the timeline
    of the components of the failed UAVs ``(fb, fi)`` (row-major: fleet, then UAV), ``out``
    (B, 2) the fleets' ``(uav, component)``, -1 where none failed (written in place). Returns
    ``(component (k,), out)``: each UAV's earliest component, and each fleet's earliest crossing,
    the lowest (UAV, component) on a tie (the order of v0's whole-fleet argmin)."""
    first = when.argmin(axis=1)
    earliest = when[np.arange(len(fb)), first]
    order = np.lexsort((first, fi, earliest, fb))
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = fb[order][1:] != fb[order][:-1]
    rows = order[keep]
    out[fb[rows], 0], out[fb[rows], 1] = fi[rows], first[rows]
    return first, out


def _failures(
    health: np.ndarray, progress: np.ndarray, fly: np.ndarray | None = None
) -> Failures | None:
    """The failures of a mission from the integrated ``health`` (None: none), among the UAVs
    ``fly`` (None: all; the others may have healths below 0 from an earlier failure)."""
    below = health < 0
    if not np.count_nonzero(below):
        return None
    # The UAVs with a component below 0, in row-major order, from the few components that are
    # (a reduction over every component of the batch costs more where failures are rare).
    b, n, c = below.shape
    uav = np.flatnonzero(below) // c
    first = np.empty(uav.size, dtype=bool)
    first[0] = True
    np.not_equal(uav[1:], uav[:-1], out=first[1:])
    uav = uav[first]
    fb, fi = uav // n, uav % n
    if fly is not None:
        keep = fly[fb, fi]
        if not np.count_nonzero(keep):
            return None
        fb, fi = fb[keep], fi[keep]
    failed = np.zeros((b, n), dtype=bool)
    failed[fb, fi] = True
    return failed, fb, fi, below[fb, fi], progress[fb, fi]


def _masked_shares(weights: np.ndarray, fly: np.ndarray) -> np.ndarray:
    """Rows of ``weights`` normalised over the UAVs ``fly`` (the others' weights dropped): what
    :func:`_normalise` gives, without its repairs where no row needs them."""
    w = np.where(fly, weights, 0.0)
    with np.errstate(over="ignore"):
        total = np.add.reduce(w, axis=1, keepdims=True)
    if _positive_finite(total):
        return w / total  # _normalise's division where every row's total is > 0 and finite
    return _normalise(w, fly)


def _nonzero_finite(x: np.ndarray) -> bool:
    """Whether every entry of ``x`` is nonzero and finite (not NaN)."""
    if x.size <= 8:  # a batch of a few fleets: Python compares them faster than numpy
        return all(v != 0.0 and -math.inf < v < math.inf for v in x.ravel().tolist())
    return np.count_nonzero(x) == x.size and bool(np.isfinite(x).all())


def _positive_finite(x: np.ndarray) -> bool:
    """Whether every entry of ``x`` is > 0 and finite (not NaN)."""
    if x.size <= 8:  # a batch of a few fleets: Python compares them faster than numpy
        return all(0.0 < v < math.inf for v in x.ravel().tolist())
    return np.count_nonzero((x > 0) & np.isfinite(x)) == x.size


def _normalise(w: np.ndarray, fly: np.ndarray) -> np.ndarray:
    """Rows of ``w`` (zero where not ``fly``) on the simplex over ``fly``: all zero is an equal
    split over ``fly``; a row with no UAV flying is all zero. Weights whose sum overflows are
    divided by their largest first (their ratios kept)."""
    w = np.array(w, dtype=np.float64)
    with np.errstate(over="ignore"):
        total = np.add.reduce(w, axis=1, keepdims=True)
    big = np.isinf(total[:, 0])
    if np.count_nonzero(big):
        w[big] /= w[big].max(axis=1, keepdims=True)
        total = np.add.reduce(w, axis=1, keepdims=True)
    zero = total[:, 0] == 0
    if np.count_nonzero(zero):
        w[zero] = fly[zero]
        total = np.add.reduce(w, axis=1, keepdims=True)
    return np.divide(w, total, out=np.zeros_like(w), where=total > 0)
