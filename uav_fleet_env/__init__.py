"""uav_fleet_env: health-aware task allocation for UAV fleets (PettingZoo + Gymnasium).

- ``uav_fleet_v0``: the multi-agent PettingZoo env (one agent per UAV).
- ``uav_fleet_v1``: the same fleet with failures, repairs and preventive maintenance.
- ``UAVFleetAllocationEnv``: the centralized single-agent Gymnasium view of the same fleet.
- ``MaintainedFleetAllocationEnv``: the centralized single-agent Gymnasium view of v1's fleet.
- ``SimplexRegressionEnv``: the paper's simplex regression task.
- ``core``: the vectorised numpy simulator underneath all of them.
"""

import gymnasium
import pettingzoo

from . import uav_fleet_v0, uav_fleet_v1
from .allocation_env import UAVFleetAllocationEnv
from .core import DegradationParams, FleetSimulator, MissionParams, episode_seeds
from .maintained_allocation_env import MaintainedFleetAllocationEnv

__version__ = "0.2.0"
__all__ = [
    "DegradationParams",
    "FleetSimulator",
    "MaintainedFleetAllocationEnv",
    "MissionParams",
    "UAVFleetAllocationEnv",
    "__version__",
    "episode_seeds",
    "uav_fleet_v0",
    "uav_fleet_v1",
]

# id: (entry_point, vector_entry_point): gym.make_vec uses the native vector env where there is one
_GYM_IDS = {
    "uav_fleet/UAVFleetAllocation-v0": (
        "uav_fleet_env.allocation_env:UAVFleetAllocationEnv",
        "uav_fleet_env.batched.allocation_vector:make_allocation_vec_env",
    ),
    # its own name, not UAVFleetAllocation-v1: Gymnasium would read that as v0's successor
    "uav_fleet/MaintainedFleetAllocation-v0": (
        "uav_fleet_env.maintained_allocation_env:MaintainedFleetAllocationEnv",
        "uav_fleet_env.batched.maintained_vector:make_maintained_allocation_vec_env",
    ),
    "uav_fleet/SimplexRegression-v0": (
        "uav_fleet_env.simplex_regression:SimplexRegressionEnv",
        None,
    ),
}
for _id, (_entry, _vector_entry) in _GYM_IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_entry, vector_entry_point=_vector_entry)

# pettingzoo.register arrived in 1.27; on 1.24-1.26 the env is imported directly.
if hasattr(pettingzoo, "register"):
    pettingzoo.register(
        "parallel", "uav_fleet/UAVFleet-v0", "uav_fleet_env.uav_fleet_v0:parallel_env"
    )
    pettingzoo.register("aec", "uav_fleet/UAVFleet-v0", "uav_fleet_env.uav_fleet_v0:env")
    pettingzoo.register(
        "parallel", "uav_fleet/UAVFleet-v1", "uav_fleet_env.uav_fleet_v1:parallel_env"
    )
    pettingzoo.register("aec", "uav_fleet/UAVFleet-v1", "uav_fleet_env.uav_fleet_v1:env")
