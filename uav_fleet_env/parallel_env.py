"""The one ParallelEnv of the fleet tasks: a batch of one of the core, whose task is a rule set of
it (``task="uav_fleet_v0"``, the paper's: :data:`~uav_fleet_env.core.maintenance.V0_RULES`;
``"uav_fleet_v1"``: a scenario of failures, repairs and maintenance). Each task's specification is
the docstring of its face, :mod:`uav_fleet_env.uav_fleet_v0` and :mod:`uav_fleet_env.uav_fleet_v1`;
what differs between them is what the core's rule set makes differ (an action's maintenance
request, the availability in the observation and the infos, UAVs that leave ``env.agents``).
"""

from __future__ import annotations

import copy
import difflib
import numbers
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from .allocation import (
    actions_to_weights,
    check_action_encoding,
    logits_to_weights,
    pair_error,
    share_bounds,
    weights_to_allocation,
)
from .checks import (
    RENDER_MODES,
    build_simulator,
    check_bool,
    check_render_mode,
    check_seed,
    simulator_arguments,
)
from .core.maintenance import MaintenanceOutcome, build_maintained_fleets, fleet_arguments
from .core.memory import check_fleet_memory
from .core.params import check_choice
from .observation import (
    AvailabilityFeatures,
    agent_obs_dim,
    agent_observations,
    availability_features,
    fleet_state,
    maintained_agent_observations,
    maintained_obs_dim,
    maintained_state,
    maintained_state_dim,
    state_dim,
)
from .render import ansi_table, maintained_frame, rgb_array

TASKS = ("uav_fleet_v0", "uav_fleet_v1")
AGENT_DEATH_MODES = ("remove", "mask")
_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))

AGENT_BYTES = 4096
"""Memory per agent beyond the simulator (measured: its spaces, dicts and info arrays)."""
OBS_ENTRY_BYTES = 20
"""Memory per entry of an agent's observation (measured: the float32 value and the float32 low,
high and bool bounds of its Box space, with the temporaries of building them)."""


_EXPECTED = {1: "one number", 2: "two numbers [share weight, maintenance request]"}
_REAL = {1: "a real number", 2: "two real numbers"}


def agent_action(agent: str, value: Any, width: int) -> list[float]:
    """One agent's action as its ``width`` numbers (``uav_fleet_v0``: its share action;
    ``uav_fleet_v1``: [share action, maintenance request]): real numbers of any integer or
    floating dtype, as a scalar or an array-like of any shape holding ``width`` of them; see the
    task's spec for what counts. Their values are checked by the caller."""
    if type(value) is np.ndarray and value.dtype in _FLOATS and value.size == width:
        return (value if value.ndim == 1 else value.reshape(-1)).tolist()
    try:
        v = np.asarray(value)
    except (TypeError, ValueError):  # ragged nests, objects numpy cannot read
        raise ValueError(
            f"step(): action of {agent} is {value!r:.80}; expected {_EXPECTED[width]}"
        ) from None
    if v.dtype.kind == "O" and v.size == width:
        # numpy holds a Python int beyond 64 bits as an object: still a number
        xs = v.reshape(-1).tolist()
        if all(isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_) for x in xs):
            try:
                v = np.asarray([float(x) for x in xs])
            except OverflowError:
                raise ValueError(
                    f"step(): action of {agent} is {value!r:.80}, beyond the float64 range"
                ) from None
    # numpy reads [0.5, True] as the float array [0.5, 1.0]: its dtype does not show the bool
    mixed = v.dtype.kind in "iuf" and isinstance(value, list | tuple) and _holds_bool(value)
    if v.dtype.kind not in "iuf" or mixed:
        what = "a bool among numbers" if mixed else f"dtype {v.dtype}"
        raise TypeError(
            f"step(): action of {agent} is {value!r:.80} ({what}); expected {_REAL[width]} "
            "(ints or floats; not bools, strings, complex numbers or objects)"
        )
    if v.size != width:
        raise ValueError(
            f"step(): action of {agent} has shape {v.shape}; expected {_EXPECTED[width]}: shape "
            f"({width},), a scalar or any other shape of size {width}"
            if width == 1
            else f"step(): action of {agent} has shape {v.shape}; expected {_EXPECTED[width]}: "
            f"shape ({width},) or any other shape of size {width}"
        )
    return [float(x) for x in v.reshape(-1).tolist()]


def _holds_bool(value: Any) -> bool:
    """Whether a nest of lists and tuples holds a bool."""
    if isinstance(value, list | tuple):
        return any(_holds_bool(x) for x in value)
    return isinstance(value, bool | np.bool_) or (
        isinstance(value, np.ndarray) and value.dtype == np.bool_
    )


class FleetParallelEnv(ParallelEnv):
    """One agent per UAV (``uav_0 ...``) of one fleet of the core, under the rules of ``task``;
    the specification is the docstring of the task's face (``uav_fleet_env.uav_fleet_v0`` or
    ``uav_fleet_v1``), whose ``parallel_env`` builds this class."""

    def __init__(
        self,
        n_uavs: int = 4,
        *,
        task: str = "uav_fleet_v1",
        observe_fleet: bool = False,
        agent_death: str = "mask",
        render_mode: str | None = None,
        action_encoding: str = "weight",
        **fleet: Any,
    ) -> None:
        """``fleet``: the arguments of the task's core builder,
        :func:`~uav_fleet_env.checks.build_simulator` for ``uav_fleet_v0`` (``max_cycles``,
        ``max_distance``, ``n_hover_motors``, ``degradation``, ``mission``) or
        :func:`~uav_fleet_env.core.maintenance.build_maintained_fleets` for ``uav_fleet_v1``
        (``scenario``, its fields, and the same model arguments)."""
        self.task = check_choice("task", task, TASKS)
        self.metadata = {
            "name": self.task,
            "render_modes": list(RENDER_MODES),
            "is_parallelizable": True,
            "render_fps": 4,
        }
        self.action_encoding = check_action_encoding(action_encoding)
        self.maintained = maintained = self.task == "uav_fleet_v1"
        build = build_maintained_fleets if maintained else build_simulator
        self.sim = build(n_uavs, **fleet)
        self.params = self.sim.params
        self.max_cycles = self.params.max_cycles
        self.observe_fleet = observe_fleet = check_bool("observe_fleet", observe_fleet)
        self.agent_death = check_choice("agent_death", agent_death, AGENT_DEATH_MODES)
        if not maintained and self.agent_death != "mask":
            raise ValueError(
                f"agent_death={agent_death!r} is uav_fleet_v1's (UAVs down in the hangar leave "
                "env.agents); in uav_fleet_v0 every UAV is an agent until the first failure ends "
                "the episode"
            )
        self.render_mode = check_render_mode(render_mode)
        self.n_uavs = n = self.sim.n_uavs
        c = self.sim.n_components
        low, high = share_bounds(self.action_encoding)
        if maintained:  # [share action, maintenance request]: only the share's bounds change
            self.scenario = self.sim.scenario
            h = self.sim.forecast_length
            obs_dim = maintained_obs_dim(n, c, observe_fleet, h)
            if self.action_encoding == "weight":
                action_space = gymnasium.spaces.Box(0.0, 1.0, (2,), np.float32)
            else:
                action_space = gymnasium.spaces.Box(
                    np.array([low, 0.0], np.float32), np.array([high, 1.0], np.float32), (2,),
                    np.float32,
                )  # fmt: skip
            state_entries, extra_bytes = maintained_state_dim(n, c, h), self.sim.extra_bytes(n, c)
        else:
            obs_dim = agent_obs_dim(n, c, observe_fleet)
            action_space = gymnasium.spaces.Box(low, high, (1,), np.float32)
            state_entries, extra_bytes = state_dim(n, c), 0
        why = f" with {n} agents observing {obs_dim} entries each"
        if observe_fleet:
            why += " (observe_fleet=True: every UAV's healths, so memory grows as n_uavs**2)"
        check_fleet_memory(n, c, extra=n * (AGENT_BYTES + OBS_ENTRY_BYTES * obs_dim) + extra_bytes,
                           why=why)  # fmt: skip
        self.component_names = self.sim.layout.names
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._agent_set = frozenset(self.possible_agents)
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        obs_space = gymnasium.spaces.Box(0.0, 1.0, (obs_dim,), np.float32)
        # one Box per agent, as PettingZoo's own envs hold them (none is shared by two agents)
        self.observation_spaces = {a: copy.deepcopy(obs_space) for a in self.possible_agents}
        self.action_spaces = {a: copy.deepcopy(action_space) for a in self.possible_agents}
        self.state_space = gymnasium.spaces.Box(0.0, 1.0, (state_entries,), np.float32)
        self._seed_seq: np.random.SeedSequence | None = None
        self._started = False
        self.num_moves = 0
        self._down_for = np.zeros(n, dtype=np.int64)
        self._up = np.ones(n, dtype=bool)
        self._lost = np.zeros(n, dtype=bool)
        self._occupancy = self._queued = 0
        self._features: AvailabilityFeatures | None = None  # v1: read once per step (_refresh)
        self._infos: dict[str, dict[str, Any]] = {}

    def batch_config(self) -> dict[str, Any]:
        """The keyword arguments of this env's configuration, as the agent batch of its task
        takes them (``UAVFleetAgentBatch`` / ``MaintainedFleetAgentBatch.from_parallel_env``)."""
        core = fleet_arguments(self.sim) if self.maintained else simulator_arguments(self.sim)
        own = {"agent_death": self.agent_death} if self.maintained else {}  # (v0 has none)
        return dict(
            **core,
            observe_fleet=self.observe_fleet,
            **own,
            render_mode=self.render_mode,
            action_encoding=self.action_encoding,
        )

    # -- spaces ------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.action_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self._agent_set:
            hint = difflib.get_close_matches(str(agent), self.possible_agents, n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else ""
            raise KeyError(
                f"unknown agent {agent!r}: this fleet has uav_0..uav_{self.n_uavs - 1}{extra}"
            )
        return agent

    # -- episode -----------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        seed = check_seed(seed)
        # reset(seed=s) is reproducible and equals episode seed s of the batched core; each
        # later reset spawns the next from the root
        if seed is not None or self._seed_seq is None:
            self._seed_seq = np.random.SeedSequence(seed)
        root = self._seed_seq
        self.sim.reset([root if root.n_children_spawned == 0 else root.spawn(1)[0]])
        self.agents = list(self.possible_agents)
        self._started = True
        self.num_moves = 0
        if self.maintained:
            self._refresh()
            self._infos = self._make_infos(None, np.zeros(self.n_uavs, dtype=bool), 0.0, 0)
        else:
            zeros = np.zeros(self.n_uavs)
            self._infos = self._v0_infos(
                self.sim.health[0], zeros, zeros, zeros, np.full(self.n_uavs, -1), 0.0
            )
        return dict(zip(self.possible_agents, self._observations(), strict=True)), self._infos

    def _observations(self) -> np.ndarray:
        """(N, obs_dim) float32, agent order (v1: from what :meth:`_refresh` read)."""
        s = self.sim
        if self.maintained:
            return maintained_agent_observations(s, self.observe_fleet, self._features)[0]
        hover, cruise = s.upcoming_legs()
        max_distance = s.mission_params.max_distance
        return agent_observations(s.health, hover, cruise, max_distance, self.observe_fleet)[0]

    def state(self) -> np.ndarray:
        if not self._started:
            raise RuntimeError("state() called before reset()")
        s = self.sim
        if self.maintained:
            return maintained_state(s, self._features)[0]
        return fleet_state(s.health, *s.upcoming_legs(), s.mission_params.max_distance)[0]

    def _refresh(self) -> None:
        """Read the availability of the fleet once per step (obs, state, infos use it)."""
        f = self._features = availability_features(self.sim)
        self._up, self._lost, self._down_for = f.up[0], f.lost[0], f.down_for[0]
        self._occupancy = int(f.hangar_occupancy[0])
        self._queued = int(f.queued_repairs[0])

    def _v0_infos(
        self, health, share, hover, cruise, failed, distance
    ) -> dict[str, dict[str, Any]]:
        # Python numbers as float()/int() give them, and each agent's own copy of its healths.
        distance = float(distance)
        return {
            a: {
                "health": h,
                "share": sh,
                "hover_distance": hv,
                "cruise_distance": cr,
                "failed_component": fc,
                "mission_distance": distance,
            }
            for a, h, sh, hv, cr, fc in zip(
                self.possible_agents,
                [row.copy() for row in health],
                share.tolist(),  # (float64 arrays: the core's, and the allocation)
                hover.tolist(),
                cruise.tolist(),
                failed.tolist(),
                strict=True,
            )
        }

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
            w[i], m = agent_action(a, actions[a], 2)
            error = pair_error(a, w[i], m, encoding)
            if error is not None:
                raise ValueError(error)
            req[i] = m > 0.5
        if encoding == "weight":
            return np.array(w), np.array(req)
        # exp(clip(l) - L) per UAV: the core's normalisation over the UAVs that fly makes it the
        # softmax over them (down UAVs' entries, here exp(-L) or their ignored logit, drop out)
        return logits_to_weights(np.array(w)), np.array(req)

    def _v0_allocation(self, actions: Mapping[str, Any]) -> np.ndarray:
        """v0: every agent's share action (one number), as the allocation of the mission."""
        if actions.keys() != self._agent_set:
            keys = set(actions)
            unknown = sorted(map(str, keys - self._agent_set))
            missing = sorted(self._agent_set - keys, key=self.possible_agents.index)
            parts = []
            if unknown:
                parts.append(f"unknown agent(s) {unknown}")
            if missing:
                parts.append(f"missing action(s) for {missing}")
            raise ValueError("step(): " + " and ".join(parts) + "; every live agent must act")
        w = np.empty(self.n_uavs)
        for i, a in enumerate(self.possible_agents):
            v = actions[a]
            if type(v) is np.ndarray and v.size == 1 and v.dtype in _FLOATS:
                w[i] = v.item()  # what agent_action returns (exactly), without the call
            else:
                w[i] = agent_action(a, v, 1)[0]
        names = self.possible_agents
        if self.action_encoding != "weight":
            w = actions_to_weights(w, self.action_encoding, names)
        return weights_to_allocation(w, names)

    def _steppable(self, actions: Any) -> bool:
        """Check a call of ``step(actions)``; False for the empty step of an episode that has
        ended (SuperSuit and the AEC conversion step a finished env with no actions)."""
        if not self._started:
            raise RuntimeError("step() called before reset()")
        if type(actions) is not dict and not isinstance(actions, Mapping):
            raise TypeError(
                f"step() takes a dict {{agent: action}}, got {type(actions).__name__}: "
                f"{actions!r:.80}"
            )
        if not self.agents:
            if actions:
                raise ValueError(
                    "step(): the episode has ended (all agents are done); call reset() first"
                )
            return False
        return True

    def step(self, actions: dict[str, Any]):
        if not self._steppable(actions):
            return {}, {}, {}, {}, {}
        if not self.maintained:
            return self._v0_step(actions)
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

    def _v0_step(self, actions: Mapping[str, Any]):
        """v0's step: every agent acts, and the first failure ends the episode for all."""
        alloc = self._v0_allocation(actions)
        out = self.sim.step(alloc[None, :])
        self.num_moves += 1
        failed, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        reward = float(out.reward[0])
        obs = dict(zip(self.possible_agents, self._observations(), strict=True))
        self._infos = self._v0_infos(
            self.sim.health[0], alloc, out.hover[0], out.cruise[0], out.failed_component[0],
            out.distance[0],
        )  # fmt: skip
        agents = self.possible_agents
        if failed or truncated:
            self.agents = []
        return (
            obs,
            dict.fromkeys(agents, reward),
            dict.fromkeys(agents, failed),
            dict.fromkeys(agents, truncated),
            self._infos,
        )

    # -- rendering ---------------------------------------------------------------------------
    def render(self, mode: str | None = None):
        """Render in ``render_mode``; RLlib passes the mode positionally, which is accepted."""
        mode = check_render_mode(mode) if mode is not None else self.render_mode
        if mode is None:
            gymnasium.logger.warn("render() called without a render_mode; nothing to render")
            return None
        if not self._started:
            raise RuntimeError("render() called before reset()")
        frame = self._frame(mode)
        if mode == "human":
            print(frame, end="")
            return None
        return frame

    def _frame(self, mode: str) -> Any:
        """The frame of ``mode``: an RGB array for ``"rgb_array"``, else the text."""
        if self.maintained:
            # a UAV out of env.agents (agent_death="remove") has no info: it flew no share
            shares = [self._infos.get(a, {}).get("share", 0.0) for a in self.possible_agents]
            return maintained_frame(
                self.sim, 0, self.num_moves, self._down_for.tolist(), shares, mode
            )
        health = self.sim.health[0]
        title = f"mission {self.num_moves}: next D={self.sim.mission_distance[0]:.1f}"
        if mode == "rgb_array":
            return rgb_array(health, self.component_names, title)
        return ansi_table(health, self.component_names, title)

    def close(self) -> None:
        pass
