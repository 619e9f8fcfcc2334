"""Batched envs: many fleets stepped by one core call (``core.MaintainedFleets``, v0's rule set or
v1's), through one :class:`FleetBatch` (``fleets``: the slots' seeding, resets and step).

- :class:`UAVFleetAllocationVectorEnv`: the centralized view as a Gymnasium ``VectorEnv``
  (``gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=B)``).
- :class:`MaintainedFleetAllocationVectorEnv`: ``uav_fleet_v1``'s centralized view as a Gymnasium
  ``VectorEnv`` (``gym.make_vec("uav_fleet/MaintainedFleetAllocation-v0", num_envs=B)``).
- :class:`UAVFleetAgentBatch`: B fleets x N UAV agents as ``N * B`` slots of one shared policy,
  without any RL library; :func:`uav_fleet_env.wrappers.make_native_sb3_vec_env` is its SB3
  ``VecEnv``. :class:`MaintainedFleetAgentBatch`: the same of ``uav_fleet_v1`` fleets
  (``agent_death="mask"``; ``make_native_sb3_vec_env(env="uav_fleet_v1")``), both on
  :class:`FleetAgentBatch` (``agents``).
- :class:`FleetBatchVectorEnv` (``vector_base``): the autoreset bookkeeping both vector envs share,
  with ``AutoresetMode``.
"""

from .agents import FleetAgentBatch, MaintainedFleetAgentBatch, UAVFleetAgentBatch
from .allocation_vector import UAVFleetAllocationVectorEnv, make_allocation_vec_env
from .fleets import FleetBatch, v0_fleets
from .maintained_vector import (
    MaintainedFleetAllocationVectorEnv,
    make_maintained_allocation_vec_env,
)
from .vector_base import (
    VECTOR_RENDER_MODES,
    AutoresetMode,
    FleetBatchVectorEnv,
    check_autoreset_mode,
)

__all__ = [
    "VECTOR_RENDER_MODES",
    "AutoresetMode",
    "FleetAgentBatch",
    "FleetBatch",
    "FleetBatchVectorEnv",
    "MaintainedFleetAgentBatch",
    "MaintainedFleetAllocationVectorEnv",
    "UAVFleetAgentBatch",
    "UAVFleetAllocationVectorEnv",
    "check_autoreset_mode",
    "make_allocation_vec_env",
    "make_maintained_allocation_vec_env",
    "v0_fleets",
]
