"""Fluid-model prognostics shared by ``wear_aware`` and the oracle: remaining distance,
capacity shares and the one-step lookahead.

Given per-component wear parameters (estimated by :mod:`baselines.wear_filter`, or the hidden
truth read by :mod:`baselines.oracle`), :func:`remaining_distance` follows the simulator's mean
wear path in closed form, :func:`uav_capacity` turns it into each UAV's hover and cruise
capacity, and :func:`capacity_shares` / :func:`lookahead_shares` allocate the upcoming mission
from those capacities.
"""

from __future__ import annotations

import functools

import numpy as np

from uav_fleet_env.core import (
    ComponentLayout,
    DegradationParams,
    inverse_growth_integral,
)
from uav_fleet_env.core.streams import draw_fleets

from .policy import normalise_shares


def remaining_distance(
    health: np.ndarray,
    factor: np.ndarray,
    threshold: np.ndarray,
    log_severity: np.ndarray,
    wear_mean: np.ndarray,
    log_pre_growth: float,
) -> np.ndarray:
    """Distance each component can still be driven before its health reaches 0, (..., N, C).

    Follows the simulator's mean wear path in closed form (:mod:`uav_fleet_env.core.dynamics`):
    wear ``wear_mean * factor * g**x`` per distance unit, ``g`` = pre-onset growth down to the
    onset ``threshold``, then ``severity`` down to 0. Inputs are broadcastable ``(..., N, C)``;
    ``wear_mean`` is health per distance unit at factor 1. Distance units.
    """
    pre = health > threshold
    rate = wear_mean * factor
    to_onset = inverse_growth_integral(np.maximum(health - threshold, 0.0) / rate, log_pre_growth)
    x1 = np.where(pre, to_onset, 0.0)
    rate_at_onset = rate * np.exp(log_pre_growth * x1)
    left = np.maximum(np.where(pre, threshold, health), 0.0)
    return x1 + inverse_growth_integral(left / rate_at_onset, log_severity)


def uav_capacity(remaining: np.ndarray, layout: ComponentLayout) -> tuple[np.ndarray, np.ndarray]:
    """(hover, cruise) distance each UAV can still fly, both (B, N), distance units.

    Hover distance drives all hover-motor components, cruise distance the pusher's: a UAV's
    hover (cruise) capacity is that of its weakest hover (pusher) component.
    """
    hover = layout.is_hover
    return remaining[..., hover].min(axis=-1), remaining[..., ~hover].min(axis=-1)


NEW_UAV_DRAWS = 20_000
"""New UAVs averaged for the expected capacity of a renewal (a fixed seed: the same number on
every run; its standard error is about 0.02 % of the mean)."""


@functools.lru_cache(maxsize=16)
def new_uav_capacity(
    layout: ComponentLayout, degradation: DegradationParams
) -> tuple[float, float]:
    """(hover, cruise) expected distance a new UAV flies before its first part fails, distance
    units: the mean over :data:`NEW_UAV_DRAWS` new UAVs (health 1, the published priors)."""
    rng = np.random.default_rng(20261224)
    fleet = draw_fleets([rng], NEW_UAV_DRAWS, layout, degradation)
    d = degradation
    bearing = layout.is_bearing
    wear_mean = d.wear_scale * np.where(bearing, d.bearing_wear_moments[0], d.coil_wear_moments[0])
    remaining = remaining_distance(
        np.ones_like(fleet["threshold"]),
        np.full_like(fleet["threshold"], d.initial_factor),
        fleet["threshold"],
        np.log(fleet["severity"]),
        wear_mean,
        float(np.log(d.pre_onset_growth)),
    )
    hover, cruise = uav_capacity(remaining, layout)
    return float(hover.mean()), float(cruise.mean())


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, +inf where den == 0 (a resource the mission does not use never binds)."""
    out = np.full(np.broadcast(num, den).shape, np.inf)
    with np.errstate(over="ignore"):  # a near-zero distance overflows to inf: never binds
        return np.divide(num, den, out=out, where=den > 0)


def capacity_shares(
    hover_cap: np.ndarray, cruise_cap: np.ndarray, hover: np.ndarray, cruise: np.ndarray
) -> np.ndarray:
    """Share ∝ how many copies of the upcoming mission each UAV could fly alone.

    ``min(hover_cap / hover, cruise_cap / cruise)``: at a fixed hover/cruise mix this equalises
    the UAVs' predicted failure times, the fluid optimum. (B, N) caps, (B,) mission distances.
    """
    x = np.minimum(_ratio(hover_cap, hover[:, None]), _ratio(cruise_cap, cruise[:, None]))
    x = np.where(np.isfinite(x), np.maximum(x, 0.0), 0.0)  # a zero-distance mission: equal
    return normalise_shares(x)


MIN_MIX_GAP = 1e-9
"""Below this difference between a mission's two (mix-normalised) distances the mission is
balanced and the lookahead has nothing to exploit."""


def lookahead_shares(
    hover_cap: np.ndarray,
    cruise_cap: np.ndarray,
    hover: np.ndarray,
    cruise: np.ndarray,
    mean_cruise_fraction: float,
) -> np.ndarray:
    """One-step policy improvement over failure-time equalisation, in the fluid model.

    After this mission, allocating the future at its mean mix in proportion to capacity flies
    ``V = sum_i min(hover_cap_i' / (1 - p), cruise_cap_i' / p)`` more distance (``p`` = mean
    cruise fraction, ``'`` = after this mission). ``V`` is concave and piecewise linear in the
    allocation: giving share to a UAV costs ``V`` the mission's use of the resource that binds
    that UAV. So a hover-heavy mission goes first to UAVs with spare hover capacity (their
    cruise binds; each unit of share costs only the mission's smaller, cruise, part) until they
    are balanced; the rest is split in proportion to the balanced capacity left. This routes
    the missions' varying mix to the UAVs that can absorb it. (B, N) caps, (B,) distances.
    """
    ph, pc = 1.0 - mean_cruise_fraction, mean_cruise_fraction
    rh, rc = np.maximum(hover_cap, 0.0) / ph, np.maximum(cruise_cap, 0.0) / pc
    eta, gam = (hover / ph)[:, None], (cruise / pc)[:, None]
    hover_heavy = eta >= gam
    spare, short = np.where(hover_heavy, rh, rc), np.where(hover_heavy, rc, rh)
    use_heavy, use_light = np.where(hover_heavy, eta, gam), np.where(hover_heavy, gam, eta)
    gap = use_heavy - use_light
    # Cheap share: up to where both resources are equal, and never past the light resource.
    to_balance = _ratio(spare - short, np.where(gap > MIN_MIX_GAP, gap, 0.0))
    cheap = np.clip(np.minimum(to_balance, _ratio(short, use_light)), 0.0, None)
    cheap = np.where((gap > MIN_MIX_GAP) & np.isfinite(cheap), cheap, 0.0)
    total_cheap = cheap.sum(axis=1, keepdims=True)
    left = np.maximum(np.minimum(rh - cheap * eta, rc - cheap * gam), 0.0)
    fill = cheap + (1.0 - total_cheap) * normalise_shares(left)
    spread = np.divide(cheap, np.where(total_cheap > 0, total_cheap, 1.0))
    return normalise_shares(np.where(total_cheap >= 1.0, spread, fill))
