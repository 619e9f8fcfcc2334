"""B fleets x N UAV agents as ``N * B`` slots of one shared policy, one core step per step:
:class:`UAVFleetAgentBatch` (``uav_fleet_v0``) and :class:`MaintainedFleetAgentBatch`
(``uav_fleet_v1``, below), on the common :class:`FleetAgentBatch`.

``uav_fleet_v0``: the native, batched counterpart of SuperSuit's vector env over
``uav_fleet_v0.parallel_env`` (``uav_fleet_env.wrappers.make_vec_env``): the same slots,
observations, rewards and seeding, but every fleet is a row of one
:class:`~uav_fleet_env.core.FleetSimulator` instead of a ParallelEnv copy behind per-agent dicts.
It needs no RL library;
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

``uav_fleet_v1``: :class:`MaintainedFleetAgentBatch` is the same batch of ``uav_fleet_v1``
fleets on one :class:`~uav_fleet_env.core.MaintainedFleets`, the native counterpart of SuperSuit's
vector env over ``uav_fleet_v1.parallel_env(..., agent_death="mask")``; where it differs from the
table above:

==========================  ====================================================================
Property                    Value
==========================  ====================================================================
Observation (each slot)     the ParallelEnv's (``maintained_agent_observations``): ``Box(0, 1,
                            (C + 7 + H,), float32)``, ``(C + 7 + N (C + 2) + H,)`` with
                            ``observe_fleet=True`` (``H``: the demand's forecast length, 0
                            without one)
Action (each slot)          the ParallelEnv's: ``Box(0, 1, (2,), float32)``, [share weight,
                            maintenance request (``> 0.5``)]; ``action_encoding="logit"``:
                            ``Box([-5, 0], [5, 1])``; ``step`` takes ``(N B, 2)``. Every UAV acts
                            every step (``agent_death="mask"``): a down UAV's action is checked,
                            then ignored. NaN, inf or negative weights, NaN requests: the
                            ParallelEnv's ``ValueError`` after ``slot k (fleet j, uav_i): ``
Reward                      ``(N B,)`` float64: the team reward of the fleet, in every slot
Terminated / truncated      all slots of a fleet together: every UAV lost (``attrition``) /
                            ``max_cycles`` missions; fleets end (and restart) at missions of
                            their own
Infos                       the ParallelEnv's per-agent infos (16 per-UAV keys, 12 team keys),
                            plus ``TimeLimit.truncated``, ``terminal_observation`` and
                            ``final_info`` as above
==========================  ====================================================================

**Arguments**: ``num_fleets`` and those of ``uav_fleet_v1.parallel_env`` (``agent_death`` must be
``"mask"``, the default), or :meth:`MaintainedFleetAgentBatch.from_parallel_env`. The seeding is
the rule above, with the v1 ParallelEnv.

>>> from uav_fleet_env.batched import MaintainedFleetAgentBatch
>>> v1 = MaintainedFleetAgentBatch(2, n_uavs=3, scenario="attrition", max_cycles=4)
>>> obs, infos = v1.reset(seed=0)  # fleet j: uav_fleet_v1.parallel_env(...).reset(seed=0 + j)
>>> obs.shape, v1.action_space.shape, infos[4]["up"]
((6, 17), (2,), True)
>>> obs, rewards, terms, truncs, infos = v1.step(np.tile([1.0, 0.0], (6, 1)))
>>> rewards.shape, bool(rewards[0] == rewards[2]), infos[0]["missions_elapsed"]
((6,), True, 1)
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from ..allocation import (
    batch_to_allocation,
    check_action_encoding,
    logits_to_weights,
    pair_error,
    real_weights,
    share_bounds,
)
from ..checks import RENDER_MODES, check_bool, check_render_mode
from ..core import MaintainedFleets, MaintenanceOutcome
from ..core.maintenance import (
    build_maintained_fleets,
)
from ..core.params import check_choice
from ..observation import (
    AvailabilityFeatures,
    agent_obs_dim,
    agent_observations,
    availability_features,
    maintained_agent_observations,
    maintained_obs_dim,
)
from ..render import ansi_table, maintained_frame, rgb_array
from .fleets import FleetBatch, SlotSeeds, check_fleets_fit, check_num_envs, v0_fleets
from .vector_base import AutoresetMode

__all__ = ["FleetAgentBatch", "MaintainedFleetAgentBatch", "UAVFleetAgentBatch"]


class FleetAgentBatch:
    """What both agent batches share: the slots (``N * B``, fleet-major), reset and step with
    same-step auto-resets of the fleets whose episode ended (``terminal_observation``,
    ``final_info``, ``TimeLimit.truncated``, ``reset_infos``), rendering and closing. A subclass
    sets the attributes below and implements the ``_decode``, ``_obs``, ``_step_infos``,
    ``_reset_infos`` and ``_frames`` hooks."""

    metadata = {
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    _fleets: FleetBatch
    sim: Any
    num_fleets: int
    n_uavs: int
    num_envs: int
    max_cycles: int
    render_mode: str | None
    possible_agents: list[str]
    observation_space: gymnasium.spaces.Box
    action_space: gymnasium.spaces.Box
    reset_infos: list[dict[str, Any]]
    closed: bool

    def _init_slots(self, dim: int, low: Any, high: Any, action_dims: int) -> None:
        """The slots of ``self._fleets`` (set), with observations of ``dim`` entries."""
        fleets: Any = self._fleets
        self.sim = fleets.sim
        self.num_fleets = fleets.num_envs
        self.n_uavs = n = fleets.n_uavs
        self.max_cycles = fleets.max_cycles
        self.num_envs = n * self.num_fleets
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self.observation_space = gymnasium.spaces.Box(0.0, 1.0, (dim,), np.float32)
        self.action_space = gymnasium.spaces.Box(low, high, (action_dims,), np.float32)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self.closed = False

    TASK: str
    """The task of the ParallelEnv whose agents this batch holds (its ``metadata["name"]``)."""

    @classmethod
    def from_parallel_env(cls, par_env: Any, num_fleets: int = 1) -> Any:
        """``num_fleets`` fleets configured like ``par_env``, a bare ``parallel_env(...)`` of the
        batch's task (v1: with ``agent_death="mask"``)."""
        # asked of the class, not the instance: PettingZoo's wrappers forward attribute reads, and
        # a wrapper the native path would silently drop must be refused (the engine imports no
        # view); a class with batch_config is the bare env, whose own metadata names its task
        batch_config = getattr(type(par_env), "batch_config", None)
        if batch_config is None or par_env.metadata.get("name") != cls.TASK:
            raise TypeError(
                f"the native batch copies the configuration of a bare {cls.TASK}.parallel_env(...)"
                f"; got {type(par_env).__name__}. Wrappers are not applied by the native path: "
                "build the vector env with uav_fleet_env.wrappers.make_sb3_vec_env / make_vec_env"
                " for a wrapped env"
            )
        return cls(num_fleets, **batch_config(par_env))  # type: ignore[call-arg]

    @property
    def num_moves(self) -> np.ndarray:
        """(B,) missions flown in each fleet's current episode."""
        return self._fleets.num_moves  # type: ignore[attr-defined]

    def _slot_name(self, b: int, i: int) -> str:
        return f"slot {b * self.n_uavs + i} (fleet {b}, uav_{i})"

    # -- episode -----------------------------------------------------------------------------
    def reset(
        self, seed: SlotSeeds = None, options: dict | None = None
    ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Start an episode in every fleet (seeds per fleet, see the module docstring)."""
        if self.closed:
            raise RuntimeError("reset() called after close()")
        self._fleets.reset(seed)
        obs = self._obs()
        infos = self._reset_infos(np.arange(self.num_fleets))
        self.reset_infos = list(infos)
        return obs, infos

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        if self.closed:
            raise RuntimeError("step() called after close()")
        if not self._fleets.started:
            raise RuntimeError("step() called before reset()")
        n = self.n_uavs
        action = self._decode(actions)
        out, terminated, truncated = self._fleets.step(action)  # type: ignore[attr-defined]
        obs = self._obs()
        slot_trunc = np.repeat(truncated, n)
        infos = self._step_infos(action, out, slot_trunc.tolist())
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

    # -- the hooks of a batch ----------------------------------------------------------------
    def _decode(self, actions: Any) -> Any:
        """The core's action of the ``(N B, ...)`` slot actions, checked."""
        raise NotImplementedError

    def _obs(self, fleets: np.ndarray | None = None) -> np.ndarray:
        """``(N B, dim)`` observations (only the slots of ``fleets``, if given)."""
        raise NotImplementedError

    def _step_infos(self, action: Any, out: Any, truncs: list[bool]) -> list[dict[str, Any]]:
        """The ``N B`` infos of a step (after :meth:`_obs`), ``TimeLimit.truncated`` last."""
        raise NotImplementedError

    def _reset_infos(self, fleets: np.ndarray) -> list[dict[str, Any]]:
        """The reset infos of the slots of ``fleets`` (after their :meth:`_obs`)."""
        raise NotImplementedError

    def _frames(self) -> list[Any]:
        """One frame per fleet in ``render_mode`` (``ansi``/``human``: text)."""
        raise NotImplementedError

    # -- rendering ---------------------------------------------------------------------------
    def render(self) -> list[Any] | None:
        """One frame per fleet (``ansi``: text, ``rgb_array``: image); ``human`` prints them."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; nothing to render")
            return None
        if not self._fleets.started:
            raise RuntimeError("render() called before reset()")
        frames = self._frames()
        if self.render_mode == "human":
            print("".join(frames), end="")
            return None
        return frames

    def close(self) -> None:
        self.closed = True


# -- uav_fleet_v0 -------------------------------------------------------------------------------
class UAVFleetAgentBatch(FleetAgentBatch):
    """See the module docstring: it is the specification of this batch."""

    TASK = "uav_fleet_v0"

    def __init__(
        self,
        num_fleets: int = 1,
        n_uavs: int = 4,
        *,
        observe_fleet: bool = False,
        render_mode: str | None = None,
        action_encoding: str = "weight",
        **fleet: Any,
    ) -> None:
        """``fleet``: the arguments of :func:`~uav_fleet_env.checks.build_simulator`."""
        self.action_encoding = check_action_encoding(action_encoding)
        self._fleets = v0_fleets(check_num_envs(num_fleets, "num_fleets"), n_uavs, **fleet)
        self.render_mode = check_render_mode(render_mode)
        if not isinstance(observe_fleet, bool | np.bool_):  # bool("no") is True
            raise TypeError(f"observe_fleet must be a bool, got {observe_fleet!r}")
        self.observe_fleet = bool(observe_fleet)
        fleets = self._fleets
        dim = agent_obs_dim(fleets.n_uavs, fleets.sim.n_components, self.observe_fleet)
        low, high = share_bounds(self.action_encoding)
        self._init_slots(dim, low, high, 1)

    def _decode(self, actions) -> np.ndarray:
        s, n = self.num_envs, self.n_uavs
        layout = f"one share weight per slot; slot k = fleet k // {n}, uav_(k % {n})"
        w = real_weights(actions, ((s, 1), (s,)), layout).reshape(self.num_fleets, n)
        return batch_to_allocation(w, self.possible_agents, self._slot_name, self.action_encoding)

    def _obs(self, fleets: np.ndarray | None = None) -> np.ndarray:
        s = self.sim
        health, (hover, cruise) = s.health, s.upcoming_legs()
        if fleets is not None:
            health, hover, cruise = health[fleets], hover[fleets], cruise[fleets]
        obs = agent_observations(
            health, hover, cruise, s.mission_params.max_distance, self.observe_fleet
        )
        return obs.reshape(-1, obs.shape[-1])

    def _step_infos(self, action: np.ndarray, out: Any, truncs: list[bool]) -> list[dict]:
        health = self.sim.health.reshape(self.num_envs, -1).copy()
        return [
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
                action.ravel().tolist(),
                out.hover.ravel().tolist(),
                out.cruise.ravel().tolist(),
                np.ravel(out.failed_component).tolist(),
                np.repeat(out.distance, self.n_uavs).tolist(),
                truncs,
                strict=True,
            )
        ]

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

    def _frames(self) -> list[Any]:
        s, names = self.sim, self.sim.layout.names
        draw = rgb_array if self.render_mode == "rgb_array" else ansi_table
        return [
            draw(
                s.health[b],
                names,
                f"fleet {b}, mission {self.num_moves[b]}: next D={s.mission_distance[b]:.1f}",
            )
            for b in range(self.num_fleets)
        ]


# -- uav_fleet_v1 -------------------------------------------------------------------------------


class MaintainedFleetAgentBatch(FleetAgentBatch):
    """B ``uav_fleet_v1`` fleets x N UAV agents as ``N * B`` slots (``agent_death="mask"``); see
    the module docstring."""

    TASK = "uav_fleet_v1"

    def __init__(
        self,
        num_fleets: int = 1,
        n_uavs: int = 4,
        *,
        observe_fleet: bool = False,
        agent_death: str = "mask",
        render_mode: str | None = None,
        action_encoding: str = "weight",
        **fleet: Any,
    ) -> None:
        """``fleet``: the arguments of
        :func:`~uav_fleet_env.core.maintenance.build_maintained_fleets`."""
        b = check_num_envs(num_fleets, "num_fleets")
        # the ParallelEnv's checks, in its order
        self.action_encoding = check_action_encoding(action_encoding)
        sim: MaintainedFleets = build_maintained_fleets(n_uavs, **fleet)
        self.scenario = sim.scenario
        self.params = sim.params
        self.observe_fleet = check_bool("observe_fleet", observe_fleet)
        death = check_choice("agent_death", agent_death, ("remove", "mask"))
        if death != "mask":
            raise ValueError(
                "the agent batch gives every UAV a fixed slot (agent_death='mask': a down UAV's "
                "action is ignored); agent_death='remove' changes the agent set, which fixed "
                "slots cannot follow: use the SuperSuit route with black_death_v0 for it"
            )
        self.agent_death = death
        self.render_mode = check_render_mode(render_mode)
        n, c = sim.n_uavs, sim.n_components
        dim = maintained_obs_dim(n, c, self.observe_fleet, sim.forecast_length)
        check_fleets_fit(b, sim, "num_fleets", extra=n * dim * 4)  # (+ its observations)
        self._fleets = FleetBatch(b, sim)
        w_low, w_high = share_bounds(self.action_encoding)
        low = np.array([w_low, 0.0], np.float32)
        high = np.array([w_high, 1.0], np.float32)
        self._init_slots(dim, low, high, 2)
        self.sim: MaintainedFleets = sim
        self._features: AvailabilityFeatures | None = None
        self._shares: np.ndarray | None = None  # (B, N) of the last step, for rgb_array

    # -- actions -----------------------------------------------------------------------------
    def _decode(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(weights, requests)`` (B, N) of the ``(N B, 2)`` slot actions, checked as the
        ParallelEnv checks each agent's (the first bad slot named)."""
        s, n = self.num_envs, self.n_uavs
        share = "logit" if self.action_encoding == "logit" else "weight"
        layout = (
            f"[share {share}, maintenance request] per slot; slot k = fleet k // {n}, uav_(k % {n})"
        )
        a = real_weights(actions, (s, 2), layout).astype(float, copy=False)
        w, m = a[:, 0], a[:, 1]
        ok = np.isfinite(w)
        if self.action_encoding == "weight":
            ok &= w >= 0
        ok &= ~np.isnan(m)
        if np.count_nonzero(ok) != s:
            k = int(np.flatnonzero(~ok)[0])
            error = pair_error(f"uav_{k % n}", float(w[k]), float(m[k]), self.action_encoding)
            raise ValueError(f"{self._slot_name(k // n, k % n)}: {error}")
        weights = w if self.action_encoding == "weight" else logits_to_weights(w)
        b = self.num_fleets
        return weights.reshape(b, n), (m > 0.5).reshape(b, n)

    # -- observations and infos --------------------------------------------------------------
    def _obs(self, fleets: np.ndarray | None = None) -> np.ndarray:
        # the availability is read once per call (the infos of the same call use it)
        f = self._features = availability_features(self.sim)
        obs = maintained_agent_observations(self.sim, self.observe_fleet, f)
        if fleets is not None:
            obs = obs[fleets]
        return obs.reshape(-1, obs.shape[-1])

    def _team_infos(
        self, out: MaintenanceOutcome | None, fleets: np.ndarray | None = None
    ) -> list[dict[str, Any]]:
        """The team entries of the infos of each fleet (of ``fleets``), in the ParallelEnv's
        order and types (Python floats, then ints)."""
        f = self._features
        assert f is not None  # _obs() comes first
        idx = slice(None) if fleets is None else fleets
        occupancy = f.hangar_occupancy[idx].tolist()
        queued = f.queued_repairs[idx].tolist()
        elapsed = self.sim.missions_elapsed[idx].tolist()
        if out is None:
            return [
                {
                    "mission_distance": 0.0,
                    "covered_distance": 0.0,
                    "mission_reward": 0.0,
                    "repair_costs": 0.0,
                    "maintenance_costs": 0.0,
                    "reward": 0.0,
                    "failures": 0,
                    "maintenance_count": 0,
                    "hangar_occupancy": occ,
                    "queued_repairs": q,
                    "missions_elapsed": e,
                    "missions_skipped": 0,
                }
                for occ, q, e in zip(occupancy, queued, elapsed, strict=True)
            ]
        return [
            {
                "mission_distance": d,
                "covered_distance": cov,
                "mission_reward": mr,
                "repair_costs": rc,
                "maintenance_costs": mc,
                "reward": r,
                "failures": nf,
                "maintenance_count": nm,
                "hangar_occupancy": occ,
                "queued_repairs": q,
                "missions_elapsed": e,
                "missions_skipped": 0,
            }
            for d, cov, mr, rc, mc, r, nf, nm, occ, q, e in zip(
                np.asarray(out.distance, dtype=float).tolist(),
                np.asarray(out.covered, dtype=float).tolist(),
                np.asarray(out.mission_reward, dtype=float).tolist(),
                np.asarray(out.repair_costs, dtype=float).tolist(),
                np.asarray(out.maintenance_costs, dtype=float).tolist(),
                np.asarray(out.reward, dtype=float).tolist(),
                np.count_nonzero(out.failed, axis=1).tolist(),
                np.count_nonzero(out.maintenance_started, axis=1).tolist(),
                occupancy,
                queued,
                elapsed,
                strict=True,
            )
        ]

    def _step_infos(
        self, action: tuple[np.ndarray, np.ndarray], out: MaintenanceOutcome, truncs: list[bool]
    ) -> list[dict[str, Any]]:
        f = self._features
        assert f is not None  # _obs() comes first
        n = self.n_uavs
        self._shares = np.array(out.share, dtype=float)
        team = self._team_infos(out)
        health = self.sim.health.reshape(self.num_envs, -1).copy()
        columns = [
            np.ravel(x).tolist()
            for x in (
                out.share,
                out.hover,
                out.cruise,
                out.flown,
                out.flew,
                out.failed,
                out.failed_component,
                action[1],
                out.maintenance_started,
                out.maintenance_refused,
                out.maintenance_ignored,
                out.returned,
                f.up,
                f.down_for,
                f.lost,
            )
        ]
        return [
            {
                "health": h,
                "share": sh,
                "hover_distance": hv,
                "cruise_distance": cr,
                "flown_distance": fl,
                "flew": fw,
                "failed": fd,
                "failed_component": fc,
                "maintenance_requested": rq,
                "maintenance_started": ms,
                "maintenance_refused": mf,
                "maintenance_ignored": mi,
                "returned": rt,
                "up": up,
                "down_for": dn,
                "lost": lo,
                **team[k // n],
                "TimeLimit.truncated": t,
            }
            for k, (h, sh, hv, cr, fl, fw, fd, fc, rq, ms, mf, mi, rt, up, dn, lo, t) in enumerate(
                zip(health, *columns, truncs, strict=True)
            )
        ]

    def _reset_infos(self, fleets: np.ndarray) -> list[dict[str, Any]]:
        f = self._features
        assert f is not None  # _obs() comes first
        n = self.n_uavs
        team = self._team_infos(None, fleets)
        health = self.sim.health[fleets].reshape(-1, self.sim.n_components).copy()
        up, down, lost = (x[fleets].ravel().tolist() for x in (f.up, f.down_for, f.lost))
        return [
            {
                "health": h,
                "share": 0.0,
                "hover_distance": 0.0,
                "cruise_distance": 0.0,
                "flown_distance": 0.0,
                "flew": False,
                "failed": False,
                "failed_component": -1,
                "maintenance_requested": False,
                "maintenance_started": False,
                "maintenance_refused": False,
                "maintenance_ignored": False,
                "returned": False,
                "up": u,
                "down_for": d,
                "lost": lo,
                **team[k // n],
            }
            for k, (h, u, d, lo) in enumerate(zip(health, up, down, lost, strict=True))
        ]

    # -- rendering ---------------------------------------------------------------------------
    def _frames(self) -> list[Any]:
        """The ParallelEnv's frame of each fleet, its title after ``fleet j, ``."""
        s = self.sim
        f = availability_features(s)
        frames: list[Any] = []
        for j in range(self.num_fleets):
            shares = [0.0] * self.n_uavs if self._shares is None else self._shares[j].tolist()
            mission = int(s.missions_elapsed[j])
            frames.append(
                maintained_frame(
                    s, j, mission, f.down_for[j].tolist(), shares, self.render_mode, f"fleet {j}, "
                )
            )
        return frames
