"""Batched envs: many fleets stepped by one core call (:class:`~uav_fleet_env.core.FleetSimulator`
or :class:`~uav_fleet_env.core.MaintainedFleets`).

- :class:`UAVFleetAllocationVectorEnv`: the centralized view as a Gymnasium ``VectorEnv``
  (``gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=B)``).
- :class:`MaintainedFleetAllocationVectorEnv`: ``uav_fleet_v1``'s centralized view as a Gymnasium
  ``VectorEnv`` (``gym.make_vec("uav_fleet/MaintainedFleetAllocation-v0", num_envs=B)``).
- :class:`UAVFleetAgentBatch`: B fleets x N UAV agents as ``N * B`` slots of one shared policy,
  without any RL library; :func:`uav_fleet_env.wrappers.make_native_sb3_vec_env` is its SB3
  ``VecEnv``.
"""

from .agents import UAVFleetAgentBatch
from .allocation_vector import AutoresetMode, UAVFleetAllocationVectorEnv, make_allocation_vec_env
from .fleets import FleetBatch
from .maintained_vector import (
    FleetBatchVectorEnv,
    MaintainedFleetAllocationVectorEnv,
    MaintainedFleetBatch,
    make_maintained_allocation_vec_env,
)

__all__ = [
    "AutoresetMode",
    "FleetBatch",
    "FleetBatchVectorEnv",
    "MaintainedFleetAllocationVectorEnv",
    "MaintainedFleetBatch",
    "UAVFleetAgentBatch",
    "UAVFleetAllocationVectorEnv",
    "make_allocation_vec_env",
    "make_maintained_allocation_vec_env",
]
