"""The centralized single-agent view of the ``uav_fleet_v1`` fleet (Gymnasium), for SAC/SB3-style
trainers: one controller sees the fleet's state and outputs every UAV's share and maintenance
request.

==========================  ====================================================================
Property                    Value
==========================  ====================================================================
ID                          ``uav_fleet/MaintainedFleetAllocation-v0``
Observation                 the v1 ParallelEnv's ``state()``: ``Box(0, 1, (N (C + 2) + 5 + H,),
                            float32)``, ``H`` the forecast's length (``prescriptive``: 30; 0
                            in the scenarios without a demand process)
Action                      ``Box(0, 1, (2N,), float32)``: ``[w_0 .. w_{N-1}, m_0 .. m_{N-1}]``,
                            share weights then maintenance requests (UAV ``i`` requests iff
                            ``m_i > 0.5``); ``action_encoding="logit"``: the first ``N`` are
                            share logits, ``Box(-5, 5)`` (the last ``N`` stay ``[0, 1]``)
Reward                      v1's team reward: covered distance minus repair and maintenance
                            costs (distance units, unscaled)
Termination / truncation    as ``uav_fleet_v1``: every UAV lost / ``max_cycles`` missions
==========================  ====================================================================

It is ``uav_fleet_v1.parallel_env(..., agent_death="mask")`` seen by one agent: the arguments are
v1's except ``observe_fleet`` and ``agent_death``, with the same defaults and validation (unknown
ones: ``TypeError`` with a did-you-mean hint), and ``reset(seed=s)`` followed by the same actions
gives exactly that env's episode ``s`` (its ``state()``, team reward, flags and infos). It is a
batch of one: the native vector env's single slot (``autoreset_mode="Disabled"``), so the
single env and the vector env are one code path. UAV ``i``'s
pair ``[w_i, m_i]`` means what agent ``uav_i``'s action means in v1 (allocation over the UAVs that
fly, logits, the hangar, refusals: its docstring); the pairs of UAVs that are down are validated,
then ignored. As in ``"mask"``, every step is one mission, also when no UAV is up (nobody flies,
reward 0).

The action is an array-like of shape ``(2N,)`` of real numbers of any integer or floating dtype:
another shape is a ``ValueError`` naming ``(2N,)``; bools, strings, complex numbers or objects a
``TypeError``; a NaN, inf or negative weight (NaN or inf logit), or a NaN request, v1's
``ValueError`` naming the UAV (``uav_i``).

The info (the same keys at reset and step) holds v1's team entries (``mission_distance``,
``covered_distance``, ``mission_reward``, ``repair_costs``, ``maintenance_costs``, ``reward``,
``failures``, ``maintenance_count``, ``hangar_occupancy``, ``queued_repairs``,
``missions_elapsed``, ``missions_skipped``) as they are, and its per-agent entries as arrays in UAV
order: ``health`` ``(N, C)`` raw, ``share``, ``hover_distance``, ``cruise_distance``,
``flown_distance``, ``flew``, ``failed``, ``failed_component``, ``maintenance_requested``,
``maintenance_started``, ``maintenance_refused``, ``maintenance_ignored``, ``returned``, ``up``,
``down_for``, ``lost`` (length ``N``).

>>> import gymnasium as gym, uav_fleet_env
>>> env = gym.make("uav_fleet/MaintainedFleetAllocation-v0", n_uavs=3)  # scenario "maintenance"
>>> obs, info = env.reset(seed=0)
>>> obs.shape, env.action_space.shape, info["health"].shape
((41,), (6,), (3, 10))
>>> obs, reward, terminated, truncated, info = env.step([1, 1, 0.5, 0, 0, 1])  # UAV 2: hangar
>>> info["maintenance_started"].tolist(), info["share"].tolist(), info["up"].tolist()
([False, False, True], [0.5, 0.5, 0.0], [True, True, False])

**Vector env.** ``gym.make_vec(ID, num_envs=B, ...)`` is native: ``B`` fleets in one batched
core, each slot bit for bit the single env's episodes across auto-resets
(:mod:`uav_fleet_env.batched.maintained_vector`).
"""

from __future__ import annotations

from typing import Any

import gymnasium

from .allocation_env import SlotEnv
from .batched.maintained_vector import TEAM_INFO_KEYS, MaintainedFleetAllocationVectorEnv
from .core.maintenance import build_maintained_fleets
from .render import maintained_frame

ENV_ID = "uav_fleet/MaintainedFleetAllocation-v0"


class MaintainedFleetAllocationEnv(SlotEnv):
    """See the module docstring."""

    _vector = MaintainedFleetAllocationVectorEnv
    _fleet_builder = build_maintained_fleets
    _scalar_keys = TEAM_INFO_KEYS

    def __init__(self, n_uavs: int = 4, **kwargs: Any) -> None:
        super().__init__(n_uavs, **kwargs)
        self.params, self.scenario = self._batch.params, self._batch.scenario

    def render(self):
        mode = self.render_mode
        if mode is None:
            gymnasium.logger.warn("render() called without a render_mode; nothing to render")
            return None
        if not self._started:
            raise RuntimeError("render() called before reset()")
        shares = self._info["share"].tolist()
        down_for = self._info["down_for"].tolist()
        frame = maintained_frame(self.sim, 0, self.num_moves, down_for, shares, mode)
        if mode == "human":
            print(frame, end="")
            return None
        return frame
