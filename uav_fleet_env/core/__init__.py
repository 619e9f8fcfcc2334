"""The simulator core: one batch of fleets (:class:`MaintainedFleets`) whose rule sets are v0's
(:class:`FleetSimulator`, :data:`~.maintenance.V0_RULES`) and v1's scenarios; pure numpy, no RL
API. Everything else in the project stands on it."""

from .dynamics import growth_integral, integrate_mission, inverse_growth_integral, lognormal_wear
from .maintenance import (
    SCENARIOS,
    V0_RULES,
    FleetSimulator,
    MaintainedFleets,
    MaintenanceOutcome,
    MaintenanceParams,
    scenario_params,
)
from .params import ComponentLayout, DegradationParams, MissionParams
from .streams import draw_fleet, episode_seeds, spawn_streams

__all__ = [
    "SCENARIOS",
    "V0_RULES",
    "ComponentLayout",
    "DegradationParams",
    "FleetSimulator",
    "MaintainedFleets",
    "MaintenanceOutcome",
    "MaintenanceParams",
    "MissionParams",
    "draw_fleet",
    "episode_seeds",
    "growth_integral",
    "integrate_mission",
    "inverse_growth_integral",
    "lognormal_wear",
    "scenario_params",
    "spawn_streams",
]
