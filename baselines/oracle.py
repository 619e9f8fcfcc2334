"""Privileged ceilings: ``oracle`` and ``oracle_proportional`` read the simulator's hidden state.

They read the hidden per-episode parameters (onset thresholds, severities, acceleration factors)
that no deployable policy can observe: they bound what any allocator could achieve, they are not
baselines to beat.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uav_fleet_env.observation import FleetObservation

from .fluid import capacity_shares, lookahead_shares, remaining_distance, uav_capacity
from .policy import Policy


def true_remaining(sim: Any) -> np.ndarray:
    """(B, N, C) expected remaining distance of every component from the simulator's hidden
    state (PRIVILEGED): a ``FleetSimulator`` or a ``MaintainedFleets``."""
    hidden = sim.hidden_state()
    return remaining_distance(
        sim.health,
        hidden["factor"],
        hidden["threshold"],
        np.log(hidden["severity"]),
        hidden["wear_mean"],
        float(np.log(sim.degradation.pre_onset_growth)),
    )


class OraclePolicy(Policy):
    """PRIVILEGED CEILING, not a deployable policy: reads the simulator's hidden state.

    Computes every component's expected remaining distance in closed form from the true
    health, acceleration factor, onset threshold and severity (:func:`remaining_distance`), then
    allocates with :func:`lookahead_shares` (default; measured best) or, with
    ``lookahead=False``, in proportion to each UAV's remaining distance at the mission's mix
    (:func:`capacity_shares`).
    """

    name = "oracle"
    privileged = True

    def __init__(self, lookahead: bool = True) -> None:
        self.lookahead = bool(lookahead)

    def act(self, obs: FleetObservation) -> np.ndarray:
        sim = obs.sim
        if sim is None:
            raise ValueError(f"{self.name} is privileged: it needs obs.sim (the simulator)")
        remaining = true_remaining(sim)
        hover_cap, cruise_cap = uav_capacity(remaining, sim.layout)
        if self.lookahead:
            p_mean = obs.mean_cruise_fraction
            return lookahead_shares(hover_cap, cruise_cap, obs.hover, obs.cruise, p_mean)
        return capacity_shares(hover_cap, cruise_cap, obs.hover, obs.cruise)
