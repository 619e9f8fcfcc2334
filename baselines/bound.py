"""An upper bound on the return of any ``uav_fleet_v1`` policy (PRIVILEGED): the row ``bound``.

A fluid relaxation of the episode, read from its hidden state and its whole future:

- the fleet's capacity is pooled: any UAV flies any share of any mission (no range cap, no
  downtime, no hangar limit), and every part is used to its expected end (no life is left
  unused at a renewal or at the episode's end);
- the fleet starts with the expected remaining hover and cruise distance of its UAVs (the
  oracle's :func:`~baselines.oracle.true_remaining`), and each renewal adds a new UAV's
  expected hover and cruise distance (:func:`~.fluid.new_uav_capacity`), at the cheaper of the two
  visit costs (a maintenance visit, or a repair after a failure).

Its return is the episode's mission distance less the cost of the fewest renewals whose
capacity covers the episode's hover and cruise demand (a fractional number of renewals: the
relaxation's optimum); that cost is its controllable cost. A policy may also fly less than the
demand (the range cap lets it): each renewal it saves so costs it at least the distance a
renewal buys (``min`` of a new UAV's hover and cruise distance), so a renewal is priced at the
smaller of its cost and that distance. No policy flies more than the missions' distance, so no
policy's mean return exceeds the bound's but by the wear noise's spread around the expected
lives (tested on the named policies and the oracles).

The score that normalises a policy on the bound is ``(policy - equal+rtf) / (bound -
equal+rtf)``.
"""

from __future__ import annotations

import numpy as np

from uav_fleet_env.core import DegradationParams, MissionParams
from uav_fleet_env.core.maintenance import MaintainedFleets, MaintenanceParams

from .fluid import new_uav_capacity, uav_capacity
from .oracle import true_remaining
from .outcomes import AvailabilityMetrics

BOUND = "bound"
"""The bound's row name in results (``"privileged": true``)."""


def renewal_bound(
    n_uavs: int,
    params: MaintenanceParams,
    seeds: np.ndarray,
    degradation: DegradationParams | None = None,
    mission: MissionParams | None = None,
) -> AvailabilityMetrics:
    """The bound of every episode of ``seeds`` (module docstring), as a policy's metrics:
    ``ret`` the bound, ``maintenance`` the (fractional) renewals, ``maintenance_costs`` their
    cost; no failures, the fleet always up."""
    if not params.repairable:
        raise ValueError(
            "the renewal bound is for scenarios whose UAVs are renewed (repair_time is set); "
            "under attrition a failed UAV is lost"
        )
    sim = MaintainedFleets(n_uavs, params, degradation=degradation, mission=mission)
    b = len(seeds)
    sim.reset([int(s) for s in seeds])
    hover_cap, cruise_cap = uav_capacity(true_remaining(sim), sim.layout)
    have_h, have_c = hover_cap.sum(axis=1), cruise_cap.sum(axis=1)
    need_h, need_c, demand = np.zeros(b), np.zeros(b), np.zeros(b)
    idle = np.zeros((b, n_uavs))
    missions = np.zeros(b, dtype=np.int64)
    while not sim.done.all():  # the missions do not depend on the actions: read them
        live = ~sim.done
        hover, cruise = sim.upcoming_legs()
        need_h += np.where(live, hover, 0.0)
        need_c += np.where(live, cruise, 0.0)
        demand += np.where(live, hover + cruise, 0.0)
        missions += live
        sim.step(idle + 1.0, None)
    new_h, new_c = new_uav_capacity(sim.layout, sim.degradation)
    renewals = np.maximum.reduce(
        [np.zeros(b), (need_h - have_h) / new_h, (need_c - have_c) / new_c]
    )
    visit = params.maintenance_cost if params.preventive else params.repair_cost
    # A renewal buys at least min(new_h, new_c) of distance: where it costs more, flying less
    # pays, and each renewal saved is worth that distance lost, not its cost.
    cost = renewals * min(visit, params.repair_cost, new_h, new_c)
    return AvailabilityMetrics(
        ret=demand - cost,
        mission_reward=demand.copy(),
        repair_costs=np.zeros(b),
        maintenance_costs=cost,
        failures=np.zeros(b, dtype=np.int64),
        maintenance=renewals,
        availability=np.ones(b),
        missions=missions,
        demand=demand,
    )
