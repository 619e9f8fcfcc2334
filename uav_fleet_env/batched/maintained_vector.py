"""A native Gymnasium vector env of ``uav_fleet_v1``'s centralized view: B fleets, one core step.

``gym.make_vec("uav_fleet/MaintainedFleetAllocation-v0", num_envs=B, ...)`` builds
:class:`MaintainedFleetAllocationVectorEnv`, which steps all B fleets with a single
:meth:`MaintainedFleets.step <uav_fleet_env.core.MaintainedFleets.step>` call instead of B
``MaintainedFleetAllocationEnv`` copies in a ``SyncVectorEnv``. Slot ``j`` is that single env,
bit for bit (observations, rewards, flags and infos), given the seed rule below; slots whose
episodes end at different missions (``attrition`` ends when the last UAV is lost) restart on
their own, with :meth:`MaintainedFleets.reset_fleets`.

==========================  ====================================================================
Property                    Value
==========================  ====================================================================
Make                        ``gym.make_vec("uav_fleet/MaintainedFleetAllocation-v0",
                            num_envs=B, ...)`` (``vectorization_mode="sync"``: B single envs)
Slots                       ``num_envs = B >= 1`` fleets of ``N = n_uavs`` UAVs
single_observation_space    the single env's: ``Box(0, 1, (N (C + 2) + 5 + H,), float32)``,
                            v1's ``state()`` (``H``: the demand's forecast length, 0 without
                            one)
observation_space           ``Box(0, 1, (B, N (C + 2) + 5 + H), float32)`` (``batch_space``)
single_action_space         the single env's: ``Box(0, 1, (2N,), float32)``, ``[w_0 .. w_{N-1},
                            m_0 .. m_{N-1}]`` (share weights, then maintenance requests:
                            ``m_i > 0.5``); ``action_encoding="logit"``: the first ``N`` in
                            ``Box(-5, 5)``
action_space                ``batch_space`` of it, ``(B, 2N)``; NaN, inf, negative weights or
                            NaN requests: the single env's ``ValueError`` naming the slot and the
                            UAV (``slot 1: step(): invalid share weight for uav_0: ...``)
Rewards                     ``(B,)`` float64: v1's team reward (covered distance minus repair and
                            maintenance costs)
Terminated / truncated      ``(B,)`` bool: every UAV lost / ``max_cycles`` missions, per slot
Autoreset                   ``metadata["autoreset_mode"]``: ``NextStep`` (default, as Gymnasium),
                            ``SameStep`` or ``Disabled`` (the ``autoreset_mode`` argument)
Render modes                ``"ansi"``, ``"rgb_array"``: a tuple of B frames
==========================  ====================================================================

**Arguments**: those of ``MaintainedFleetAllocationEnv`` (``n_uavs``, ``scenario``,
``max_cycles``, ``repair_time``, ``repair_cost``, ``maintenance_time``, ``maintenance_cost``,
``hangar_slots``, ``uav_range``, ``demand``, ``max_distance``, ``n_hover_motors``,
``degradation``, ``mission``, ``render_mode``, ``action_encoding``), validated as it validates
them, ``num_envs``, and ``autoreset_mode`` (an ``AutoresetMode`` or its value ``"SameStep"``,
``"NextStep"``, ``"Disabled"``). Unknown keyword arguments raise ``TypeError`` with a
did-you-mean hint; a ``num_envs`` whose fleets do not fit in ``MAX_BATCH_BYTES`` a
``ValueError`` naming it, before anything of that size is allocated.

**Seeding, autoreset modes, options** are those of ``uav_fleet/UAVFleetAllocation-v0``'s native
vector env (:mod:`uav_fleet_env.batched.allocation_vector`): ``reset(seed=s)`` gives slot ``j``
the single env's episode after ``reset(seed=s + j)``, a list one per slot; every later episode of
a slot (an auto-reset, or ``reset()`` without a seed) is the one the single env plays at its
next ``reset()``. ``NextStep``: an ended slot returns its final observation; the next step
resets it, checks and ignores its action and returns its first observation, reward 0, not done,
and the reset info. ``SameStep``: the ended slots restart in the step that ended them; their final
observation and info are in ``infos["final_obs"]`` / ``infos["final_info"]``. ``Disabled``:
stepping an ended slot is a ``RuntimeError`` until ``reset(options={"reset_mask": mask})``.

**Infos** have the keys, shapes and dtypes that Gymnasium's ``SyncVectorEnv`` of the single envs
gives: the single env's per-UAV entries as ``(B, N)`` arrays (``health`` ``(B, N, C)``), its team
entries as ``(B,)`` arrays (float64, or int64 for the counts), each with its mask ``_key``.

**Sub-env attributes**, as ``SyncVectorEnv`` has them: ``get_attr`` gives one value per slot of
the single env's ``n_uavs``, ``max_cycles``, ``scenario``, ``params``, ``action_encoding``,
``render_mode``, ``observation_space``, ``action_space``, ``num_moves`` and ``check_action``
(``call("check_action", action)`` checks one slot's action as the single env does);
``call("render")`` the frames; ``set_attr`` sets a caller's attribute per slot.

>>> import gymnasium as gym, numpy as np, uav_fleet_env
>>> envs = gym.make_vec("uav_fleet/MaintainedFleetAllocation-v0", num_envs=3, n_uavs=2,
...                     scenario="attrition", max_distance=600.0)
>>> obs, infos = envs.reset(seed=0)  # slot j: the single env after reset(seed=0 + j)
>>> obs.shape, infos["health"].shape, envs.metadata["autoreset_mode"].value
((3, 29), (3, 2, 10), 'NextStep')
>>> shares = np.ones((3, 4)) * [1, 1, 0, 0]  # equal weights, no maintenance requests
>>> for _ in range(5):
...     obs, rewards, terms, truncs, infos = envs.step(shares)
>>> terms, infos["up"].sum(axis=1)  # attrition: a slot ends when its last UAV is lost
(array([False, False,  True]), array([2, 2, 0]))
>>> obs, rewards, terms, truncs, infos = envs.step(shares)  # slot 2 starts its next episode
>>> float(rewards[2]), infos["missions_elapsed"]
(0.0, array([6, 6, 0]))
>>> same = gym.make_vec("uav_fleet/MaintainedFleetAllocation-v0", num_envs=3, n_uavs=2,
...                     scenario="attrition", max_distance=600.0, autoreset_mode="SameStep")
>>> _ = same.reset(seed=0)
>>> for _ in range(5):
...     obs, rewards, terms, truncs, infos = same.step(shares)
>>> infos["_final_obs"], infos["final_info"]["missions_elapsed"], infos["missions_elapsed"]
(array([False, False,  True]), array([0, 0, 5]), array([5, 5, 0]))
>>> envs.close(), same.close()
(None, None)
"""

from __future__ import annotations

from enum import Enum
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector.utils import batch_space

from ..allocation import (
    check_action_encoding,
    logits_to_weights,
    pair_error,
    real_weights,
    share_bounds,
)
from ..checks import check_kwargs
from ..core import MaintainedFleets, MaintenanceOutcome
from ..core.maintenance import (
    build_maintained_fleets,
)
from ..observation import (
    AvailabilityFeatures,
    availability_features,
    maintained_state,
    maintained_state_dim,
)
from ..render import maintained_frame
from .fleets import FleetBatch, check_fleets_fit, check_num_envs
from .vector_base import AutoresetMode, FleetBatchVectorEnv

__all__ = [
    "MaintainedFleetAllocationVectorEnv",
    "make_maintained_allocation_vec_env",
]

AGENT_INFO_KEYS = (
    "health",
    "share",
    "hover_distance",
    "cruise_distance",
    "flown_distance",
    "flew",
    "failed",
    "failed_component",
    "maintenance_requested",
    "maintenance_started",
    "maintenance_refused",
    "maintenance_ignored",
    "returned",
    "up",
    "down_for",
    "lost",
)
"""The single env's per-UAV info entries, in its order (arrays ``(N,)``; ``health`` ``(N, C)``)."""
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
"""Its team entries, after those (Python floats, then ints from ``failures`` on)."""
INFO_KEYS = AGENT_INFO_KEYS + TEAM_INFO_KEYS


# -- uav_fleet_v1 -------------------------------------------------------------------------------
class MaintainedFleetAllocationVectorEnv(FleetBatchVectorEnv):
    """See the module docstring: it is the specification of this vector env."""

    def __init__(
        self,
        num_envs: int = 1,
        n_uavs: int = 4,
        *,
        render_mode: str | None = None,
        autoreset_mode: str | Enum = AutoresetMode.NEXT_STEP,
        action_encoding: str = "weight",
        **fleet: Any,
    ) -> None:
        """``fleet``: the arguments of
        :func:`~uav_fleet_env.core.maintenance.build_maintained_fleets`."""
        b = check_num_envs(num_envs)
        # The single env's checks of its arguments, in its order (uav_fleet_v1.parallel_env's).
        self.action_encoding = check_action_encoding(action_encoding)
        self.sim: MaintainedFleets = build_maintained_fleets(n_uavs, **fleet)
        self._init_modes(render_mode, autoreset_mode)
        self.n_uavs = n = self.sim.n_uavs
        check_fleets_fit(b, self.sim, "num_envs")
        self._fleets = FleetBatch(b, self.sim)
        self.num_envs = b
        self.scenario, self.params = self.sim.scenario, self.sim.params
        self.max_cycles = self.params.max_cycles
        # The single env's spaces: v1's state(), and [share actions, maintenance requests].
        dim = maintained_state_dim(n, self.sim.n_components, self.sim.forecast_length)
        self.single_observation_space = gymnasium.spaces.Box(0.0, 1.0, (dim,), np.float32)
        w_low, w_high = share_bounds(self.action_encoding)
        low = np.concatenate([np.full(n, w_low), np.zeros(n)]).astype(np.float32)
        high = np.concatenate([np.full(n, w_high), np.ones(n)]).astype(np.float32)
        self.single_action_space = gymnasium.spaces.Box(low, high, (2 * n,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, b)
        self.action_space = batch_space(self.single_action_space, b)
        self._agents = [f"uav_{i}" for i in range(n)]
        self._features: AvailabilityFeatures | None = None
        self._init_bookkeeping()

    # -- actions -----------------------------------------------------------------------------
    def _allocation(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(weights, requests)`` (B, N) of the batch action, checked as the single env checks
        each slot's (the first bad slot named); the core drops those of UAVs that do not fly."""
        b, n = self.num_envs, self.n_uavs
        rows = real_weights(actions, (b, 2 * n), f"one row of {2 * n} numbers per slot")
        return self._pairs(rows, "slot {}: ")

    def slot_action(self, action: Any) -> tuple[np.ndarray, np.ndarray]:
        n = self.n_uavs
        share = "logits" if self.action_encoding == "logit" else "weights"
        what = f"{n} share {share} then {n} maintenance requests"
        return self._pairs(real_weights(action, (2 * n,), what)[None], "")

    def _pairs(self, rows: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray]:
        """``(weights, requests)`` of (B, 2N) rows; the first bad row's single env message,
        after ``where`` with its slot, where one is bad."""
        n = self.n_uavs
        rows = rows.astype(float, copy=False)
        w, m = rows[:, :n], rows[:, n:]
        ok = np.isfinite(w)
        if self.action_encoding == "weight":
            ok &= w >= 0
        ok &= ~np.isnan(m)
        if np.count_nonzero(ok) != ok.size:
            j = int(np.flatnonzero(~ok.all(axis=1))[0])
            error = self._row_error(rows[j])
            assert error is not None, rows[j]
            raise ValueError(where.format(j) + error)
        weights = w if self.action_encoding == "weight" else logits_to_weights(w)
        return weights, m > 0.5

    def _row_error(self, row: np.ndarray) -> str | None:
        """The single env's message for the first bad entry of one slot's float64 action (UAV
        by UAV, its share action then its request), None if there is none."""
        n = self.n_uavs
        values = row.tolist()
        for i, agent in enumerate(self._agents):
            error = pair_error(agent, values[i], values[n + i], self.action_encoding)
            if error is not None:
                return error
        return None

    # -- observations and infos --------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        # (the features are read once: the infos of the same call use them)
        self._features = availability_features(self.sim)
        return maintained_state(self.sim, self._features)

    def _availability(self) -> AvailabilityFeatures:
        f = self._features
        assert f is not None  # _obs() comes first in every call
        return f

    def _step_info(
        self, action: tuple[np.ndarray, np.ndarray], out: MaintenanceOutcome
    ) -> dict[str, Any]:
        # New arrays, of the dtypes SyncVectorEnv gives the single env's entries: the infos are
        # the caller's, and must not follow the core's buffers.
        f = self._availability()
        s = self.sim
        return {
            "health": s.health.copy(),
            "share": np.array(out.share, dtype=float),
            "hover_distance": np.array(out.hover, dtype=float),
            "cruise_distance": np.array(out.cruise, dtype=float),
            "flown_distance": np.array(out.flown, dtype=float),
            "flew": np.array(out.flew, dtype=bool),
            "failed": np.array(out.failed, dtype=bool),
            "failed_component": np.array(out.failed_component, dtype=int),
            "maintenance_requested": np.array(action[1], dtype=bool),
            "maintenance_started": np.array(out.maintenance_started, dtype=bool),
            "maintenance_refused": np.array(out.maintenance_refused, dtype=bool),
            "maintenance_ignored": np.array(out.maintenance_ignored, dtype=bool),
            "returned": np.array(out.returned, dtype=bool),
            "up": f.up,
            "down_for": np.array(f.down_for, dtype=int),
            "lost": f.lost,
            "mission_distance": np.array(out.distance, dtype=float),
            "covered_distance": np.array(out.covered, dtype=float),
            "mission_reward": np.array(out.mission_reward, dtype=float),
            "repair_costs": np.array(out.repair_costs, dtype=float),
            "maintenance_costs": np.array(out.maintenance_costs, dtype=float),
            "reward": np.array(out.reward, dtype=float),
            "failures": np.count_nonzero(out.failed, axis=1).astype(int),
            "maintenance_count": np.count_nonzero(out.maintenance_started, axis=1).astype(int),
            "hangar_occupancy": np.array(f.hangar_occupancy, dtype=int),
            "queued_repairs": np.array(f.queued_repairs, dtype=int),
            "missions_elapsed": np.array(s.missions_elapsed, dtype=int),
            "missions_skipped": np.zeros(self.num_envs, dtype=int),
        }

    def _reset_info(self) -> dict[str, Any]:
        f = self._availability()
        s = self.sim
        b, n = self.num_envs, self.n_uavs
        info: dict[str, Any] = {"health": s.health.copy()}
        for key in ("share", "hover_distance", "cruise_distance", "flown_distance"):
            info[key] = np.zeros((b, n))
        for key in ("flew", "failed"):
            info[key] = np.zeros((b, n), dtype=bool)
        info["failed_component"] = np.full((b, n), -1, dtype=int)
        for key in AGENT_INFO_KEYS[8:13]:  # maintenance_requested .. returned
            info[key] = np.zeros((b, n), dtype=bool)
        info["up"], info["down_for"], info["lost"] = f.up, np.array(f.down_for, int), f.lost
        for key in TEAM_INFO_KEYS[:6]:  # mission_distance .. reward
            info[key] = np.zeros(b)
        for key in TEAM_INFO_KEYS[6:]:  # failures .. missions_skipped
            info[key] = np.zeros(b, dtype=int)
        info["hangar_occupancy"] = np.array(f.hangar_occupancy, dtype=int)
        info["queued_repairs"] = np.array(f.queued_repairs, dtype=int)
        info["missions_elapsed"] = np.array(s.missions_elapsed, dtype=int)
        return info

    def _write_reset_rows(self, obs: np.ndarray, info: dict[str, Any], idx: np.ndarray) -> None:
        """Overwrite rows ``idx`` with the first observation and info of their new episode."""
        obs[idx] = self._obs()[idx]
        fresh = self._reset_info()
        for key, value in info.items():
            value[idx] = fresh[key][idx]

    # -- sub-env attributes ------------------------------------------------------------------
    def _shared_attrs(self) -> dict[str, Any]:
        return {
            "n_uavs": self.n_uavs,
            "max_cycles": self.max_cycles,
            "scenario": self.scenario,
            "params": self.params,
            "action_encoding": self.action_encoding,
            "render_mode": self.render_mode,
            "observation_space": self.single_observation_space,
            "action_space": self.single_action_space,
            "check_action": self.check_action,
        }

    def _per_slot_attrs(self) -> dict[str, tuple[Any, ...]]:
        return {"num_moves": tuple(self.num_moves.tolist())}

    # -- rendering ---------------------------------------------------------------------------
    def _frames(self) -> tuple[Any, ...]:
        """One frame per slot: the single env's, under a title naming the slot (as v0's)."""
        f = availability_features(self.sim)
        return tuple(self._frame(j, f) for j in range(self.num_envs))

    def _frame(self, j: int, f: AvailabilityFeatures) -> Any:
        # FleetParallelEnv.render's frame of slot j (its title after "slot j, ")
        s = self.sim
        shares = self._info["share"][j].tolist() if self._info else [0.0] * self.n_uavs
        mission = int(s.missions_elapsed[j])
        return maintained_frame(
            s, j, mission, f.down_for[j].tolist(), shares, self.render_mode, f"slot {j}, "
        )


def make_maintained_allocation_vec_env(
    num_envs: int = 1, **kwargs: Any
) -> MaintainedFleetAllocationVectorEnv:
    """The ``vector_entry_point`` of ``uav_fleet/MaintainedFleetAllocation-v0`` (see the module
    docstring)."""
    check_kwargs(
        (MaintainedFleetAllocationVectorEnv.__init__, build_maintained_fleets),
        {"num_envs": num_envs, **kwargs},
    )
    return MaintainedFleetAllocationVectorEnv(num_envs, **kwargs)
