"""The closed-form core against the per-minute reference, and the spread of first failures."""

from __future__ import annotations

import numpy as np
import pytest

from uav_fleet_env.core import DegradationParams, FleetSimulator, episode_seeds, integrate_mission

from reference_model import fly_minutes, wear_ranges

N_SAMPLES = 10_000
TOLERANCE = 0.02


def _fleet(n_episodes: int, seed: int, n_uavs: int = 1) -> FleetSimulator:
    sim = FleetSimulator(n_uavs)
    sim.reset(episode_seeds(seed, n_episodes))
    return sim


def _within(a: np.ndarray, b: np.ndarray, what: str) -> None:
    for stat in (np.mean, np.std):
        x, y = stat(a), stat(b)
        print(f"{what}: {stat.__name__} {x:.4g} vs reference {y:.4g} ({x / y - 1:+.2%})")
        assert abs(x - y) <= TOLERANCE * abs(y), f"{what}: {stat.__name__} {x:.4g} vs ref {y:.4g}"


@pytest.mark.slow
def test_component_lifetime_matches_per_minute_reference():
    sim = _fleet(N_SAMPLES, seed=1)
    params = sim.degradation
    h0, f0, th, sev = (
        x[:, 0].copy() for x in (sim.health, sim.factor, sim.threshold, sim.severity)
    )
    bearing = sim.layout.is_bearing

    # Fast core: fly in mission-sized pieces until every component has crossed 0.
    piece, flown = 25.0, np.zeros_like(h0)
    life = np.full_like(h0, np.inf)
    h, f = h0, f0
    rng = np.random.default_rng(2)
    wear_mean = params.wear_scale * np.where(bearing, 3.0, 2.5)
    wear_var = params.wear_scale**2 * np.where(bearing, 16 / 12, 9 / 12)
    while np.isinf(life).any():
        z = rng.standard_normal((*h.shape, 2))
        h, f, progress = integrate_mission(
            h, f, th, np.log(sev), np.full_like(h, piece), z, wear_mean, wear_var,
            np.log(params.pre_onset_growth),
        )  # fmt: skip
        life = np.where(np.isfinite(progress), flown + progress * piece, life)
        flown += piece

    lo, hi = wear_ranges(params, bearing)
    _, _, ref_life = fly_minutes(
        h0, f0, th, sev, np.full_like(h0, 1500.0), lo, hi, params, np.random.default_rng(3)
    )
    assert np.isfinite(ref_life).all(), "reference did not fail every component in 1500 units"
    _within(life[:, bearing], ref_life[:, bearing], "bearing lifetime")
    _within(life[:, ~bearing], ref_life[:, ~bearing], "coil lifetime")


@pytest.mark.slow
def test_missions_to_failure_match_per_minute_reference():
    sim = _fleet(N_SAMPLES, seed=4)
    params = sim.degradation
    state = [x[:, 0].copy() for x in (sim.health, sim.factor, sim.threshold, sim.severity)]
    missions = []
    while not sim.done.all():
        missions.append((sim.mission_hover.copy(), sim.mission_cruise.copy()))
        sim.step(np.ones((N_SAMPLES, 1)))
    fast = sim.missions_completed

    health, factor, threshold, severity = state
    lo, hi = wear_ranges(params, sim.layout.is_bearing)
    rng = np.random.default_rng(5)
    alive = np.ones(N_SAMPLES, dtype=bool)
    ref = np.zeros(N_SAMPLES, dtype=np.int64)
    for hover, cruise in missions:
        dist = np.where(sim.layout.is_hover, hover[:, None], cruise[:, None]) * alive[:, None]
        health, factor, _ = fly_minutes(
            health, factor, threshold, severity, dist, lo, hi, params, rng
        )
        failed = alive & (health < 0).any(axis=1)
        ref += alive & ~failed
        alive &= ~failed
        if not alive.any():
            break
    assert not alive.any(), "reference fleets outlived the fast core's missions"
    _within(fast.astype(float), ref.astype(float), "missions to failure")


def test_failure_spread_over_1000_runs():
    """Every component is the first to fail in 4-20 % of 1000 one-UAV runs (paper: 6-16 %)."""
    sim = _fleet(1000, seed=0)
    first = []
    while not sim.done.all():
        out = sim.step(np.ones((1000, 1)))
        first.extend(out.first_failure[out.terminated, 1])
    share = np.bincount(first, minlength=sim.n_components) / 1000
    assert len(first) == 1000
    names = sim.layout.names
    for name, s in zip(names, share, strict=True):
        assert 0.04 <= s <= 0.20, f"{name} fails first in {s:.1%} of runs"


@pytest.mark.parametrize("scheme", ["normalised", "sparse", "uniform"])
def test_initial_health_schemes(scheme):
    sim = FleetSimulator(8, degradation=DegradationParams(initial_health_scheme=scheme))
    sim.reset(episode_seeds(0, 200))
    h = sim.health
    assert (h <= 1.0).all() and (h > 0).all()
    if scheme == "normalised":
        # Capping at 1 after rescaling moves the mean only slightly below 0.9.
        np.testing.assert_allclose(h.mean(axis=2), 0.9, atol=0.01)
        assert h.mean() <= 0.9 + 1e-12
    if scheme == "sparse":
        # One or two weak components, the rest near new.
        assert np.median(h) > 0.99 and h.min() < 0.85
    if scheme == "uniform":
        assert h.min() >= 0.8
