"""Stable-Baselines3 adapter for SuperSuit's vector envs (parameter sharing: one slot per agent).

SuperSuit's ``concat_vec_envs_v1(..., base_class="stable_baselines3")`` merges terminations and
truncations into ``dones`` and drops which one it was, so SB3 never bootstraps a truncated
episode (no ``info["TimeLimit.truncated"]``); its ``reset`` / ``seed`` path calls a ``seed()``
that gymnasium vector envs no longer have, so ``PPO(..., seed=s)`` fails. :class:`SB3VecEnvAdapter`
wraps the *gymnasium* flavour instead (``base_class="gymnasium"``, which
:func:`~uav_fleet_env.wrappers.make_vec_env` builds) and

- sets ``info["TimeLimit.truncated"] = truncated and not terminated`` on every done slot and
  checks that ``info["terminal_observation"]`` is there (SB3 bootstraps from it);
- seeds through ``reset(seed=...)``: ``VecEnv.seed(s)`` (called by ``PPO(seed=s)``) or
  ``reset(seed=s)`` makes the next reset call the vector env's ``reset(seed=s)``, which seeds env
  copy ``i`` with ``s + i``.

Stable-Baselines3 is imported on first use (``make_sb3_vec_env`` or ``SB3VecEnvAdapter``), so
this module imports without it. Usage::

    venv = VecMonitor(make_sb3_vec_env(uav_fleet_v0.parallel_env(n_uavs=4), num_vec_envs=2))
    PPO("MlpPolicy", venv, seed=0).learn(10_000)
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from .vector import make_vec_env

__all__ = ["make_sb3_vec_env"]  # and SB3VecEnvAdapter, built on first access


def __getattr__(name: str):
    if name == "SB3VecEnvAdapter":
        return _adapter_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@functools.cache
def _adapter_class() -> type:
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as e:
        raise ImportError("the SB3 adapter needs stable-baselines3: pip install -e '.[sb3]'") from e

    class SB3VecEnvAdapter(VecEnv):
        """An SB3 ``VecEnv`` over a gymnasium-style (5-tuple, list-of-infos) vector env."""

        def __init__(self, venv: Any):  # a gymnasium-style VectorEnv with step_async/wait
            if type(venv).__name__ == "SB3VecEnvWrapper":
                raise TypeError(
                    "got SuperSuit's SB3VecEnvWrapper, which drops the truncation signal; build "
                    "the vector env with base_class='gymnasium' (uav_fleet_env.wrappers."
                    "make_vec_env) and wrap that"
                )
            self.venv: Any = venv
            super().__init__(venv.num_envs, venv.observation_space, venv.action_space)

        # -- VecEnv API --------------------------------------------------------------------------
        def reset(self, seed: int | None = None, options: dict | None = None):
            if seed is not None:
                self.seed(seed)
            base_seed = self._seeds[0]
            opts = options if options is not None else (self._options[0] or None)
            obs, infos = self.venv.reset(seed=base_seed, options=opts)
            self.reset_infos: list[dict[str, Any]] = [dict(i) for i in infos]
            self._reset_seeds()
            self._reset_options()
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self.venv.step_async(actions)

        def step_wait(self):
            obs, rewards, terms, truncs, infos = self.venv.step_wait()
            terms = np.asarray(terms, dtype=bool)
            truncs = np.asarray(truncs, dtype=bool)
            dones = terms | truncs
            infos = [dict(i) for i in infos]
            for i in np.flatnonzero(dones):
                infos[i]["TimeLimit.truncated"] = bool(truncs[i] and not terms[i])
                if "terminal_observation" not in infos[i]:
                    raise RuntimeError(
                        f"slot {i} is done but its info has no 'terminal_observation'; build the "
                        "vector env with uav_fleet_env.wrappers.make_vec_env"
                    )
            return obs, np.asarray(rewards, dtype=np.float32), dones, infos

        def close(self) -> None:
            self.venv.close()

        def get_attr(self, attr_name: str, indices=None) -> list[Any]:
            n = len(list(self._get_indices(indices)))
            if attr_name == "render_mode":
                return [getattr(self.venv, "render_mode", None)] * n
            if hasattr(self.venv, attr_name):
                return [getattr(self.venv, attr_name)] * n
            raise AttributeError(f"the vector env has no attribute {attr_name!r}")

        def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
            raise NotImplementedError(
                "set_attr: the slots share PettingZoo envs; set it on the env"
            )

        def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
            raise NotImplementedError(
                "env_method: the slots share PettingZoo envs; call it on the env"
            )

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            return [False] * len(list(self._get_indices(indices)))

        def get_images(self) -> Sequence[np.ndarray | None]:
            return [self.venv.render()]

        def render(self, mode: str | None = None):
            return self.venv.render()

    SB3VecEnvAdapter.__module__ = __name__
    SB3VecEnvAdapter.__qualname__ = "SB3VecEnvAdapter"
    return SB3VecEnvAdapter


def make_sb3_vec_env(par_env: ParallelEnv, num_vec_envs: int = 1, num_cpus: int = 0):
    """:func:`~uav_fleet_env.wrappers.make_vec_env` as an SB3 ``VecEnv`` (see module doc)."""
    return _adapter_class()(make_vec_env(par_env, num_vec_envs, num_cpus))
