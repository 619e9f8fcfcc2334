"""Preallocated ring replay buffer (numpy storage, its own ``np.random.Generator``).

Terminations and truncations are stored apart: a SAC target bootstraps through a truncation (the
episode was cut by a time limit; the state still has a future) but not through a termination (a
UAV failed; nothing follows). ``next_obs`` must be the true next observation of the transition,
i.e. the final observation of an episode, not the first observation after a reset.

A transition may span several missions (``missions``, 1 unless said): a ``uav_fleet_v1`` fleet
with every UAV down decides nothing until one is back, so its transition runs from one decision
to the next and a target discounts it by ``gamma ** missions``.

Sampling returns ``torch`` tensors that share memory with freshly gathered numpy arrays
(``torch.from_numpy``, no second copy).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

_FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "truncated", "missions")


@dataclass(frozen=True)
class Batch:
    """A sampled minibatch; shapes ``(B, obs_dim)``, ``(B, K)``, ``(B,)`` (float32 throughout)."""

    obs: Tensor
    action: Tensor
    reward: Tensor
    next_obs: Tensor
    terminated: Tensor
    truncated: Tensor
    missions: Tensor


def check_buffer_memory(capacity: int, obs_dim: int, act_dim: int) -> None:
    """Refuse a replay buffer larger than the machine's memory before anything is allocated:
    its arrays are zero pages until written, so it would otherwise fail (or swap) mid-run, or
    succeed or fail by the machine's overcommit setting."""
    need = capacity * (2 * obs_dim + act_dim + 4) * 4  # float32 obs, next_obs, action, 4 scalars
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not on this platform: nothing to compare
        return
    if need > have:
        raise ValueError(
            f"buffer_size={capacity} needs {need / 2**30:.1f} GiB of replay memory for "
            f"{obs_dim} features and {act_dim} actions, more than this machine's "
            f"{have / 2**30:.1f} GiB; lower buffer_size"
        )


class ReplayBuffer:
    """Fixed-capacity FIFO buffer of transitions; the oldest are overwritten when full.

    Args:
        capacity: number of transitions kept.
        obs_dim: observation features, or the observation's shape (the set allocator's
            ``(N, F)`` rows per UAV).
        act_dim: action entries (K).
        rng: the buffer's own generator (sampling indices), e.g. from ``SeedSequence.spawn``.
    """

    def __init__(
        self, capacity: int, obs_dim: int | tuple[int, ...], act_dim: int, rng: np.random.Generator
    ):
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        self.rng = rng
        f32 = np.float32
        shape = (obs_dim,) if isinstance(obs_dim, int | np.integer) else tuple(obs_dim)
        check_buffer_memory(capacity, math.prod(shape), act_dim)
        self.obs = np.zeros((capacity, *shape), f32)
        self.action = np.zeros((capacity, act_dim), f32)
        self.reward = np.zeros(capacity, f32)
        self.next_obs = np.zeros((capacity, *shape), f32)
        self.terminated = np.zeros(capacity, f32)  # float: used directly as a mask
        self.truncated = np.zeros(capacity, f32)
        self.missions = np.ones(capacity, f32)
        self.pos = 0  # next write index
        self.size = 0  # valid transitions

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray | float,
        next_obs: np.ndarray,
        terminated: np.ndarray | bool,
        truncated: np.ndarray | bool,
        missions: np.ndarray | int | None = None,
    ) -> None:
        """Store one transition (obs ``(obs_dim,)``) or a batch of ``n`` (obs ``(n, obs_dim)``);
        ``missions`` (>= 1 each, None: 1) are the missions each spans.

        Raises:
            ValueError: on shapes that do not match the buffer, or non-finite values.
        """
        # atleast_2d turns one transition into a batch of one; scalars become shape (1,).
        columns = {
            "obs": self._batch(obs, self.obs),
            "action": np.atleast_2d(np.asarray(action, np.float32)),
            "reward": np.asarray(reward, np.float32).reshape(-1),
            "next_obs": self._batch(next_obs, self.next_obs),
            "terminated": np.asarray(terminated, np.float32).reshape(-1),
            "truncated": np.asarray(truncated, np.float32).reshape(-1),
        }
        n = columns["obs"].shape[0]
        columns["missions"] = (
            np.ones(n, np.float32) if missions is None
            else np.asarray(missions, np.float32).reshape(-1)
        )  # fmt: skip
        for name, value in columns.items():
            expected = (n, *getattr(self, name).shape[1:])
            if value.shape != expected:
                raise ValueError(f"replay add: {name} has shape {value.shape}, expected {expected}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"replay add: {name} contains NaN or inf")
        if (columns["missions"] < 1).any():
            raise ValueError(f"replay add: missions must be >= 1, got {columns['missions'].min()}")
        if n > self.capacity:  # only the newest `capacity` transitions survive anyway
            columns = {k: v[-self.capacity :] for k, v in columns.items()}
            n = self.capacity
        idx = (self.pos + np.arange(n)) % self.capacity
        for name, value in columns.items():
            getattr(self, name)[idx] = value
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    @staticmethod
    def _batch(value: np.ndarray, storage: np.ndarray) -> np.ndarray:
        out = np.asarray(value, np.float32)
        return out[None] if out.ndim == storage.ndim - 1 else out

    def sample(self, batch_size: int) -> Batch:
        """Uniformly sample ``batch_size`` transitions (with replacement)."""
        if self.size == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        return Batch(*(torch.from_numpy(getattr(self, name)[idx]) for name in _FIELDS))

    def state_dict(self) -> dict:
        """Contents and generator state; only tensors, ints and strings (``weights_only`` safe)."""
        return {
            "capacity": self.capacity,
            "pos": self.pos,
            "size": self.size,
            "rng": self.rng.bit_generator.state,
            **{name: torch.from_numpy(getattr(self, name)[: self.size].copy()) for name in _FIELDS},
        }

    def load_state_dict(self, state: dict) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(
                f"replay capacity mismatch: checkpoint {state['capacity']}, buffer {self.capacity}"
            )
        missing = [name for name in _FIELDS if name not in state]
        if missing:
            raise ValueError(
                f"replay buffer state has no {missing} (written by an older version, before "
                "transitions carried the missions they span): it cannot be resumed"
            )
        size = state["size"]
        for name in _FIELDS:
            getattr(self, name)[:size] = state[name].numpy()
        self.pos, self.size = state["pos"], size
        self.rng.bit_generator.state = state["rng"]

    def rng_state_dict(self) -> dict:
        """Only the generator state (for checkpoints saved without the buffer contents)."""
        return dict(self.rng.bit_generator.state)
