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

It is a batch of one: the native vector env's single slot (``autoreset_mode="Disabled"``,
:mod:`uav_fleet_env.batched.allocation_vector`), so the single env and the vector env are one
code path, as ``uav_fleet/MaintainedFleetAllocation-v0``'s are.

>>> import gymnasium as gym, uav_fleet_env
>>> env = gym.make("uav_fleet/UAVFleetAllocation-v0", n_uavs=3)
>>> obs, info = env.reset(seed=0)
>>> obs.shape, info["health"].shape
((32,), (3, 10))
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium

from .batched.allocation_vector import UAVFleetAllocationVectorEnv
from .checks import RENDER_MODES, build_simulator, check_kwargs, check_render_mode, check_seed
from .render import ansi_table, rgb_array


class SlotEnv(gymnasium.Env):
    """A centralized single env that is the one slot of its native vector env
    (``autoreset_mode="Disabled"``): the single env and the vector env are one code path. A
    subclass names the vector env (``_vector``), the builder of its core (``_fleet_builder``,
    whose arguments the env takes as ``**fleet``), the info entries given as Python numbers
    (``_scalar_keys``) and renders."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}
    _vector: Callable[..., Any]
    _fleet_builder: Callable[..., Any]
    _scalar_keys: tuple[str, ...]

    def __init__(self, n_uavs: int = 4, **kwargs: Any) -> None:
        # gym.make passes its kwargs straight to the class: a misspelt one (n_uav=8) gets a
        # did-you-mean, not Python's bare "unexpected keyword argument".
        check_kwargs(
            (self._vector.__init__, self._fleet_builder),  # type: ignore[misc]
            {"n_uavs": n_uavs, **kwargs},
            without=("num_envs", "autoreset_mode"),
        )
        render_mode = kwargs.pop("render_mode", None)
        self._batch = batch = self._vector(1, n_uavs, autoreset_mode="Disabled", **kwargs)
        self.render_mode = check_render_mode(render_mode)
        self.sim, self.max_cycles, self.n_uavs = batch.sim, batch.max_cycles, batch.n_uavs
        self.action_encoding = batch.action_encoding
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
        """Slot 0's info, without the vector env's masks: the ``_scalar_keys`` as Python
        numbers, the others as the slot's arrays."""
        info = {k: v[0] for k, v in infos.items() if not k.startswith("_")}
        for key in self._scalar_keys:
            info[key] = info[key].item()
        self._info = info
        return info

    def close(self) -> None:
        self._batch.close()


class UAVFleetAllocationEnv(SlotEnv):
    """See the module docstring."""

    _vector = UAVFleetAllocationVectorEnv
    _fleet_builder = build_simulator
    _scalar_keys = ("mission_distance",)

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
