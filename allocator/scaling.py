"""Observation and reward scaling, saved with the model.

The agent itself never rescales: ``SACAgent.act``, ``ReplayBuffer.add`` and ``SACAgent.update``
expect observations and rewards that are *already scaled*. The trainer chooses the scaling (e.g.
health in [0, 1] as is, mission distances divided by ``max_distance``, rewards divided by the
typical mission distance; the authors' public code scales neither), applies it with ``Scaling.obs``
/ ``Scaling.reward`` before every call, and stores it in ``SACAgent.scaling`` so that a checkpoint
carries it and a loaded agent can be fed raw observations through ``agent.scaling.obs(raw)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Scaling:
    """``scaled_obs = (obs - obs_shift) / obs_scale``; ``scaled_reward = reward * reward_scale``.

    Attributes:
        obs_shift: per-feature shift (length obs_dim) or ``None`` for 0.
        obs_scale: per-feature divisor (length obs_dim, all > 0) or ``None`` for 1.
        reward_scale: reward multiplier (> 0).
    """

    obs_shift: list[float] | None = None
    obs_scale: list[float] | None = None
    reward_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.obs_scale is not None and min(self.obs_scale) <= 0:
            raise ValueError(f"obs_scale entries must be > 0, got {self.obs_scale}")
        if not self.reward_scale > 0:
            raise ValueError(f"reward_scale must be > 0, got {self.reward_scale}")

    def obs(self, obs: np.ndarray) -> np.ndarray:
        """Scale raw observations of shape ``(..., obs_dim)`` (float32 out)."""
        out: np.ndarray = np.asarray(obs, np.float32)
        if self.obs_shift is not None:
            out = out - np.asarray(self.obs_shift, np.float32)
        if self.obs_scale is not None:
            out = out / np.asarray(self.obs_scale, np.float32)
        return out

    def reward(self, reward: np.ndarray | float) -> np.ndarray:
        """Scale raw rewards (any shape, float32 out)."""
        return np.asarray(reward, np.float32) * np.float32(self.reward_scale)

    def state_dict(self) -> dict:
        """Plain lists and floats (``torch.load(weights_only=True)`` safe)."""
        return {
            "obs_shift": None if self.obs_shift is None else [float(v) for v in self.obs_shift],
            "obs_scale": None if self.obs_scale is None else [float(v) for v in self.obs_scale],
            "reward_scale": float(self.reward_scale),
        }

    @classmethod
    def from_state_dict(cls, state: dict) -> Scaling:
        return cls(**state)
