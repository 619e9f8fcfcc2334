"""A correct agent-death ("black death") wrapper, so envs whose agents finish one by one run in
fixed-width vector envs (SuperSuit's ``pettingzoo_env_to_vec_env_v1``, SB3, CleanRL-style loops).

SuperSuit 3.11's ``black_death_v3`` tests ``(terminations & truncations).all()``: it never marks an
agent done (an agent is terminated *or* truncated, rarely both), so the vector env never resets
and keeps stepping the finished env with empty actions. This wrapper keeps one slot per possible
agent for the whole team episode, with the semantics a vector env expects of a slot:

==============================  ====================================================================
Event                           What the slot of agent ``a`` reports
==============================  ====================================================================
``a`` acts, team goes on        the env's obs, reward, flags and info
``a`` finishes, others go on    ``terminated``/``truncated`` as the env says, the env's reward; obs
                                is the placeholder (the next "episode" of the slot starts) and the
                                real final obs is in ``info["terminal_observation"]``
``a`` is dead, others go on     placeholder obs (zeros clipped into the space), reward 0, not done,
                                ``info["black_death"] = True``
``a`` joins (or comes back)     its first real obs, reward 0, not done, the env's info with
                                ``info["black_death"] = True``: the slot's step started from the
                                placeholder and its action was ignored (``uav_fleet_v1`` with
                                ``agent_death="remove"``: a repaired UAV rejoins)
the whole team ends             every slot is done: live agents with the env's final obs and flags,
                                dead ones ``terminated=True``; each info keeps a copy of the step's
                                info under ``"final_info"`` (SuperSuit merges the reset infos over
                                the step infos when it auto-resets), ``{"black_death": True}`` for
                                the dead ones
after the team end              ``agents == []``; ``step({})`` returns empty dicts without touching
                                the env (it is never stepped once more); actions raise ValueError
==============================  ====================================================================

Every info carries ``"black_death"`` (bool): mask those transitions out of a loss if the
placeholders should not be learned from. The team end is when the wrapped env's ``agents`` is
empty. Our ``uav_fleet_v0`` ends the whole team at once, so on it this wrapper only adds the info
keys; it matters where UAVs leave individually: ``uav_fleet_v1`` with ``agent_death="remove"``,
whose UAVs leave when they go down (truncated, or terminated when lost) and rejoin when back.

>>> from uav_fleet_env import uav_fleet_v0
>>> from uav_fleet_env.wrappers import black_death_v0
>>> env = black_death_v0(uav_fleet_v0.parallel_env(n_uavs=2))
>>> obs, infos = env.reset(seed=0)
>>> infos["uav_1"]["black_death"]
False
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

__all__ = ["BlackDeathWrapper", "black_death_v0"]


def placeholder_observation(space: gymnasium.Space, agent: str) -> np.ndarray:
    """The observation of a dead agent: zeros, clipped into the (Box) space, in its dtype."""
    if not isinstance(space, gymnasium.spaces.Box):
        raise TypeError(
            f"black_death_v0 needs Box observation spaces (agent {agent!r} has {space}); flatten "
            "other spaces first, e.g. supersuit.flatten_v0 or gymnasium.spaces.flatten"
        )
    return np.clip(np.zeros(space.shape), space.low, space.high).astype(space.dtype)


class BlackDeathWrapper(BaseParallelWrapper):
    """Keeps every possible agent in the outputs until the whole team ends (see module doc)."""

    def __init__(self, env: ParallelEnv):
        if not isinstance(env, ParallelEnv):
            raise TypeError(
                f"black_death_v0 wraps a PettingZoo ParallelEnv, got {type(env).__name__}; convert "
                "an AEC env with pettingzoo.utils.conversions.aec_to_parallel"
            )
        super().__init__(env)
        self._placeholders = {
            a: placeholder_observation(env.observation_space(a), a) for a in env.possible_agents
        }
        self.agents: list[str] = []
        self._live: set[str] = set()

    def _placeholder(self, agent: str) -> np.ndarray:
        return self._placeholders[agent].copy()

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self._live = set(self.env.agents)
        if not self._live:
            raise RuntimeError("the wrapped env has no live agent after reset()")
        self.agents = list(self.env.possible_agents)
        out_obs, out_infos = {}, {}
        for a in self.agents:
            if a in self._live:
                out_obs[a] = obs[a]
                out_infos[a] = {**infos.get(a, {}), "black_death": False}
            else:  # not (yet) in the episode: a placeholder slot
                out_obs[a] = self._placeholder(a)
                out_infos[a] = {"black_death": True}
        return out_obs, out_infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            if actions:
                raise ValueError("step(): the team episode has ended; call reset() first")
            return {}, {}, {}, {}, {}
        unknown = sorted(map(str, set(actions) - set(self.agents)))
        missing = sorted(self._live - set(actions))
        if unknown or missing:
            raise ValueError(
                f"step(): unknown agent(s) {unknown}, missing action(s) for live agent(s) "
                f"{missing}; dead agents' actions may be given (they are ignored)"
            )
        acting = self._live
        obs, rews, terms, truncs, infos = self.env.step({a: actions[a] for a in self.env.agents})
        still = set(self.env.agents)
        team_over = not still
        out: tuple[dict, dict, dict, dict, dict] = ({}, {}, {}, {}, {})
        for a in self.agents:
            if a in acting:
                if a not in terms or a not in truncs:
                    raise RuntimeError(
                        f"the wrapped env returned no termination/truncation for live agent {a!r}"
                    )
                term, trunc = bool(terms[a]), bool(truncs[a])
                if a not in still and not (term or trunc):
                    raise RuntimeError(
                        f"agent {a!r} left env.agents without being terminated or truncated"
                    )
                final = obs.get(a, self._placeholders[a])
                info = {**infos.get(a, {}), "black_death": False}
                if team_over:
                    info["final_info"] = dict(infos.get(a, {}))
                    step_obs = final
                elif term or trunc:
                    info["terminal_observation"] = final
                    step_obs = self._placeholder(a)
                else:
                    step_obs = final
                values = (step_obs, float(rews.get(a, 0.0)), term, trunc, info)
            elif a in still:  # joined (or came back) this step: it did not act in it
                info = {**infos.get(a, {}), "black_death": True}
                step_obs = obs.get(a, self._placeholders[a])
                values = (step_obs, 0.0, False, False, info)
            else:  # dead (or not yet joined): placeholder transition
                info = {"black_death": True}
                if team_over:
                    info["final_info"] = {"black_death": True}
                values = (self._placeholder(a), 0.0, team_over, False, info)
            for d, v in zip(out, values, strict=True):
                d[a] = v
        self._live = still
        if team_over:
            self.agents = []
        return out


def black_death_v0(env: ParallelEnv) -> BlackDeathWrapper:
    """Wrap a ParallelEnv so agents that finish early stay as placeholder slots (module doc)."""
    return BlackDeathWrapper(env)
