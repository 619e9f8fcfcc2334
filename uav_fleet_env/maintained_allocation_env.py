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
gives exactly that env's episode ``s`` (its ``state()``, team reward, flags and infos). UAV ``i``'s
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
import numpy as np

from .allocation import real_weights, share_bounds
from .checks import RENDER_MODES, check_kwargs, check_seed
from .core import DegradationParams, MissionParams
from .core.demand import DemandParams
from .core.maintenance import DEFAULT_SCENARIO, FROM_SCENARIO
from .maintained_env import MaintainedFleetParallelEnv, action_pair

ENV_ID = "uav_fleet/MaintainedFleetAllocation-v0"
TEAM_INFO_KEYS = (
    "mission_distance",
    "covered_distance",
    "mission_reward",
    "repair_costs",
    "maintenance_costs",
    "reward",
    "failures",
    "maintenance_count",
    "hangar_occupancy",
    "queued_repairs",
    "missions_elapsed",
    "missions_skipped",
)
"""The entries of v1's infos that are the team's (the same in every agent's info): kept as they
are; every other entry is one per UAV, stacked into an array."""


class MaintainedFleetAllocationEnv(gymnasium.Env):
    """See the module docstring."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __new__(cls, *args: Any, **kwargs: Any) -> MaintainedFleetAllocationEnv:
        # gym.make passes its kwargs straight to the class: a misspelt one (n_uav=8) gets v1's
        # did-you-mean, not Python's bare "unexpected keyword argument".
        check_kwargs(cls.__init__, kwargs)
        return super().__new__(cls)

    def __init__(
        self,
        n_uavs: int = 4,
        *,
        scenario: str = DEFAULT_SCENARIO,
        max_cycles: int = FROM_SCENARIO,
        repair_time: int | None = FROM_SCENARIO,
        repair_cost: float = FROM_SCENARIO,
        maintenance_time: int | None = FROM_SCENARIO,
        maintenance_cost: float = FROM_SCENARIO,
        hangar_slots: int | None = FROM_SCENARIO,
        uav_range: float = FROM_SCENARIO,
        demand: DemandParams | dict | None = FROM_SCENARIO,
        max_distance: float | None = None,
        n_hover_motors: int = 4,
        degradation: DegradationParams | dict | None = None,
        mission: MissionParams | dict | None = None,
        render_mode: str | None = None,
        action_encoding: str = "weight",
    ) -> None:
        # "mask": a fixed set of agents, each acting every step, is one flat action per step.
        self.fleet_env = MaintainedFleetParallelEnv(
            n_uavs,
            scenario=scenario,
            max_cycles=max_cycles,
            repair_time=repair_time,
            repair_cost=repair_cost,
            maintenance_time=maintenance_time,
            maintenance_cost=maintenance_cost,
            hangar_slots=hangar_slots,
            uav_range=uav_range,
            demand=demand,
            max_distance=max_distance,
            n_hover_motors=n_hover_motors,
            degradation=degradation,
            mission=mission,
            agent_death="mask",
            render_mode=render_mode,
            action_encoding=action_encoding,
        )
        fleet = self.fleet_env
        self.sim, self.params, self.max_cycles = fleet.sim, fleet.params, fleet.max_cycles
        self.scenario, self.action_encoding = fleet.scenario, fleet.action_encoding
        self.render_mode = fleet.render_mode
        self.n_uavs = n = fleet.n_uavs
        self.observation_space = fleet.state_space
        w_low, w_high = share_bounds(self.action_encoding)
        low = np.concatenate([np.full(n, w_low), np.zeros(n)]).astype(np.float32)
        high = np.concatenate([np.full(n, w_high), np.ones(n)]).astype(np.float32)
        self.action_space = gymnasium.spaces.Box(low, high, (2 * n,), np.float32)

    @property
    def num_moves(self) -> int:
        return self.fleet_env.num_moves

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)
        super().reset(seed=seed)
        _, infos = self.fleet_env.reset(seed=seed)
        return self.fleet_env.state(), self._info(infos)

    def _pairs(self, action: Any) -> dict[str, np.ndarray]:
        """``action`` as v1's actions ``{uav_i: [w_i, m_i]}`` (its shape and dtype checked)."""
        n = self.n_uavs
        what = f"{n} share {'logits' if self.action_encoding == 'logit' else 'weights'} then {n} "
        a = real_weights(action, (2 * n,), what + "maintenance requests").astype(float, copy=False)
        # float64 rows of two: v1's per-agent check reads them as it reads any other action
        pairs = np.stack((a[:n], a[n:]), axis=1)
        return dict(zip(self.fleet_env.possible_agents, pairs, strict=True))

    def check_action(self, action: Any) -> None:
        """Raise the ``ValueError``/``TypeError`` that :meth:`step` would raise for ``action``,
        without stepping (whatever the episode's state)."""
        for agent, pair in self._pairs(action).items():
            action_pair(agent, pair, self.action_encoding)

    def step(self, action):
        fleet = self.fleet_env
        if not fleet._started:
            raise RuntimeError("step() called before reset()")
        if not fleet.agents:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        _, rewards, terms, truncs, infos = fleet.step(self._pairs(action))
        first = fleet.possible_agents[0]
        info = self._info(infos)
        return fleet.state(), rewards[first], terms[first], truncs[first], info

    def _info(self, infos: dict[str, dict[str, Any]]) -> dict[str, Any]:
        rows = list(infos.values())
        return {
            k: v if k in TEAM_INFO_KEYS else np.array([row[k] for row in rows])
            for k, v in rows[0].items()
        }

    def render(self):
        return self.fleet_env.render()

    def close(self) -> None:
        self.fleet_env.close()
