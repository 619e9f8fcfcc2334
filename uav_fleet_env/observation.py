"""Observation and state layouts, built in one place so no API computes an index by hand.

Healths are clipped to [0, 1] (a failed component reads 0; the raw, possibly negative, value is in
the info); mission distances are divided by ``max_distance`` so every entry lies in [0, 1].
"""

from __future__ import annotations

import numpy as np

MISSION_FEATURES = ("upcoming_hover_distance", "upcoming_cruise_distance")


def state_dim(n_uavs: int, n_components: int) -> int:
    return n_uavs * n_components + len(MISSION_FEATURES)


def agent_obs_dim(n_uavs: int, n_components: int, observe_fleet: bool) -> int:
    own = n_components + len(MISSION_FEATURES)
    return own + n_uavs * n_components if observe_fleet else own


def _mission(hover: np.ndarray, cruise: np.ndarray, max_distance: float) -> np.ndarray:
    return np.stack([hover, cruise], axis=-1) / max_distance


def fleet_state(
    health: np.ndarray, hover: np.ndarray, cruise: np.ndarray, max_distance: float
) -> np.ndarray:
    """(B, N*C + 2) float32: all healths UAV by UAV, then the upcoming hover and cruise."""
    b = health.shape[0]
    out = np.empty((b, health.shape[1] * health.shape[2] + 2), dtype=np.float32)
    np.clip(health.reshape(b, -1), 0.0, 1.0, out=out[:, :-2])
    out[:, -2:] = _mission(hover, cruise, max_distance)
    return out


def agent_observations(
    health: np.ndarray,
    hover: np.ndarray,
    cruise: np.ndarray,
    max_distance: float,
    observe_fleet: bool,
) -> np.ndarray:
    """(B, N, obs_dim) float32: each UAV's own healths, the upcoming mission, [all healths]."""
    b, n, c = health.shape
    out = np.empty((b, n, agent_obs_dim(n, c, observe_fleet)), dtype=np.float32)
    np.clip(health, 0.0, 1.0, out=out[:, :, :c])
    out[:, :, c : c + 2] = _mission(hover, cruise, max_distance)[:, None, :]
    if observe_fleet:
        out[:, :, c + 2 :] = out[:, :, :c].reshape(b, 1, n * c)
    return out
