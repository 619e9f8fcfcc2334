"""A slow, per-minute reference implementation of the degradation model (tests only).

It integrates wear minute by minute, as the paper's public simulator does, with the paper's rules:
wear per minute ``wear_scale * u * f``-integrated over the minute with ``u`` drawn fresh each
minute, the regime (pre-onset growth or severity) decided from the health at the start of each
minute. A fractional last minute of length ``d`` wears ``d`` of a minute and grows the factor by
``g**d`` (the authors' public code grows it by a full step, a bug not reproduced). It loops over
minutes in Python but is vectorised over samples, so 10,000 samples stay affordable.
"""

from __future__ import annotations

import numpy as np

from uav_fleet_env.core import DegradationParams, growth_integral


def wear_ranges(params: DegradationParams, is_bearing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.where(is_bearing, params.bearing_wear_range[0], params.coil_wear_range[0])
    hi = np.where(is_bearing, params.bearing_wear_range[1], params.coil_wear_range[1])
    return lo, hi


def fly_minutes(
    health: np.ndarray,
    factor: np.ndarray,
    threshold: np.ndarray,
    severity: np.ndarray,
    distance: np.ndarray,
    u_lo: np.ndarray,
    u_hi: np.ndarray,
    params: DegradationParams,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly each component ``distance`` units, minute by minute.

    Returns (health, factor, crossing) where ``crossing`` is the distance into this flight at
    which health went below 0 (linear within the minute), ``inf`` where it did not.
    """
    health, factor = health.copy(), factor.copy()
    crossing = np.full(health.shape, np.inf)
    log_pre, log_sev = np.log(params.pre_onset_growth), np.log(severity)
    n_minutes = int(np.ceil(distance.max())) if distance.size else 0
    for minute in range(n_minutes):
        step = np.clip(distance - minute, 0.0, 1.0)
        log_g = np.where(health > threshold, log_pre, log_sev)
        u = rng.uniform(u_lo, u_hi, size=health.shape)
        wear = params.wear_scale * u * factor * growth_integral(step, log_g)
        new = health - wear
        hit = (new < 0) & (health >= 0)
        frac = np.divide(health, wear, out=np.zeros_like(wear), where=wear > 0)
        crossing = np.where(hit, minute + frac * step, crossing)
        health = new
        factor = factor * np.exp(step * log_g)
    return health, factor, crossing
