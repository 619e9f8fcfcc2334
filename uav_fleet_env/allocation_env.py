"""The centralized single-agent view of the same fleet (Gymnasium), for SB3/CleanRL-style
trainers and for our allocator: one controller sees the fleet's state and outputs the allocation.

==========================  ====================================================================
Property                    Value
==========================  ====================================================================
ID                          ``uav_fleet/UAVFleetAllocation-v0``
Observation                 the PettingZoo env's ``state()``: ``Box(0, 1, (N C + 2,), float32)``
Action                      ``Box(0, 1, (N,), float32)``: share weights, normalised to the simplex
                            (all zero: equal split); NaN, inf, negative or mis-shaped: ValueError;
                            not real numbers (bool, str, complex, object): TypeError;
                            ``action_encoding="logit"``: ``Box(-5, 5, (N,), float32)``, share
                            logits, the allocation is their softmax (NaN, inf: ValueError)
Reward                      ``D`` if the mission completed, else 0 (distance units, unscaled)
Termination / truncation    as ``uav_fleet_v0``: failure / ``max_cycles`` missions
==========================  ====================================================================

Arguments are those of ``uav_fleet_v0.parallel_env`` except ``observe_fleet``, validated the same
way; ``action_encoding`` (``"weight"``, the default, or ``"logit"``) is v0's (its **Actions**
paragraph: with logits every action is an allocation of its own up to a common shift, clipped to
``[-5, 5]``). The action is an array-like of exactly ``N`` real numbers, of any integer or
floating dtype (float32 as in the action space, float64, int64, ...). The info holds the raw
healths ``(N, C)`` (negative once failed), the allocation, the hover/cruise flown, the
per-UAV failed component (or -1) and the mission distance, with the same keys at reset and step.

>>> import gymnasium as gym, uav_fleet_env
>>> env = gym.make("uav_fleet/UAVFleetAllocation-v0", n_uavs=3)
>>> obs, info = env.reset(seed=0)
>>> obs.shape, info["health"].shape
((32,), (3, 10))
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from .allocation import (
    actions_to_weights,
    check_action_encoding,
    real_weights,
    share_bounds,
    weights_to_allocation,
)
from .checks import RENDER_MODES, build_simulator, check_kwargs, check_render_mode, check_seed
from .observation import fleet_state, state_dim
from .render import ansi_table, rgb_array


class UAVFleetAllocationEnv(gymnasium.Env):
    """See the module docstring."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(
        self,
        n_uavs: int = 4,
        *,
        render_mode: str | None = None,
        action_encoding: str = "weight",
        **fleet: Any,
    ) -> None:
        """``fleet``: the arguments of :func:`~uav_fleet_env.checks.build_simulator`."""
        # gym.make passes its kwargs straight to the class: a misspelt one gets a did-you-mean
        check_kwargs((UAVFleetAllocationEnv.__init__, build_simulator), {"n_uavs": n_uavs, **fleet})
        self.action_encoding = check_action_encoding(action_encoding)
        self.sim = build_simulator(n_uavs, **fleet)
        self.max_cycles = self.sim.params.max_cycles
        self.render_mode = check_render_mode(render_mode)
        self.n_uavs = self.sim.n_uavs
        dim = state_dim(self.n_uavs, self.sim.n_components)
        self.observation_space = gymnasium.spaces.Box(0.0, 1.0, (dim,), np.float32)
        low, high = share_bounds(self.action_encoding)
        self.action_space = gymnasium.spaces.Box(low, high, (self.n_uavs,), np.float32)
        self._seed_seq: np.random.SeedSequence | None = None
        self._started = False
        self._done = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)
        super().reset(seed=seed)
        if seed is not None or self._seed_seq is None:
            self._seed_seq = np.random.SeedSequence(seed)
        ss = self._seed_seq
        episode = ss if ss.n_children_spawned == 0 else ss.spawn(1)[0]
        self.sim.reset([episode])
        self._started, self._done, self.num_moves = True, False, 0
        zeros = np.zeros(self.n_uavs)
        return self._obs(), self._info(zeros, zeros, zeros, np.full(self.n_uavs, -1), 0.0)

    def _obs(self) -> np.ndarray:
        s = self.sim
        return fleet_state(s.health, *s.upcoming_legs(), s.mission_params.max_distance)[0]

    def _info(self, share, hover, cruise, failed, distance) -> dict[str, Any]:
        return {
            "health": self.sim.health[0].copy(),
            "allocation": np.asarray(share, dtype=float),
            "hover_distance": np.asarray(hover, dtype=float),
            "cruise_distance": np.asarray(cruise, dtype=float),
            "failed_component": np.array(failed, dtype=np.int64),
            "mission_distance": float(distance),
        }

    def step(self, action):
        if not self._started:
            raise RuntimeError("step() called before reset()")
        if self._done:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        alloc = weights_to_allocation(
            actions_to_weights(self._weights(action), self.action_encoding)
        )
        out = self.sim.step(alloc[None])
        self.num_moves += 1
        terminated, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        self._done = terminated or truncated
        info = self._info(
            alloc, out.hover[0], out.cruise[0], out.failed_component[0], out.distance[0]
        )
        return self._obs(), float(out.reward[0]), terminated, truncated, info

    def _weights(self, action: Any) -> np.ndarray:
        return real_weights(action, (self.n_uavs,), "share weights")

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; nothing to render")
            return None
        names = self.sim.layout.names
        if self.render_mode == "rgb_array":
            return rgb_array(self.sim.health[0], names)
        text = ansi_table(self.sim.health[0], names)
        if self.render_mode == "human":
            print(text, end="")
            return None
        return text
