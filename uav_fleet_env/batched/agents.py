"""B fleets x N UAV agents as ``N * B`` slots of one shared policy, one core step per step.

The native, batched counterpart of SuperSuit's vector env over ``uav_fleet_v0.parallel_env``
(``uav_fleet_env.wrappers.make_vec_env``): the same slots, observations, rewards and seeding, but
every fleet is a row of one :class:`~uav_fleet_env.core.FleetSimulator` instead of a ParallelEnv
copy behind per-agent dicts. It needs no RL library;
:func:`uav_fleet_env.wrappers.make_native_sb3_vec_env` makes it an SB3 ``VecEnv``.

==========================  ====================================================================
Property                    Value
==========================  ====================================================================
Slots                       ``num_envs = N * B``; slot ``k`` is agent ``uav_{k % N}`` of fleet
                            ``k // N`` (fleet-major, as SuperSuit orders copies and agents)
Observation (each slot)     the ParallelEnv's: ``Box(0, 1, (C + 2,), float32)``, or
                            ``(C + 2 + N C,)`` with ``observe_fleet=True``; batched ``(N B, D)``
Action (each slot)          ``Box(0, 1, (1,), float32)``: the agent's share weight; ``step``
                            takes ``(N B, 1)`` or ``(N B,)``; NaN, inf, negative or mis-shaped:
                            ``ValueError`` naming the slot, its fleet and its agent. With
                            ``action_encoding="logit"``: ``Box(-5, 5, (1,), float32)``, the
                            agent's share logit (softmax over its fleet, as the ParallelEnv)
Reward                      ``(N B,)`` float64, cooperative: every agent of a fleet gets ``D``
Terminated / truncated      ``(N B,)`` bool; all slots of a fleet end together (failure /
                            ``max_cycles``)
Autoreset                   same step: an ended fleet restarts in the step that ended it
==========================  ====================================================================

**Arguments**: ``num_fleets`` (B) and those of ``uav_fleet_v0.parallel_env`` (``n_uavs``,
``max_cycles``, ``max_distance``, ``observe_fleet``, ``n_hover_motors``, ``degradation``,
``mission``, ``render_mode``, ``action_encoding``); or
:meth:`UAVFleetAgentBatch.from_parallel_env`, which copies a ParallelEnv's configuration. Unknown
keyword arguments raise ``TypeError`` with a did-you-mean hint (through
:func:`~uav_fleet_env.wrappers.make_native_sb3_vec_env`).

**Infos**: a list of ``N B`` dicts. Slot ``k`` holds agent ``k % N``'s ParallelEnv info
(``health`` (C,), ``share``, ``hover_distance``, ``cruise_distance``, ``failed_component``,
``mission_distance``) and ``"TimeLimit.truncated"`` (truncated and not terminated: SB3 bootstraps
from the final observation then). When its fleet ended this step, the slot's info also holds
``"terminal_observation"`` (the final observation; the returned one is the new episode's first) and
``"final_info"`` (a copy of the final step's info, as ``make_vec_env`` gives it); its other keys
are the final step's too, as in SB3's ``DummyVecEnv`` (SuperSuit instead merges the new episode's
reset info over them). The new episode's reset info is in ``reset_infos[k]``.

**Seeding**: ``reset(seed=s)`` makes fleet ``j`` play exactly the ParallelEnv episode after
``reset(seed=s + j)`` (the SuperSuit route seeds copy ``j`` with ``s + j`` too);
``reset(seed=[s0, s1, ...])`` takes one int or None per fleet. Later episodes of fleet ``j``
(auto-resets, resets without a seed) are those of that ParallelEnv's later ``reset()`` calls.

>>> import numpy as np
>>> from uav_fleet_env.batched import UAVFleetAgentBatch
>>> batch = UAVFleetAgentBatch(num_fleets=2, n_uavs=3, max_cycles=2)
>>> obs, infos = batch.reset(seed=0)  # fleet j: parallel_env(n_uavs=3).reset(seed=0 + j)
>>> obs.shape, len(infos), infos[4]["share"]  # slot 4: fleet 1, uav_1
((6, 12), 6, 0.0)
>>> for _ in range(2):
...     obs, rewards, terms, truncs, infos = batch.step(np.ones((6, 1)))
>>> truncs.all(), infos[4]["TimeLimit.truncated"], infos[4]["terminal_observation"].shape
(np.True_, True, (12,))
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from ..allocation import batch_to_allocation, check_action_encoding, real_weights, share_bounds
from ..checks import RENDER_MODES, check_render_mode
from ..core import DegradationParams, MissionParams
from ..observation import agent_obs_dim, agent_observations
from ..render import ansi_table, rgb_array
from .fleets import FleetBatch, SlotSeeds, check_num_envs
from .vector_base import AutoresetMode

__all__ = ["UAVFleetAgentBatch"]


class UAVFleetAgentBatch:
    """See the module docstring: it is the specification of this batch."""

    metadata = {
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        num_fleets: int = 1,
        n_uavs: int = 4,
        *,
        max_cycles: int = 1000,
        max_distance: float | None = None,
        observe_fleet: bool = False,
        n_hover_motors: int = 4,
        degradation: DegradationParams | dict | None = None,
        mission: MissionParams | dict | None = None,
        render_mode: str | None = None,
        action_encoding: str = "weight",
    ) -> None:
        self.action_encoding = check_action_encoding(action_encoding)
        self._fleets = FleetBatch(
            check_num_envs(num_fleets, "num_fleets"),
            n_uavs,
            max_cycles=max_cycles,
            max_distance=max_distance,
            n_hover_motors=n_hover_motors,
            degradation=degradation,
            mission=mission,
        )
        self.render_mode = check_render_mode(render_mode)
        if not isinstance(observe_fleet, bool | np.bool_):  # bool("no") is True
            raise TypeError(f"observe_fleet must be a bool, got {observe_fleet!r}")
        self.observe_fleet = bool(observe_fleet)
        self.sim = self._fleets.sim
        self.num_fleets = self._fleets.num_envs
        self.n_uavs = n = self._fleets.n_uavs
        self.max_cycles = self._fleets.max_cycles
        self.num_envs = n * self.num_fleets
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        dim = agent_obs_dim(n, self.sim.n_components, self.observe_fleet)
        self.observation_space = gymnasium.spaces.Box(0.0, 1.0, (dim,), np.float32)
        low, high = share_bounds(self.action_encoding)
        self.action_space = gymnasium.spaces.Box(low, high, (1,), np.float32)
        self.reset_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        self.closed = False

    @classmethod
    def from_parallel_env(cls, par_env: Any, num_fleets: int = 1) -> UAVFleetAgentBatch:
        """``num_fleets`` fleets configured like ``par_env`` (a bare ``uav_fleet_v0`` env)."""
        # asked of the class, not the instance: PettingZoo's wrappers forward attribute reads, and
        # a wrapper the native path would silently drop must be refused (the engine imports no view)
        batch_config = getattr(type(par_env), "batch_config", None)
        if batch_config is None:
            raise TypeError(
                "the native batch copies the configuration of a bare uav_fleet_v0.parallel_env(...)"
                f"; got {type(par_env).__name__}. Wrappers are not applied by the native path: "
                "build the vector env with uav_fleet_env.wrappers.make_sb3_vec_env / make_vec_env"
                " for a wrapped env"
            )
        return cls(num_fleets, **batch_config(par_env))

    @property
    def num_moves(self) -> np.ndarray:
        """(B,) missions flown in each fleet's current episode."""
        return self._fleets.num_moves

    # -- episode -----------------------------------------------------------------------------
    def reset(
        self, seed: SlotSeeds = None, options: dict | None = None
    ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Start an episode in every fleet (seeds per fleet, see the module docstring)."""
        if self.closed:
            raise RuntimeError("reset() called after close()")
        self._fleets.reset(seed)
        infos = self._reset_infos(np.arange(self.num_fleets))
        self.reset_infos = list(infos)
        return self._obs(), infos

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        if self.closed:
            raise RuntimeError("step() called after close()")
        if not self._fleets.started:
            raise RuntimeError("step() called before reset()")
        n = self.n_uavs
        alloc = self._allocation(actions)
        out, terminated, truncated = self._fleets.step(alloc)
        obs = self._obs()
        slot_trunc = np.repeat(truncated, n)
        health = self.sim.health.reshape(self.num_envs, -1).copy()
        infos = [
            {
                "health": h,
                "share": a,
                "hover_distance": hv,
                "cruise_distance": cr,
                "failed_component": fc,
                "mission_distance": d,
                "TimeLimit.truncated": t,
            }
            for h, a, hv, cr, fc, d, t in zip(
                health,
                alloc.ravel().tolist(),
                out.hover.ravel().tolist(),
                out.cruise.ravel().tolist(),
                np.ravel(out.failed_component).tolist(),
                np.repeat(out.distance, n).tolist(),
                slot_trunc.tolist(),
                strict=True,
            )
        ]
        ended = np.flatnonzero(terminated | truncated)
        if ended.size:
            slots = (ended[:, None] * n + np.arange(n)).ravel()
            for k, final in zip(slots.tolist(), obs[slots], strict=True):
                info = infos[k]
                final_info = dict(info)
                del final_info["TimeLimit.truncated"]
                info["final_info"] = final_info
                info["terminal_observation"] = final
            self._fleets.reset_slots(ended)
            obs[slots] = self._obs(ended).reshape(slots.size, -1)
            for k, reset_info in zip(slots.tolist(), self._reset_infos(ended), strict=True):
                self.reset_infos[k] = reset_info
        rewards = np.repeat(out.reward, n).astype(np.float64, copy=False)
        return obs, rewards, np.repeat(terminated, n), slot_trunc, infos

    def _allocation(self, actions) -> np.ndarray:
        s, n = self.num_envs, self.n_uavs
        layout = f"one share weight per slot; slot k = fleet k // {n}, uav_(k % {n})"
        w = real_weights(actions, ((s, 1), (s,)), layout).reshape(self.num_fleets, n)
        return batch_to_allocation(
            w,
            self.possible_agents,
            lambda b, i: f"slot {b * n + i} (fleet {b}, uav_{i})",
            self.action_encoding,
        )

    # -- observations and infos --------------------------------------------------------------
    def _obs(self, fleets: np.ndarray | None = None) -> np.ndarray:
        s = self.sim
        health, (hover, cruise) = s.health, s.upcoming_legs()
        if fleets is not None:
            health, hover, cruise = health[fleets], hover[fleets], cruise[fleets]
        obs = agent_observations(
            health, hover, cruise, s.mission_params.max_distance, self.observe_fleet
        )
        return obs.reshape(-1, obs.shape[-1])

    def _reset_infos(self, fleets: np.ndarray) -> list[dict[str, Any]]:
        health = self.sim.health[fleets].reshape(-1, self.sim.n_components).copy()
        return [
            {
                "health": h,
                "share": 0.0,
                "hover_distance": 0.0,
                "cruise_distance": 0.0,
                "failed_component": -1,
                "mission_distance": 0.0,
            }
            for h in health
        ]

    # -- rendering ---------------------------------------------------------------------------
    def render(self) -> list[Any] | None:
        """One frame per fleet (``ansi``: text, ``rgb_array``: image); ``human`` prints them."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; nothing to render")
            return None
        if not self._fleets.started:
            raise RuntimeError("render() called before reset()")
        s, names = self.sim, self.sim.layout.names
        draw = rgb_array if self.render_mode == "rgb_array" else ansi_table
        frames: list[Any] = [
            draw(
                s.health[b],
                names,
                f"fleet {b}, mission {self.num_moves[b]}: next D={s.mission_distance[b]:.1f}",
            )
            for b in range(self.num_fleets)
        ]
        if self.render_mode == "human":
            print("".join(frames), end="")
            return None
        return frames

    def close(self) -> None:
        self.closed = True
