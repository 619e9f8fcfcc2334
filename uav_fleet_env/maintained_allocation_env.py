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

from .batched.maintained_vector import TEAM_INFO_KEYS, MaintainedFleetAllocationVectorEnv
from .checks import RENDER_MODES, check_kwargs, check_render_mode, check_seed
from .core.maintenance import build_maintained_fleets
from .render import maintained_frame

ENV_ID = "uav_fleet/MaintainedFleetAllocation-v0"


class MaintainedFleetAllocationEnv(gymnasium.Env):
    """See the module docstring."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(self, n_uavs: int = 4, **kwargs: Any) -> None:
        # gym.make passes its kwargs straight to the class: a misspelt one (n_uav=8) gets v1's
        # did-you-mean, not Python's bare "unexpected keyword argument".
        check_kwargs(
            (MaintainedFleetAllocationVectorEnv.__init__, build_maintained_fleets),
            {"n_uavs": n_uavs, **kwargs},
            without=("num_envs", "autoreset_mode"),
        )
        render_mode = kwargs.pop("render_mode", None)
        self._batch = MaintainedFleetAllocationVectorEnv(
            1, n_uavs, autoreset_mode="Disabled", **kwargs
        )
        self.render_mode = check_render_mode(render_mode)
        batch = self._batch
        self.sim, self.params, self.max_cycles = batch.sim, batch.params, batch.max_cycles
        self.scenario, self.action_encoding = batch.scenario, batch.action_encoding
        self.n_uavs = batch.n_uavs
        self.observation_space = batch.single_observation_space
        self.action_space = batch.single_action_space
        self._started = self._done = False
        self._info: dict[str, Any] = {}

    @property
    def num_moves(self) -> int:
        return int(self._batch.num_moves[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)
        super().reset(seed=seed)
        obs, infos = self._batch.reset(seed=seed)
        self._started, self._done = True, False
        return obs[0], self._one(infos)

    def check_action(self, action: Any) -> None:
        """Raise the ``ValueError``/``TypeError`` that :meth:`step` would raise for ``action``,
        without stepping (whatever the episode's state)."""
        self._batch.check_action(action)

    def step(self, action):
        if not self._started:
            raise RuntimeError("step() called before reset()")
        if self._done:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        batch = self._batch
        # checked once, with the single env's errors (no slot named)
        obs, rewards, terms, truncs, info, _ = batch.advance(batch.slot_action(action))
        self._done = bool(terms[0] or truncs[0])
        return obs[0], float(rewards[0]), bool(terms[0]), bool(truncs[0]), self._one(info)

    def _one(self, infos: dict[str, Any]) -> dict[str, Any]:
        """Slot 0's info, without the vector env's masks: team entries as Python numbers, as the
        ParallelEnv's, per-UAV entries as arrays in UAV order."""
        info = {k: v[0] for k, v in infos.items() if not k.startswith("_")}
        for key in TEAM_INFO_KEYS:
            info[key] = info[key].item()
        self._info = info
        return info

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

    def close(self) -> None:
        self._batch.close()
