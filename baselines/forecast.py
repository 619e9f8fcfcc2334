"""Maintenance timing from a remaining-life estimate, the hangar and the demand forecast: the
rules and the forecast planner of the ``prescriptive`` scenario (:mod:`baselines.availability`
composes them with an allocation).

Every function takes a batch: ``left`` (B, N) missions each UAV can still fly (the filter's
estimate, or the truth for the privileged versions), the observation's ``up`` (B, N), the
upcoming mission's distance and, for the planner, the forecast (B, H). Each returns an
*urgency* (B, N): finite where the rule asks for a visit, lower first, ``inf`` elsewhere; the
caller requests the most urgent up UAVs, as many as the hangar has free slots.

- ``lull<a>/surge<b>``: :func:`demand_threshold` — ``life<a>`` while the upcoming mission is a
  lull's, ``life<b>`` while it is a surge's (the regimes are told apart by the distance).
- ``group<a>/<b>``: :func:`group_urgency` — the grouping rule: when any UAV is below ``a``
  missions left, it and every UAV below ``b`` are sent (as the hangar's slots allow), so the
  visits come in campaigns.
- ``deadline<k>``: :func:`deadline_urgency` — earliest deadline first, aware of the hangar:
  the ``j``-th most worn up UAV can start its visit ``(j // slots) * maintenance_time``
  missions from now at the earliest (counted from now: the hangar's present visits and queue
  are not read), so the rule sends the most worn UAVs, up to the last whose missions left less
  that wait fall below ``k``. With one slot and one UAV due it is ``life<k>``; it starts
  earlier where several UAVs wear out together. No forecast.
- ``lookahead+margin<k>`` (a planner): :func:`lookahead_urgency` — before every mission it
  plans the visits of the forecast window anew and requests the ones that start now. Each
  UAV's deadline is counted along the forecast (:func:`forecast_deadlines`: the missions it can
  fly at an equal share of the forecast distances under the range cap, not at an average
  mission's; none after the episode's end); earliest deadline first, each UAV due in the
  window takes the start, at the latest ``k`` missions before its deadline and where the hangar
  has a slot, that costs least: the distance its absence loses (in a surge the others cannot
  cover it under the range cap, in a lull nothing) plus the life it cuts short, valued at a
  visit's cost per mission of a new UAV's life.
"""

from __future__ import annotations

import numpy as np

from uav_fleet_env.core import ComponentLayout
from uav_fleet_env.core.demand import DemandParams

from .fluid import uav_capacity


def demand_threshold(
    left: np.ndarray, distance: np.ndarray, demand: DemandParams, lull: float, surge: float
) -> np.ndarray:
    """``lull<a>/surge<b>``'s urgency (module docstring); ``distance`` (B,) upcoming."""
    knob = np.where(distance > demand.surge_threshold, surge, lull)[:, None]
    return np.where(left < knob, left, np.inf)


def group_urgency(left: np.ndarray, up: np.ndarray, trigger: float, below: float) -> np.ndarray:
    """``group<a>/<b>``'s urgency (module docstring): once an up UAV has fewer than ``trigger``
    missions left, every up UAV with fewer than ``below`` is a candidate."""
    due = (up & (left < trigger)).any(axis=1, keepdims=True)
    return np.where(due & up & (left < below), left, np.inf)


def deadline_urgency(
    left: np.ndarray, up: np.ndarray, slots: int, visit: int, margin: float
) -> np.ndarray:
    """``deadline<k>``'s urgency (module docstring): ``slots`` hangar slots, ``visit`` missions
    per maintenance visit, ``margin`` the knob ``k``."""
    left = np.where(up, left, np.inf)
    order = np.argsort(left, axis=1, kind="stable")
    ranked = np.take_along_axis(left, order, axis=1)
    wait = (np.arange(left.shape[1]) // max(slots, 1)) * visit
    slack = ranked - wait  # (B, N): missions to spare of the j-th most worn up UAV
    late = slack < margin  # (B, N) by rank: its visit cannot wait any longer
    # the UAVs up to the last one that cannot wait (with several slots, no healthy one)
    last = np.where(late.any(axis=1), left.shape[1] - 1 - np.argmax(late[:, ::-1], axis=1), -1)
    due_ranked = np.arange(left.shape[1]) <= last[:, None]
    due = np.zeros_like(due_ranked)
    np.put_along_axis(due, order, due_ranked, axis=1)
    return np.where(due & up, left, np.inf)


def forecast_deadlines(
    remaining: np.ndarray,
    layout: ComponentLayout,
    up: np.ndarray,
    distances: np.ndarray,
    cruise_fraction: float,
    uav_range: float,
    mean_distance: float,
) -> np.ndarray:
    """(B, N) float: missions each UAV can fly along ``distances`` (B, 1 + H: the upcoming
    mission, then the forecast) at an equal share among the up UAVs under the range cap, with
    the missions' mean hover/cruise mix; past the forecast, at the mean distance's share.

    ``remaining`` (B, N, C) is the remaining-distance estimate (:func:`~.fluid.uav_capacity`
    turns it into hover and cruise capacities). A UAV that outlasts the forecast gets the
    forecast's length plus what it has left at the mean mission's share."""
    hover_cap, cruise_cap = uav_capacity(remaining, layout)
    n_up = np.maximum(up.sum(axis=1, keepdims=True), 1)
    flown = np.minimum(distances / n_up, uav_range)  # (B, 1 + H) per UAV
    ph, pc = 1.0 - cruise_fraction, cruise_fraction
    cum = np.cumsum(flown, axis=1)  # (B, K)
    k = distances.shape[1]
    # the first mission whose cumulative distance exceeds either capacity: its index
    need = np.minimum(
        np.divide(hover_cap, ph) if ph > 0 else np.inf,
        np.divide(cruise_cap, pc) if pc > 0 else np.inf,
    )  # (B, N): distance each UAV can fly at the mean mix
    dead = (cum[:, None, :] <= need[..., None]).sum(axis=2).astype(float)  # missions survived
    beyond = dead >= k
    if beyond.any():
        per = np.minimum(mean_distance / n_up, uav_range)
        extra = (need - cum[:, -1:]) / per
        dead = np.where(beyond, k + extra, dead)
    return dead


def lookahead_urgency(
    dead: np.ndarray,
    distances: np.ndarray,
    up: np.ndarray,
    down_for: np.ndarray,
    waiting: np.ndarray,
    repair_time: int,
    uav_range: float,
    slots: int,
    visit: int,
    margin: float,
    life_value: float,
) -> np.ndarray:
    """``lookahead+margin<k>``'s urgency (module docstring): a visit schedule over the
    forecast window, planned anew before every mission, whose first visits are requested now.

    Args:
        dead: (B, N) missions each UAV can fly along the forecast (:func:`forecast_deadlines`).
        distances: (B, K) the upcoming mission's distance, then the forecast.
        up: (B, N) bool, the UAVs up now.
        down_for: (B, N) missions until each UAV is back (0 if up, -1 if lost; the
            observation's ``missions_until_back``).
        waiting: (B, N) bool, the failed UAVs queued for a slot: each holds one for
            ``repair_time`` missions before it is back (the others down hold one until then).
        uav_range: distance a UAV flies at most per mission.
        slots, visit: hangar slots, missions per visit.
        margin: missions of safety: a UAV's visit starts at the latest ``margin`` missions
            before its deadline.
        life_value: what a mission of life cut short by an early visit costs (distance units).

    Earliest deadline first, each up UAV whose latest start falls in the window takes the
    start ``t`` that costs least: the distance its absence loses (missions ``t`` to
    ``t + visit - 1``: what the UAVs still up cannot fly under the range cap, less what they
    could not fly anyway) plus ``life_value`` per mission of life it cuts short
    (``dead - t``), among the starts where a slot is free and before its latest start; where
    none is, the earliest free start (it cannot wait). Its visit then holds a slot in the
    plan. The UAVs whose plan starts now are urgent, earliest deadline first."""
    b, n = dead.shape
    k = distances.shape[1]
    steps = np.arange(k)
    back = down_for[:, :, None]  # (B, N, 1)
    since = np.where(waiting, down_for - repair_time, 0)[:, :, None]  # its slot from then
    occupied = ((since <= steps) & (steps < back)).sum(axis=1).astype(float)  # (B, K) in use
    # (B, K) UAVs able to fly each mission: those up now, and those back from the hangar by then
    available = (up.sum(axis=1, keepdims=True) + ((back > 0) & (back <= steps)).sum(1)).astype(
        float
    )

    def lost(u: np.ndarray) -> np.ndarray:  # distance the UAVs u cannot fly of each mission
        return np.maximum(distances - np.maximum(u, 0.0) * uav_range, 0.0)

    latest = np.floor(dead - margin)  # (B, N) the last start that keeps the margin
    order = np.argsort(np.where(up, dead, np.inf), axis=1, kind="stable")
    n_start = k - visit + 1
    if n_start < 1:
        return np.where(up & (dead < margin), dead, np.inf)
    starts = np.arange(n_start)
    window = starts[:, None] + np.arange(visit)  # (S, visit) missions a visit at s holds
    now = np.zeros((b, n), dtype=bool)
    rows = np.arange(b)
    for j in range(n):
        i = order[:, j]
        plan = up[rows, i] & (latest[rows, i] < n_start)  # its visit is due in the window
        if not plan.any():
            continue
        free = (occupied[:, window] < slots).all(axis=2)  # (B, S)
        extra = lost(available - 1.0) - lost(available)  # (B, K): one more UAV down
        cost = extra[:, window].sum(axis=2) + life_value * np.maximum(
            dead[rows, i][:, None] - starts, 0.0
        )
        ok = free & (starts <= latest[rows, i][:, None])
        best = np.where(ok, cost, np.inf).argmin(axis=1)
        fallback = free.argmax(axis=1)  # the earliest free start (all busy: 0)
        start = np.where(ok.any(axis=1), best, fallback)
        held = plan[:, None] & (window[start][:, :, None] == steps).any(axis=1)  # (B, K)
        occupied += held
        available -= held
        now[rows, i] = plan & (start == 0)
    return np.where(now, dead, np.inf)
