"""The simulator core: pure numpy, no RL API. Everything else in the project stands on it."""

from .dynamics import growth_integral, integrate_mission, inverse_growth_integral, lognormal_wear
from .maintenance import (
    SCENARIOS,
    MaintainedFleets,
    MaintenanceOutcome,
    MaintenanceParams,
    scenario_params,
)
from .params import ComponentLayout, DegradationParams, MissionParams
from .simulator import FleetSimulator, MissionOutcome
from .streams import draw_fleet, episode_seeds, spawn_streams

__all__ = [
    "SCENARIOS",
    "ComponentLayout",
    "DegradationParams",
    "FleetSimulator",
    "MaintainedFleets",
    "MaintenanceOutcome",
    "MaintenanceParams",
    "MissionOutcome",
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
