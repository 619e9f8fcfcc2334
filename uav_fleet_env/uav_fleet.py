"""The ParallelEnv of ``uav_fleet_v0`` (its specification: :mod:`uav_fleet_env.uav_fleet_v0`) and
what the fleet envs share (:class:`FleetAgents`)."""

from __future__ import annotations

import copy
import difflib
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from .allocation import (
    actions_to_weights,
    check_action_encoding,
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
from .core.memory import check_fleet_memory
from .observation import agent_obs_dim, agent_observations, fleet_state, state_dim
from .render import ansi_table, rgb_array

_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))

AGENT_BYTES = 4096
"""Memory per agent beyond the simulator (measured: its spaces, dicts and info arrays)."""
OBS_ENTRY_BYTES = 20
"""Memory per entry of an agent's observation (measured: the float32 value and the float32 low,
high and bool bounds of its Box space, with the temporaries of building them)."""


def share_weight(agent: str, value: Any) -> np.ndarray:
    """One agent's action as a 0-d numeric array (see the module docstring for what counts)."""
    try:
        v = np.asarray(value)
    except (TypeError, ValueError):  # ragged nests, objects numpy cannot read
        raise ValueError(
            f"step(): action of {agent} is {value!r:.80}; expected one number: a scalar or a "
            "length-1 array"
        ) from None
    if v.dtype.kind == "O" and v.size == 1:
        # numpy holds a Python int beyond 64 bits as an object: still one number
        x = v.reshape(-1)[0]
        if isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool):
            try:
                v = np.asarray(float(x))
            except OverflowError:
                raise ValueError(
                    f"step(): action of {agent} is {value!r:.80}, beyond the float64 range"
                ) from None
    if v.dtype.kind not in "iuf":
        raise TypeError(
            f"step(): action of {agent} is {value!r:.80} (dtype {v.dtype}); expected a real "
            "number (an int or a float; not a bool, a string, a complex number or an object)"
        )
    if v.size != 1:
        raise ValueError(
            f"step(): action of {agent} has shape {v.shape}; expected one number: shape (1,), "
            "a scalar or any other shape of size 1"
        )
    return v.reshape(())


class FleetAgents(ParallelEnv):
    """What the fleet envs share: one agent per UAV (``uav_0 ...``), its spaces by name with a
    did-you-mean for an unknown one, and the episode seeds of ``reset``."""

    n_uavs: int
    agents: list[str]
    render_mode: str | None
    _agent_set: frozenset[str] | set[str]
    _seed_seq: np.random.SeedSequence | None
    _started: bool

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

    def _agents_of(
        self, observe_fleet: bool, render_mode: str | None, obs_dim: int,
        action_space: gymnasium.spaces.Box, state_entries: int, extra_bytes: int = 0,
    ) -> None:  # fmt: skip
        """The agents of the core ``self.sim``, their spaces (the same for every UAV) and the
        state's, after the memory check of the whole env."""
        self.observe_fleet = observe_fleet
        self.render_mode = check_render_mode(render_mode)
        self.n_uavs = n = self.sim.n_uavs
        c = self.sim.n_components
        why = f" with {n} agents observing {obs_dim} entries each"
        if observe_fleet:
            why += " (observe_fleet=True: every UAV's healths, so memory grows as n_uavs**2)"
        extra = n * (AGENT_BYTES + OBS_ENTRY_BYTES * obs_dim) + extra_bytes
        check_fleet_memory(n, c, extra=extra, why=why)
        self.component_names = self.sim.layout.names
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self.agents = []
        self._agent_set = frozenset(self.possible_agents)
        obs_space = gymnasium.spaces.Box(0.0, 1.0, (obs_dim,), np.float32)
        # one Box per agent, as PettingZoo's own envs hold them (none is shared by two agents)
        self.observation_spaces = {a: copy.deepcopy(obs_space) for a in self.possible_agents}
        self.action_spaces = {a: copy.deepcopy(action_space) for a in self.possible_agents}
        self.state_space = gymnasium.spaces.Box(0.0, 1.0, (state_entries,), np.float32)
        self._seed_seq = None
        self._started = False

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
        raise NotImplementedError

    def close(self) -> None:
        pass

    def _next_episode(self, seed: Any) -> np.random.SeedSequence:
        """The episode of ``reset(seed)``: ``reset(seed=s)`` is reproducible and equals episode
        seed ``s`` of the batched core; each later reset spawns the next from the root."""
        seed = check_seed(seed)
        if seed is not None or self._seed_seq is None:
            self._seed_seq = np.random.SeedSequence(seed)
        return (
            self._seed_seq if self._seed_seq.n_children_spawned == 0 else self._seed_seq.spawn(1)[0]
        )


class UAVFleetParallelEnv(FleetAgents):
    """See the module docstring: it is the specification of this env."""

    metadata = {
        "name": "uav_fleet_v0",
        "render_modes": list(RENDER_MODES),
        "is_parallelizable": True,
        "render_fps": 4,
    }

    def batch_config(self) -> dict[str, Any]:
        """The keyword arguments of this env's configuration, as the batched core takes them
        (``UAVFleetAgentBatch.from_parallel_env``)."""
        return dict(
            **simulator_arguments(self.sim),
            observe_fleet=self.observe_fleet,
            render_mode=self.render_mode,
            action_encoding=self.action_encoding,
        )

    def __init__(
        self,
        n_uavs: int = 4,
        *,
        observe_fleet: bool = False,
        render_mode: str | None = None,
        action_encoding: str = "weight",
        **fleet: Any,
    ) -> None:
        """``fleet``: the arguments of :func:`~uav_fleet_env.checks.build_simulator`
        (``max_cycles``, ``max_distance``, ``n_hover_motors``, ``degradation``, ``mission``)."""
        self.action_encoding = check_action_encoding(action_encoding)
        self.sim = build_simulator(n_uavs, **fleet)
        self.max_cycles = self.sim.params.max_cycles
        n, c = self.sim.n_uavs, self.sim.n_components
        observe_fleet = check_bool("observe_fleet", observe_fleet)
        low, high = share_bounds(self.action_encoding)
        self._agents_of(
            observe_fleet, render_mode, agent_obs_dim(n, c, observe_fleet),
            gymnasium.spaces.Box(low, high, (1,), np.float32), state_dim(n, c),
        )  # fmt: skip
        self._infos: dict[str, dict[str, Any]] = {}

    # -- episode -----------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        self.sim.reset([self._next_episode(seed)])
        self.agents = list(self.possible_agents)
        self._started = True
        self.num_moves = 0
        zeros = np.zeros(self.n_uavs)
        self._infos = self._make_infos(
            self.sim.health[0], zeros, zeros, zeros, np.full(self.n_uavs, -1), 0.0
        )
        return self._observations(), self._infos

    def _observations(self) -> dict[str, np.ndarray]:
        s = self.sim
        hover, cruise = s.upcoming_legs()
        obs = agent_observations(
            s.health, hover, cruise, s.mission_params.max_distance, self.observe_fleet
        )[0]
        return dict(zip(self.possible_agents, obs, strict=True))

    def _make_infos(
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
                np.asarray(share, dtype=float).tolist(),
                np.asarray(hover, dtype=float).tolist(),
                np.asarray(cruise, dtype=float).tolist(),
                np.asarray(failed).tolist(),
                strict=True,
            )
        }

    def _weights(self, actions: Mapping[str, Any]) -> np.ndarray:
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
                w[i] = v.item()  # what share_weight returns, as a Python float (exactly)
            else:
                w[i] = share_weight(a, v)
        return w

    def step(self, actions: dict[str, Any]):
        if not self._steppable(actions):
            return {}, {}, {}, {}, {}
        if self.action_encoding == "weight":
            alloc = weights_to_allocation(self._weights(actions), self.possible_agents)
        else:
            names = self.possible_agents
            w = actions_to_weights(self._weights(actions), self.action_encoding, names)
            alloc = weights_to_allocation(w, names)
        out = self.sim.step(alloc[None, :])
        self.num_moves += 1
        failed, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        reward = float(out.reward[0])
        obs = self._observations()
        self._infos = self._make_infos(
            self.sim.health[0],
            alloc,
            out.hover[0],
            out.cruise[0],
            out.failed_component[0],
            out.distance[0],
        )
        agents = self.possible_agents
        rewards = dict.fromkeys(agents, reward)
        terms = dict.fromkeys(agents, failed)
        truncs = dict.fromkeys(agents, truncated)
        if failed or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, self._infos

    def state(self) -> np.ndarray:
        if not self._started:
            raise RuntimeError("state() called before reset()")
        s = self.sim
        return fleet_state(s.health, *s.upcoming_legs(), s.mission_params.max_distance)[0]

    def _frame(self, mode: str) -> Any:
        health = self.sim.health[0]
        title = f"mission {self.num_moves}: next D={self.sim.mission_distance[0]:.1f}"
        if mode == "rgb_array":
            return rgb_array(health, self.component_names, title)
        return ansi_table(health, self.component_names, title)
