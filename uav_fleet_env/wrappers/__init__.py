"""Wrappers that make the fleet envs work in other libraries' vector envs and trainers.

- :func:`black_death_v0`: correct agent-death wrapper (agents that finish early become placeholder
  slots until the team ends), for fixed-width vector envs.
- :func:`make_vec_env` / :func:`pettingzoo_env_to_vec_env`: SuperSuit's vector env with the checks
  it lacks (a changing agent set fails with :class:`AgentSetError`, which names the fix).
- :func:`make_sb3_vec_env` / ``SB3VecEnvAdapter``: an SB3 ``VecEnv`` that keeps the truncation
  signal (``TimeLimit.truncated``, ``terminal_observation``) and seeds through ``reset(seed=...)``
  (needs stable-baselines3, imported on first use).
- :func:`make_native_sb3_vec_env` / ``NativeSB3VecEnv``: the same SB3 slots without SuperSuit, B
  fleets stepped by one core call (:class:`uav_fleet_env.batched.UAVFleetAgentBatch`; SB3 imported
  on first use); ``env="uav_fleet_v1"``: of ``uav_fleet_v1`` fleets, ``agent_death="mask"``
  (:class:`uav_fleet_env.batched.MaintainedFleetAgentBatch`).

See ``docs/integrations.md`` for the recipe per library.
"""

from .black_death import BlackDeathWrapper, black_death_v0
from .sb3 import make_sb3_vec_env
from .sb3_native import make_native_sb3_vec_env
from .vector import (
    AgentSetError,
    FixedAgentSetGuard,
    VecEnvFixes,
    make_vec_env,
    pettingzoo_env_to_vec_env,
)

__all__ = [
    "AgentSetError",
    "BlackDeathWrapper",
    "FixedAgentSetGuard",
    "NativeSB3VecEnv",
    "SB3VecEnvAdapter",
    "VecEnvFixes",
    "black_death_v0",
    "make_native_sb3_vec_env",
    "make_sb3_vec_env",
    "make_vec_env",
    "pettingzoo_env_to_vec_env",
]


def __getattr__(name: str):
    if name == "SB3VecEnvAdapter":
        from .sb3 import SB3VecEnvAdapter

        return SB3VecEnvAdapter
    if name == "NativeSB3VecEnv":
        from .sb3_native import NativeSB3VecEnv

        return NativeSB3VecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
