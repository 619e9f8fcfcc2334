"""The ParallelEnv of ``uav_fleet_v1``: a batch of one of :class:`MaintainedFleets`.

Its specification is the docstring of :mod:`uav_fleet_env.uav_fleet_v1`.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from .allocation import check_action_encoding, logits_to_weights, pair_error, share_bounds
from .checks import RENDER_MODES, check_bool
from .core.maintenance import MaintenanceOutcome, build_maintained_fleets, fleet_arguments
from .core.params import check_choice
from .observation import (
    AvailabilityFeatures,
    availability_features,
    maintained_agent_observations,
    maintained_obs_dim,
    maintained_state,
    maintained_state_dim,
)
from .render import maintained_frame
from .uav_fleet import FleetAgents

AGENT_DEATH_MODES = ("remove", "mask")
_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


def _holds_bool(value: Any) -> bool:
    """Whether a nest of lists and tuples holds a bool: numpy reads ``[0.5, True]`` as the float
    array ``[0.5, 1.0]``, so its dtype does not show it."""
    if isinstance(value, list | tuple):
        return any(_holds_bool(x) for x in value)
    return isinstance(value, bool | np.bool_) or (
        isinstance(value, np.ndarray) and value.dtype == np.bool_
    )


def action_pair(agent: str, value: Any, encoding: str = "weight") -> tuple[float, bool]:
    """One agent's action as (share action, maintenance request); see the spec for what counts.
    The share action is a weight (``encoding="weight"``: finite, >= 0) or a logit (``"logit"``:
    finite; :func:`uav_fleet_env.allocation.logits_to_weights` makes it a weight)."""
    if type(value) is np.ndarray and value.dtype in _FLOATS and value.size == 2:
        w, m = (value if value.ndim == 1 else value.reshape(-1)).tolist()
    else:
        try:
            v = np.asarray(value)
        except (TypeError, ValueError):  # ragged nests, objects numpy cannot read
            raise ValueError(
                f"step(): action of {agent} is {value!r:.80}; expected two numbers [share weight, "
                "maintenance request]"
            ) from None
        if v.dtype.kind == "O" and v.size == 2:
            # numpy holds a Python int beyond 64 bits as an object: still a number
            xs = v.reshape(-1).tolist()
            if all(isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_) for x in xs):
                try:
                    v = np.asarray([float(x) for x in xs])
                except OverflowError:
                    raise ValueError(
                        f"step(): action of {agent} is {value!r:.80}, beyond the float64 range"
                    ) from None
        mixed = v.dtype.kind in "iuf" and isinstance(value, list | tuple) and _holds_bool(value)
        if v.dtype.kind not in "iuf" or mixed:
            what = "a bool among numbers" if mixed else f"dtype {v.dtype}"
            raise TypeError(
                f"step(): action of {agent} is {value!r:.80} ({what}); expected two real numbers "
                "(ints or floats; not bools, strings, complex numbers or objects)"
            )
        if v.size != 2:
            raise ValueError(
                f"step(): action of {agent} has shape {v.shape}; expected two numbers [share "
                "weight, maintenance request]: shape (2,) or any other shape of size 2"
            )
        w, m = (float(x) for x in v.reshape(-1).tolist())
    error = pair_error(agent, w, m, encoding)
    if error is not None:
        raise ValueError(error)
    return w, m > 0.5


class MaintainedFleetParallelEnv(FleetAgents):
    """See :mod:`uav_fleet_env.uav_fleet_v1`: its docstring is the specification of this env."""

    metadata = {
        "name": "uav_fleet_v1",
        "render_modes": list(RENDER_MODES),
        "is_parallelizable": True,
        "render_fps": 4,
    }

    def batch_config(self) -> dict[str, Any]:
        """The keyword arguments of this env's configuration, as the batched core takes them
        (``MaintainedFleetAgentBatch.from_parallel_env``)."""
        return dict(
            **fleet_arguments(self.sim),
            observe_fleet=self.observe_fleet,
            agent_death=self.agent_death,
            render_mode=self.render_mode,
            action_encoding=self.action_encoding,
        )

    def __init__(
        self,
        n_uavs: int = 4,
        *,
        observe_fleet: bool = False,
        agent_death: str = "mask",
        render_mode: str | None = None,
        action_encoding: str = "weight",
        **fleet: Any,
    ) -> None:
        """``fleet``: the arguments of
        :func:`~uav_fleet_env.core.maintenance.build_maintained_fleets` (``scenario``, its
        fields, ``max_distance``, ``n_hover_motors``, ``degradation``, ``mission``)."""
        self.action_encoding = check_action_encoding(action_encoding)
        self.sim = build_maintained_fleets(n_uavs, **fleet)
        self.scenario = self.sim.scenario
        self.params = self.sim.params
        observe_fleet = check_bool("observe_fleet", observe_fleet)
        self.agent_death = check_choice("agent_death", agent_death, AGENT_DEATH_MODES)
        n, c, h = self.sim.n_uavs, self.sim.n_components, self.sim.forecast_length
        low: float | np.ndarray
        high: float | np.ndarray
        if self.action_encoding == "weight":
            low, high = 0.0, 1.0
        else:  # [share logit, maintenance request]: only the share's bounds change
            w_low, w_high = share_bounds(self.action_encoding)
            low = np.array([w_low, 0.0], np.float32)
            high = np.array([w_high, 1.0], np.float32)
        self._agents_of(
            observe_fleet, render_mode, maintained_obs_dim(n, c, observe_fleet, h),
            gymnasium.spaces.Box(low, high, (2,), np.float32), maintained_state_dim(n, c, h),
            self.sim.extra_bytes(n, c),
        )  # fmt: skip
        self.max_cycles = self.params.max_cycles
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.num_moves = 0
        self._down_for = np.zeros(n, dtype=np.int64)
        self._up = np.ones(n, dtype=bool)
        self._lost = np.zeros(n, dtype=bool)
        self._occupancy = self._queued = 0
        self._features: AvailabilityFeatures | None = None  # read once per step (_refresh)
        self._infos: dict[str, dict[str, Any]] = {}

    # -- episode -----------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        self.sim.reset([self._next_episode(seed)])  # as v0
        self.agents = list(self.possible_agents)
        self._started = True
        self.num_moves = 0
        self._refresh()
        self._infos = self._make_infos(None, np.zeros(self.n_uavs, dtype=bool), 0.0, 0)
        obs = self._observations()
        return dict(zip(self.possible_agents, obs, strict=True)), self._infos

    def _observations(self) -> np.ndarray:
        """(N, obs_dim) float32, agent order (from what :meth:`_refresh` read)."""
        return maintained_agent_observations(self.sim, self.observe_fleet, self._features)[0]

    def _refresh(self) -> None:
        """Read the availability of the fleet once per step (obs, state, infos use it)."""
        f = self._features = availability_features(self.sim)
        self._up, self._lost, self._down_for = f.up[0], f.lost[0], f.down_for[0]
        self._occupancy = int(f.hangar_occupancy[0])
        self._queued = int(f.queued_repairs[0])

    def state(self) -> np.ndarray:
        if not self._started:
            raise RuntimeError("state() called before reset()")
        return maintained_state(self.sim, self._features)[0]

    def _make_infos(
        self,
        out: MaintenanceOutcome | None,
        requested: np.ndarray,
        reward: float,
        skipped: int,
        returned: np.ndarray | None = None,
        keys: list[str] | None = None,
    ) -> dict[str, dict[str, Any]]:
        s = self.sim
        n = self.n_uavs
        # One conversion to Python numbers per array, then one dict display per agent (the
        # team's entries merged in: quicker than spelling them out).
        if out is None:
            share = hover = cruise = flown = [0.0] * n
            flew = failed = started = refused = ignored = rt = [False] * n
            fc = [-1] * n
            covered = mission_reward = repair_costs = maint_costs = distance = 0.0
            n_fail = n_maint = 0
        else:
            share, hover = out.share[0].tolist(), out.hover[0].tolist()
            cruise, flown = out.cruise[0].tolist(), out.flown[0].tolist()
            failed_row, started_row = out.failed[0], out.maintenance_started[0]
            flew, failed, started = out.flew[0].tolist(), failed_row.tolist(), started_row.tolist()
            refused = out.maintenance_refused[0].tolist()
            ignored = out.maintenance_ignored[0].tolist()
            fc = out.failed_component[0].tolist()
            rt = (out.returned[0] if returned is None else returned).tolist()
            covered = float(out.covered[0])
            mission_reward = float(out.mission_reward[0])
            repair_costs = float(out.repair_costs[0])
            maint_costs = float(out.maintenance_costs[0])
            distance = float(out.distance[0])
            n_fail = int(np.count_nonzero(failed_row))
            n_maint = int(np.count_nonzero(started_row))
        rq, up, lost = requested.tolist(), self._up.tolist(), self._lost.tolist()
        down = self._down_for.tolist()
        team = {
            "mission_distance": distance,
            "covered_distance": covered,
            "mission_reward": mission_reward,
            "repair_costs": repair_costs,
            "maintenance_costs": maint_costs,
            "reward": float(reward),
            "failures": n_fail,
            "maintenance_count": n_maint,
            "hangar_occupancy": self._occupancy,
            "queued_repairs": self._queued,
            "missions_elapsed": int(s.missions_elapsed[0]),
            "missions_skipped": int(skipped),
        }
        health = s.health[0]
        index = self._index
        infos = {}
        for a in self.possible_agents if keys is None else keys:
            i = index[a]
            infos[a] = {
                "health": health[i].copy(),
                "share": share[i],
                "hover_distance": hover[i],
                "cruise_distance": cruise[i],
                "flown_distance": flown[i],
                "flew": flew[i],
                "failed": failed[i],
                "failed_component": fc[i],
                "maintenance_requested": rq[i],
                "maintenance_started": started[i],
                "maintenance_refused": refused[i],
                "maintenance_ignored": ignored[i],
                "returned": rt[i],
                "up": up[i],
                "down_for": down[i],
                "lost": lost[i],
                **team,
            }
        return infos

    def _read_actions(self, actions: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        live = set(self.agents)
        if actions.keys() != live:
            keys = set(actions)
            unknown = sorted(map(str, keys - self._agent_set))
            absent = sorted(keys & self._agent_set - live, key=self._index.__getitem__)
            missing = sorted(live - keys, key=self._index.__getitem__)
            parts = []
            if unknown:
                parts.append(f"unknown agent(s) {unknown}")
            if absent:
                parts.append(
                    f"action(s) for agent(s) not in env.agents {absent} (down: in the hangar, "
                    "queued or lost)"
                )
            if missing:
                parts.append(f"missing action(s) for {missing}")
            raise ValueError(
                "step(): " + " and ".join(parts) + "; exactly the agents in env.agents act"
            )
        w, req = [0.0] * self.n_uavs, [False] * self.n_uavs
        index = self._index
        encoding = self.action_encoding
        for a in self.agents:
            i = index[a]
            w[i], req[i] = action_pair(a, actions[a], encoding)
        if encoding == "weight":
            return np.array(w), np.array(req)
        # exp(clip(l) - L) per UAV: the core's normalisation over the UAVs that fly makes it the
        # softmax over them (down UAVs' entries, here exp(-L) or their ignored logit, drop out)
        return logits_to_weights(np.array(w)), np.array(req)

    def step(self, actions: dict[str, Any]):
        if not self._steppable(actions):
            return {}, {}, {}, {}, {}
        weights, requested = self._read_actions(actions)
        acting = self.agents
        sim = self.sim
        was_up = sim.up[0]
        out = sim.step(weights[None, :], requested[None, :])
        reward = float(out.reward[0])
        returned = out.returned[0]
        skipped = 0
        remove = self.agent_death == "remove"
        if remove:
            # Nobody up, the episode not over: the missions until a UAV is back fly no one and
            # pay nothing (reward 0), so they are flown here rather than handed to no agent.
            n = self.n_uavs
            while not sim.up[0].any() and not (sim.terminated[0] or sim.truncated[0]):
                more = sim.step(np.zeros((1, n)))
                reward += float(more.reward[0])
                returned = returned | more.returned[0]
                skipped += 1
        self.num_moves = int(sim.missions_elapsed[0])
        self._refresh()
        terminated = bool(sim.terminated[0])
        truncated = bool(sim.truncated[0])
        over = terminated or truncated
        up_now = self._up
        if not remove or not np.count_nonzero(was_up != up_now):
            # Nobody left or came back (or every agent stays, "mask"): the flags are the team's.
            keys = list(acting) if remove else list(self.possible_agents)
            next_agents = [] if over else list(keys)
            terms = dict.fromkeys(keys, terminated)
            truncs = dict.fromkeys(keys, truncated and not terminated)
        else:
            acting_set = set(acting)
            keys = [
                a
                for a, u in zip(self.possible_agents, up_now.tolist(), strict=True)
                if a in acting_set or (u and not over)
            ]
            next_agents = [] if over else [a for a in keys if up_now[self._index[a]]]
            terms, truncs = {}, {}
            for a in keys:
                i = self._index[a]
                gone_now = bool(was_up[i] and not up_now[i])  # left env.agents
                term = terminated or bool(self._lost[i] and was_up[i])
                terms[a], truncs[a] = term, not term and (truncated or gone_now)
        all_obs = self._observations()
        if keys == self.possible_agents:
            obs = dict(zip(keys, all_obs, strict=True))
        else:
            obs = {a: all_obs[self._index[a]] for a in keys}
        rewards = dict.fromkeys(keys, reward)
        self._infos = self._make_infos(out, requested, reward, skipped, returned, keys)
        self.agents = next_agents
        return obs, rewards, terms, truncs, self._infos

    def _frame(self, mode: str) -> Any:
        # a UAV out of env.agents (agent_death="remove") has no info: it flew no share
        shares = [self._infos.get(a, {}).get("share", 0.0) for a in self.possible_agents]
        return maintained_frame(self.sim, 0, self.num_moves, self._down_for.tolist(), shares, mode)
