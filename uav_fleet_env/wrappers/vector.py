"""SuperSuit vector envs built with the checks SuperSuit leaves out.

``make_vec_env(par_env, num_vec_envs, num_cpus)`` is ``pettingzoo_env_to_vec_env_v1`` followed by
``concat_vec_envs_v1`` (one vector slot per agent per env copy; ``num_cpus >= 2``: SuperSuit's
multiprocess ``ProcConcatVec``), after these checks, each failing with what to do:

- a ParallelEnv (not AEC), with one observation space and one action space shared by all agents;
- a ``render_mode`` attribute on the unwrapped env (SuperSuit reads it unconditionally);
- not wrapped in SuperSuit 3.11's ``black_death_v3`` (it never marks an agent done, see
  :mod:`uav_fleet_env.wrappers.black_death`);
- a fixed agent set: without :func:`black_death_v0`, an agent that finishes while others go on
  raises :class:`AgentSetError` naming the fix (SuperSuit's own message points at an option that
  does not make it work).

The result is wrapped in :class:`VecEnvFixes`, which repairs three SuperSuit 3.11 quirks of the
multiprocess vector env: ``reset(seed=s)`` seeds worker ``i`` with ``s + i`` and its copies ``j``
with ``s + i + j``, so copies collide when there are more copies than workers (we seed copy ``k``
with ``s + k``, as in-process); its ``reset`` returns per-process lists of ``(index, info)`` pairs
instead of one info dict per slot; and ``terminations``/``truncations`` come back as ``uint8``
in-process but ``bool`` with processes (both are now ``bool``; infos are fresh dicts per slot).

At the team end SuperSuit auto-resets and merges the reset infos over the final step's infos; our
wrappers keep the final step's info under ``info["final_info"]`` (e.g. ``failed_component``).
"""

from __future__ import annotations

import gymnasium
import numpy as np
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

from .black_death import BlackDeathWrapper

__all__ = [
    "AgentSetError",
    "FixedAgentSetGuard",
    "VecEnvFixes",
    "make_vec_env",
    "pettingzoo_env_to_vec_env",
]

_FIX = (
    "wrap the env with uav_fleet_env.wrappers.black_death_v0(env) before building the vector env "
    "(not supersuit.black_death_v3, which never marks an agent done in SuperSuit 3.11)"
)


class AgentSetError(ValueError):
    """The env's agent set changed mid-episode, which a fixed-width vector env cannot represent."""


def _wrapper_chain(env):
    while env is not None:
        yield env
        env = getattr(env, "env", None) if isinstance(env, BaseParallelWrapper) else None


class FixedAgentSetGuard(BaseParallelWrapper):
    """Raises :class:`AgentSetError` as soon as the agent set changes before the team end."""

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        if list(self.env.agents) != list(self.env.possible_agents) or set(obs) != set(
            self.env.possible_agents
        ):
            absent = sorted(set(self.env.possible_agents) - set(self.env.agents) - set(obs))
            raise AgentSetError(
                f"after reset() agent(s) {absent or sorted(set(obs) ^ set(self.possible_agents))}"
                f" are not in the episode; a vector env needs all possible agents: {_FIX}"
            )
        return obs, infos

    def step(self, actions):
        before = set(self.env.agents)
        obs, rews, terms, truncs, infos = self.env.step(actions)
        after = set(self.env.agents)
        if after and after != before:
            gone, new = sorted(before - after), sorted(after - before)
            what = f"agent(s) {gone} finished" if gone else f"agent(s) {new} joined"
            raise AgentSetError(
                f"{what} while {len(after)} other(s) go on; SuperSuit's vector env needs every "
                f"agent present until the whole team ends: {_FIX}"
            )
        if not after:  # copies: the env's own info dicts stay untouched
            infos = {a: {**info, "final_info": dict(info)} for a, info in infos.items()}
        return obs, rews, terms, truncs, infos


def pettingzoo_env_to_vec_env(par_env: ParallelEnv) -> gymnasium.vector.VectorEnv:
    """SuperSuit's ``pettingzoo_env_to_vec_env_v1`` after the checks in the module docstring."""
    import supersuit

    if isinstance(par_env, AECEnv):
        raise TypeError(
            "got an AEC env: SuperSuit's vector env takes a ParallelEnv; use "
            "uav_fleet_v0.parallel_env(...) or pettingzoo.utils.conversions.aec_to_parallel(env)"
        )
    if not isinstance(par_env, ParallelEnv):
        raise TypeError(f"expected a PettingZoo ParallelEnv, got {type(par_env).__name__}")
    chain = list(_wrapper_chain(par_env))
    if any(type(e).__name__ == "black_death_par" for e in chain):
        raise ValueError(f"the env is wrapped in supersuit.black_death_v3: {_FIX}")
    agents = par_env.possible_agents
    first = agents[0]
    checks = (
        ("observation", par_env.observation_space, "pad_observations_v0"),
        ("action", par_env.action_space, "pad_action_space_v0"),
    )
    for kind, get, pad in checks:
        odd = [a for a in agents if get(a) != get(first)]
        if odd:
            raise ValueError(
                f"{kind} spaces differ between agents ({first} vs {odd[0]}); a vector env needs "
                f"one space: pad them with supersuit.{pad}(env)"
            )
    if not hasattr(par_env.unwrapped, "render_mode"):
        raise AttributeError(
            "the unwrapped env has no render_mode attribute, which SuperSuit reads; set "
            "env.render_mode = None (or a mode) in its constructor"
        )
    dies = any(isinstance(e, BlackDeathWrapper) for e in chain)
    return supersuit.pettingzoo_env_to_vec_env_v1(par_env if dies else FixedAgentSetGuard(par_env))


class VecEnvFixes(gymnasium.vector.VectorEnv):
    """Delegates to a SuperSuit vector env, with per-slot reset infos, bool flags, and copy ``k``
    seeded ``s + k`` by ``reset(seed=s)`` in-process and multiprocess alike."""

    def __init__(self, venv, slots_per_copy: int):
        self.venv = venv
        self.slots_per_copy = int(slots_per_copy)
        self.num_envs = venv.num_envs
        self.observation_space = venv.observation_space
        self.action_space = venv.action_space
        self.metadata = getattr(venv, "metadata", {})
        self.render_mode = getattr(venv, "render_mode", None)

    def reset(self, seed: int | None = None, options: dict | None = None):
        idx_starts = getattr(self.venv, "idx_starts", None)
        if idx_starts is not None and seed is not None:  # ProcConcatVec: seed per copy
            from supersuit.vector.multiproc_vec import numpy_deepcopy

            for start, pipe in zip(idx_starts, self.venv.pipes, strict=False):
                pipe.send(("reset", (int(seed) + start // self.slots_per_copy, options)))
            infos = self.venv._receive_info()
            obs = numpy_deepcopy(self.venv.observations_buffers)
        else:
            obs, infos = self.venv.reset(seed=seed, options=options)
        if idx_starts is not None and len(infos) != self.num_envs:  # ProcConcatVec
            per_slot: list[dict] = [{} for _ in range(self.num_envs)]
            for start, pairs in zip(idx_starts, infos, strict=False):
                for i, info in pairs:
                    per_slot[start + i] = info
            infos = per_slot
        return obs, [dict(i) for i in infos]

    def step_async(self, actions) -> None:
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rews, terms, truncs, infos = self.venv.step_wait()
        return (
            obs,
            np.asarray(rews, dtype=np.float32),
            np.asarray(terms, dtype=bool),
            np.asarray(truncs, dtype=bool),
            [dict(i) for i in infos],
        )

    def step(self, actions):
        self.step_async(actions)
        return self.step_wait()

    def render(self):
        return self.venv.render()

    def close(self, **kwargs) -> None:
        self.venv.close()

    def env_is_wrapped(self, wrapper_class) -> list[bool]:
        return self.venv.env_is_wrapped(wrapper_class)


def make_vec_env(par_env: ParallelEnv, num_vec_envs: int = 1, num_cpus: int = 0) -> VecEnvFixes:
    """``num_vec_envs`` copies of ``par_env`` as one gymnasium-style vector env with
    ``num_vec_envs * n_agents`` slots (``num_cpus >= 2``: that many worker processes).

    The copies are cloudpickled from ``par_env``; ``reset(seed=s)`` seeds copy ``i`` with
    ``s + i``; later resets continue each copy's own stream.
    """
    import supersuit

    if int(num_vec_envs) != num_vec_envs or num_vec_envs < 1:
        raise ValueError(f"num_vec_envs={num_vec_envs!r} must be an integer >= 1")
    if int(num_cpus) != num_cpus or num_cpus < 0:
        raise ValueError(f"num_cpus={num_cpus!r} must be an integer >= 0")
    venv = pettingzoo_env_to_vec_env(par_env)
    return VecEnvFixes(
        supersuit.concat_vec_envs_v1(venv, int(num_vec_envs), int(num_cpus), "gymnasium"),
        slots_per_copy=venv.num_envs,
    )
