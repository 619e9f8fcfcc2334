"""Batched envs: many fleets stepped by one core call (:class:`~uav_fleet_env.core.FleetSimulator`
or :class:`~uav_fleet_env.core.MaintainedFleets`).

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
  with ``AutoresetMode``; :class:`SlotEpisodes` (``fleets``): the slots' seeding both batches share.
"""

from .agents import FleetAgentBatch, MaintainedFleetAgentBatch, UAVFleetAgentBatch
from .allocation_vector import UAVFleetAllocationVectorEnv, make_allocation_vec_env
from .fleets import FleetBatch, SlotEpisodes
from .maintained_vector import (
    MaintainedFleetAllocationVectorEnv,
    MaintainedFleetBatch,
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
    "MaintainedFleetBatch",
    "SlotEpisodes",
    "UAVFleetAgentBatch",
    "UAVFleetAllocationVectorEnv",
    "check_autoreset_mode",
    "make_allocation_vec_env",
    "make_maintained_allocation_vec_env",
]
