"""Health-only baselines: ``equal``, ``proportional`` and ``softmax_min``.

They read nothing but the observed healths (and the fleet size); the paper's Baselines 1 and 2.
"""

from __future__ import annotations

import numpy as np

from uav_fleet_env.observation import FleetObservation

from .policy import Policy, normalise_shares


def weakest_health(health: np.ndarray) -> np.ndarray:
    """(B, N) health of each UAV's weakest component: the UAV fails when it reaches 0."""
    return health.min(axis=2)


def equal_shares(batch: int, n_uavs: int) -> np.ndarray:
    """(B, N) exactly 1/N each."""
    return np.full((batch, n_uavs), 1.0 / n_uavs)


class EqualPolicy(Policy):
    """Every UAV flies 1/N of every mission (the paper's Baseline 1)."""

    name = "equal"

    def act(self, obs: FleetObservation) -> np.ndarray:
        return equal_shares(obs.batch_size, obs.n_uavs)


class ProportionalPolicy(Policy):
    """Share ∝ the weakest component's health; an equal split when the fleet's total is ~0.

    What the paper's text calls Baseline 2 (its code ran ``softmax_min`` instead).
    """

    name = "proportional"

    def act(self, obs: FleetObservation) -> np.ndarray:
        return normalise_shares(np.maximum(weakest_health(obs.health), 0.0))


class SoftmaxMinPolicy(Policy):
    """``softmax(min health / temperature)``: what the paper's public code actually ran.

    With healths in [0, 1] and temperature 1 it is nearly an equal split (docs/baselines.md).
    """

    name = "softmax_min"

    def __init__(self, temperature: float = 1.0) -> None:
        if not (np.isfinite(temperature) and temperature > 0):
            raise ValueError(f"temperature={temperature!r} must be a positive finite number")
        self.temperature = float(temperature)

    def act(self, obs: FleetObservation) -> np.ndarray:
        z = weakest_health(obs.health) / self.temperature
        e = np.exp(z - z.max(axis=1, keepdims=True))  # shifted: no overflow at small temperatures
        return e / e.sum(axis=1, keepdims=True)
