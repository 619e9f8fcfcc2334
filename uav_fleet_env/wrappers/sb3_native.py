"""Native batched Stable-Baselines3 ``VecEnv``: B fleets x N UAVs as ``N * B`` slots of one
shared policy, stepping the core once per step (no SuperSuit, no per-copy ParallelEnv).

:func:`make_native_sb3_vec_env` is a drop-in for the SuperSuit route
``make_sb3_vec_env(uav_fleet_v0.parallel_env(...), num_vec_envs=B)``: the same slots (slot ``k`` =
agent ``uav_{k % N}`` of fleet ``k // N``), observations, rewards, ``dones`` with
``info["TimeLimit.truncated"]`` and ``info["terminal_observation"]``, and seeding (``seed(s)`` or
``PPO(seed=s)``, then ``reset()``: fleet ``j`` plays the ParallelEnv episode after
``reset(seed=s + j)``, as the SuperSuit route seeds copy ``j``). The whole specification, and the
one difference in the infos of a done slot, is that of
:class:`~uav_fleet_env.batched.UAVFleetAgentBatch`, which does the work without SB3; the
:class:`NativeSB3VecEnv` class here only adapts its 5-tuple to SB3's 4-tuple. Wrapped envs
(SuperSuit's ``agent_indicator_v0``, ...) are not supported: the native path rebuilds the fleets
from the bare env's configuration.

``env="uav_fleet_v1"`` makes the same ``VecEnv`` of ``uav_fleet_v1`` fleets, the drop-in for
``make_sb3_vec_env(uav_fleet_v1.parallel_env(..., agent_death="mask"), num_vec_envs=B)``: every
UAV a slot that acts every step (a down UAV's action ignored), the per-agent observations, the
team reward, all slots of a fleet done together, each fleet restarting at the end of its own
episode (:class:`~uav_fleet_env.batched.MaintainedFleetAgentBatch`). A bare
``uav_fleet_v1.parallel_env(...)`` (``agent_death="mask"``) as ``par_env`` is copied too.

Stable-Baselines3 is imported on first use, so this module imports without it. Usage::

    venv = VecMonitor(make_native_sb3_vec_env(num_envs=32, n_uavs=4))
    venv = VecMonitor(make_native_sb3_vec_env(uav_fleet_v0.parallel_env(n_uavs=4), 32))  # same
    PPO("MlpPolicy", venv, seed=0).learn(10_000)
    v1 = make_native_sb3_vec_env(num_envs=32, n_uavs=4, env="uav_fleet_v1", scenario="attrition")

>>> import pytest
>>> _ = pytest.importorskip("stable_baselines3")
>>> import numpy as np
>>> from uav_fleet_env.wrappers import make_native_sb3_vec_env
>>> venv = make_native_sb3_vec_env(num_envs=2, n_uavs=3, max_cycles=2)
>>> venv.seed(0)
[0, 1, 2, 3, 4, 5]
>>> obs = venv.reset()  # fleet j: uav_fleet_v0.parallel_env(n_uavs=3).reset(seed=0 + j)
>>> for _ in range(2):
...     obs, rewards, dones, infos = venv.step(np.ones((6, 1), np.float32))
>>> obs.shape, dones.all(), infos[5]["TimeLimit.truncated"]
((6, 12), np.True_, True)
>>> v1 = make_native_sb3_vec_env(num_envs=2, n_uavs=3, env="uav_fleet_v1", max_cycles=2)
>>> obs = v1.reset()  # fleet j: uav_fleet_v1.parallel_env(n_uavs=3).reset(seed=... + j)
>>> obs.shape, v1.action_space.shape
((6, 17), (2,))
"""

from __future__ import annotations

import difflib
import functools
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import uav_fleet_v0, uav_fleet_v1
from ..batched import FleetAgentBatch, MaintainedFleetAgentBatch, UAVFleetAgentBatch
from ..batched.fleets import check_num_envs
from ..checks import check_kwargs

__all__ = ["NATIVE_ENVS", "make_native_sb3_vec_env"]  # and NativeSB3VecEnv, built on first access

NATIVE_ENVS: dict[str, tuple[Any, Any]] = {
    "uav_fleet_v0": (UAVFleetAgentBatch, uav_fleet_v0),
    "uav_fleet_v1": (MaintainedFleetAgentBatch, uav_fleet_v1),
}
"""The envs of ``make_native_sb3_vec_env(env=...)``: (agent batch, the face of the task whose
ParallelEnv it batches: its ``ARGUMENTS`` and ``NOT_ARGUMENTS`` define what it takes)."""


def __getattr__(name: str):
    if name == "NativeSB3VecEnv":
        return _native_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@functools.cache
def _native_class() -> type:
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as e:
        raise ImportError(
            "the native SB3 vec env needs stable-baselines3: pip install -e '.[sb3]' "
            "(uav_fleet_env.batched.UAVFleetAgentBatch is the same batch without it)"
        ) from e

    class NativeSB3VecEnv(VecEnv):
        """An SB3 ``VecEnv`` over an agent batch (:class:`~uav_fleet_env.batched.UAVFleetAgentBatch`
        or :class:`~uav_fleet_env.batched.MaintainedFleetAgentBatch`)."""

        def __init__(self, batch: FleetAgentBatch):
            if not isinstance(batch, FleetAgentBatch):
                raise TypeError(
                    "expected a UAVFleetAgentBatch or a MaintainedFleetAgentBatch, got "
                    f"{type(batch).__name__}"
                )
            self.batch = batch
            super().__init__(batch.num_envs, batch.observation_space, batch.action_space)
            self._actions: np.ndarray | None = None

        # -- VecEnv API ----------------------------------------------------------------------
        def reset(self, seed: int | None = None, options: dict | None = None):
            if seed is not None:
                self.seed(seed)
            # SB3 spreads seed(s) as s + slot; fleet j takes s + j, as the SuperSuit route does.
            base = self._seeds[0]
            obs, _ = self.batch.reset(seed=base)
            self.reset_infos = self.batch.reset_infos
            self._reset_seeds()
            self._reset_options()  # the envs define no reset options
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self):
            if self._actions is None:
                raise RuntimeError("step_wait() called without step_async(actions)")
            actions, self._actions = self._actions, None
            obs, rewards, terms, truncs, infos = self.batch.step(actions)
            self.reset_infos = self.batch.reset_infos
            return obs, rewards.astype(np.float32), terms | truncs, infos

        def close(self) -> None:
            self.batch.close()

        def get_attr(self, attr_name: str, indices=None) -> list[Any]:
            n = len(list(self._get_indices(indices)))
            if hasattr(self.batch, attr_name):
                return [getattr(self.batch, attr_name)] * n
            raise AttributeError(f"the fleet batch has no attribute {attr_name!r}")

        def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
            raise NotImplementedError(
                "set_attr: the slots share one batch of fleets; configure it when building it"
            )

        def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
            raise NotImplementedError(
                "env_method: the slots share one batch of fleets; call it on venv.batch"
            )

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            return [False] * len(list(self._get_indices(indices)))

        def get_images(self) -> Sequence[np.ndarray | None]:
            """One image per fleet (all slots of a fleet show the same fleet)."""
            if self.batch.render_mode != "rgb_array":
                return [None] * self.batch.num_fleets
            return self.batch.render() or []

        def render(self, mode: str | None = None):
            if self.batch.render_mode == "rgb_array":
                return super().render(mode)  # tiles get_images()
            frames = self.batch.render()
            return "".join(frames) if frames else None

    NativeSB3VecEnv.__module__ = __name__
    NativeSB3VecEnv.__qualname__ = "NativeSB3VecEnv"
    return NativeSB3VecEnv


def _env_name(env: Any) -> str:
    """``env`` (a name of :data:`NATIVE_ENVS`, or the module ``uav_fleet_v0`` / ``uav_fleet_v1``)
    as its name."""
    name = getattr(env, "__name__", env) if not isinstance(env, str) else env
    if isinstance(name, str):
        name = name.rpartition(".")[2]
        if name in NATIVE_ENVS:
            return name
    hint = difflib.get_close_matches(str(name), list(NATIVE_ENVS), n=1)
    extra = f"; did you mean {hint[0]!r}?" if hint else ""
    raise ValueError(f"env={env!r:.80} is not one of {sorted(NATIVE_ENVS)}{extra}")


def make_native_sb3_vec_env(
    par_env: Any = None,
    num_vec_envs: int | None = None,
    *,
    num_envs: int | None = None,
    env: Any = None,
    **env_kwargs: Any,
):
    """``num_envs`` fleets (``num_vec_envs``, as in ``make_sb3_vec_env``, is the same) of
    ``env`` (``"uav_fleet_v0"``, the default, or ``"uav_fleet_v1"``; the modules are accepted
    too) as one SB3 ``VecEnv`` with ``num_envs * n_uavs`` slots (see module doc).

    The fleets are configured by ``env_kwargs`` (those of ``env``'s ``parallel_env``; unknown
    ones are a ``TypeError`` with a did-you-mean hint), or copied from ``par_env``, a bare
    ``uav_fleet_v0.parallel_env(...)`` or ``uav_fleet_v1.parallel_env(...)`` (whose version
    ``env``, if given, must name).
    """
    if num_vec_envs is not None and num_envs is not None:
        raise TypeError("give num_envs or num_vec_envs (the same thing: the number of fleets)")
    if num_vec_envs is not None:
        fleets = check_num_envs(num_vec_envs, "num_vec_envs")
    else:
        fleets = check_num_envs(1 if num_envs is None else num_envs, "num_envs")
    name = None if env is None else _env_name(env)
    if par_env is None:
        batch_cls, face = NATIVE_ENVS[name or "uav_fleet_v0"]
        check_kwargs(face.ARGUMENTS, env_kwargs, without=face.NOT_ARGUMENTS)
        batch: FleetAgentBatch = batch_cls(fleets, **env_kwargs)
    else:
        if isinstance(par_env, int | np.integer) and not isinstance(par_env, bool):
            raise TypeError(
                f"the first argument is a ParallelEnv to copy; for {par_env} fleets pass "
                f"num_envs={par_env}"
            )
        if env_kwargs:
            raise TypeError(
                f"got both a ParallelEnv and env keyword arguments {sorted(env_kwargs)}; the "
                "fleets copy the env's configuration, so configure the env instead"
            )
        # the bare env (its class has batch_config) names its task; a wrapper is refused below
        bare = getattr(type(par_env), "batch_config", None) is not None
        version = par_env.metadata.get("name") if bare else None
        if name is not None and version in NATIVE_ENVS and version != name:
            raise ValueError(f"env={name!r} but the ParallelEnv given is {version}'s")
        batch_cls = NATIVE_ENVS[version if version in NATIVE_ENVS else name or "uav_fleet_v0"][0]
        batch = batch_cls.from_parallel_env(par_env, fleets)
    return _native_class()(batch)
