"""The simulator core: closed-form maths, physical properties, batching and random streams."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from uav_fleet_env.core import (
    DegradationParams,
    FleetSimulator,
    MissionParams,
    episode_seeds,
    growth_integral,
    integrate_mission,
    inverse_growth_integral,
    lognormal_wear,
    streams,
)

FLEET_SIZES = [1, 2, 4, 12, 32]


def trapezoid_integral(fn, length: float, n: int = 200_001) -> float:
    x = np.linspace(0.0, length, n)
    return float(np.trapezoid(fn(x), x))


def test_growth_integral_matches_quadrature_and_inverts():
    for g in (1.0, 1.001, 1.012):
        for length in (0.0, 0.3, 37.6, 500.0):
            exact = growth_integral(np.array(length), np.log(g))
            np.testing.assert_allclose(
                exact, trapezoid_integral(lambda x, g=g: g**x, length), rtol=1e-6
            )
            back = inverse_growth_integral(exact, np.log(g))
            np.testing.assert_allclose(back, length, rtol=1e-9, atol=1e-9)


def test_lognormal_wear_matches_mean_and_variance():
    z = np.random.default_rng(0).standard_normal(2_000_000)
    w = lognormal_wear(np.full_like(z, 0.02), np.full_like(z, 3e-5), z)
    assert (w > 0).all()
    np.testing.assert_allclose(w.mean(), 0.02, rtol=5e-3)
    np.testing.assert_allclose(w.var(), 3e-5, rtol=2e-2)
    assert lognormal_wear(np.zeros(3), np.zeros(3), np.ones(3)).tolist() == [0.0, 0.0, 0.0]


def _deterministic() -> DegradationParams:
    """Noise-free wear (u fixed), so wear can be compared exactly."""
    return DegradationParams(bearing_wear_range=(3.0, 3.0), coil_wear_range=(2.5, 2.5))


def _one_component(health, length, threshold=0.5, severity=1.006, factor=1.0):
    params = _deterministic()
    as_arr = lambda v: np.array([[v]], dtype=float)  # noqa: E731
    h, f, p = integrate_mission(
        as_arr(health), as_arr(factor), as_arr(threshold), np.log(as_arr(severity)),
        as_arr(length), np.zeros((1, 1, 2)), np.array([params.wear_scale * 3.0]), np.zeros(1),
        np.log(params.pre_onset_growth),
    )  # fmt: skip
    return h.item(), f.item(), p.item()


def test_fractional_distance_wears_exactly_its_share():
    scale, g = 2e-4 * 3.0, 1.001
    h, f, _ = _one_component(0.9, 37.6)
    np.testing.assert_allclose(0.9 - h, scale * (g**37.6 - 1) / np.log(g), rtol=1e-12)
    np.testing.assert_allclose(f, g**37.6, rtol=1e-12)


@pytest.mark.parametrize("health", [0.9, 0.52, 0.3, 0.01])
def test_splitting_a_flight_costs_nothing_extra(health):
    """One flight of 37.6 units == 20 + 17.6 units, across the onset threshold and failure."""
    whole = _one_component(health, 37.6)
    h1, f1, _ = _one_component(health, 20.0)
    h2, f2, _ = _one_component(h1, 17.6, factor=f1)
    np.testing.assert_allclose([h2, f2], whole[:2], rtol=1e-10, atol=1e-12)


def test_onset_threshold_switches_growth_to_severity():
    # From just above threshold: a short pre-onset stretch, then growth by the severity.
    _, f, _ = _one_component(0.5 + 1e-9, 10.0, threshold=0.5, severity=1.01)
    np.testing.assert_allclose(f, 1.01**10, rtol=1e-6)
    _, f, _ = _one_component(0.9, 10.0, threshold=0.5, severity=1.01)
    np.testing.assert_allclose(f, 1.001**10, rtol=1e-12)


def test_failure_progress_locates_the_zero_crossing():
    h, _, progress = _one_component(0.01, 100.0, threshold=0.5)
    assert h < 0 and 0 < progress < 1
    # Flying exactly to the reported crossing leaves health at zero.
    h_at, _, _ = _one_component(0.01, 100.0 * progress, threshold=0.5)
    assert abs(h_at) < 1e-12


@st.composite
def allocations(draw, n_uavs):
    w = draw(
        st.lists(st.floats(0, 1, allow_nan=False), min_size=n_uavs, max_size=n_uavs).filter(
            lambda v: sum(v) > 0
        )
    )
    a = np.array(w)
    return a / a.sum()


@given(
    n_uavs=st.sampled_from([1, 3, 8]),
    seed=st.integers(0, 2**32 - 1),
    data=st.data(),
)
def test_physical_properties(n_uavs, seed, data):
    sim = FleetSimulator(n_uavs)
    sim.reset([seed])
    for _ in range(30):
        a = data.draw(allocations(n_uavs))
        if data.draw(st.booleans()):
            a[data.draw(st.integers(0, n_uavs - 1))] = 0.0
            a = a / a.sum() if a.sum() > 0 else np.full(n_uavs, 1.0 / n_uavs)
        before_h, before_f = sim.health.copy(), sim.factor.copy()
        distance = sim.mission_distance[0]
        out = sim.step(a[None])
        # Health never increases; the acceleration factor never decreases.
        assert (sim.health <= before_h).all()
        assert (sim.factor >= before_f).all()
        # Zero share means zero wear.
        idle = a == 0
        np.testing.assert_array_equal(sim.health[0, idle], before_h[0, idle])
        # The allocation conserves the mission distance.
        np.testing.assert_allclose((out.hover + out.cruise).sum(), distance, rtol=1e-12)
        assert out.reward[0] == (0.0 if out.failed[0] else distance)
        if sim.done[0]:
            break


@pytest.mark.parametrize("n_uavs", FLEET_SIZES)
def test_batched_core_equals_single_fleets(n_uavs):
    seeds = [3, 17, 99, 2024]
    rng = np.random.default_rng(0)
    allocs = rng.dirichlet(np.ones(n_uavs), size=(40, len(seeds)))
    batch = FleetSimulator(n_uavs)
    batch.reset(seeds)
    singles = [FleetSimulator(n_uavs) for _ in seeds]
    for s, seed in zip(singles, seeds, strict=True):
        s.reset([seed])
    for a in allocs:
        out = batch.step(a)
        for b, s in enumerate(singles):
            o = s.step(a[b : b + 1])
            np.testing.assert_allclose(s.health[0], batch.health[b], rtol=1e-13, atol=1e-15)
            assert o.reward[0] == out.reward[b] and o.failed[0] == out.failed[b]
            assert s.mission_distance[0] == batch.mission_distance[b]


def test_random_streams_do_not_depend_on_actions_or_chunking(monkeypatch):
    def missions_under(alloc_fn, chunk):
        monkeypatch.setattr(streams, "CHUNK", chunk)
        sim = FleetSimulator(3)
        sim.reset([7])
        init = sim.health.copy(), sim.threshold.copy(), sim.severity.copy()
        seen, healths = [], []
        for k in range(25):
            seen.append((sim.mission_distance[0], sim.cruise_fraction[0]))
            sim.step(alloc_fn(k))
            healths.append(sim.health.copy())
        return init, seen, healths

    equal = lambda k: np.full((1, 3), 1 / 3)  # noqa: E731
    skew = lambda k: np.array([[0.8, 0.1, 0.1]]) if k % 2 else np.array([[0.0, 0.5, 0.5]])  # noqa: E731
    init_a, missions_a, health_a = missions_under(equal, 16)
    init_b, missions_b, _ = missions_under(skew, 16)
    _, missions_c, health_c = missions_under(equal, 5)
    for x, y in zip(init_a, init_b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert missions_a == missions_b == missions_c
    np.testing.assert_array_equal(health_a, health_c)


def test_episode_seeds_are_reproducible_and_distinct():
    s = episode_seeds(0, 1000)
    assert s == episode_seeds(0, 1000) and len(set(s)) == 1000
    assert s[:10] == episode_seeds(0, 10)
    assert s != episode_seeds(1, 1000)
    with pytest.raises(ValueError, match="n_episodes"):
        episode_seeds(0, 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"onset_threshold_range": (0.6, 0.45)}, "inverted"),
        ({"bearing_severity_range": (0.9, 1.0)}, "outside"),
        ({"initial_health_range": (0.8, 1.2)}, "outside"),
        ({"initial_health_scheme": "random"}, "unknown"),
        ({"wear_scale": -1.0}, "wear_scale"),
        ({"coil_wear_range": (float("nan"), 1.0)}, "finite"),
        ({"initial_health_mean": 0.5}, "initial_health_mean"),
    ],
)
def test_invalid_degradation_params_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DegradationParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_distance": -5.0}, "max_distance"),
        ({"min_distance": 50.0, "max_distance": 20.0}, "inverted"),
        ({"cruise_fraction_range": (0.7, 0.3)}, "inverted"),
        ({"segment_order": "cruise_first"}, "segment_order"),
    ],
)
def test_invalid_mission_params_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MissionParams(**kwargs)


def test_simulator_rejects_bad_use():
    with pytest.raises(ValueError, match="n_uavs"):
        FleetSimulator(0)
    sim = FleetSimulator(2)
    with pytest.raises(RuntimeError, match="before reset"):
        sim.step(np.full((1, 2), 0.5))
    with pytest.raises(ValueError, match="at least one"):
        sim.reset([])


@pytest.mark.parametrize("reset_at", [0, 3, 15, 16, 17, 40])
def test_reset_fleets_starts_exactly_the_seeded_episode(reset_at):
    """Auto-reset of one slot mid-batch, at any point in the noise buffer's chunk."""
    alloc = np.array([0.5, 0.3, 0.2])
    batch = FleetSimulator(3)
    batch.reset([1, 2])
    for _ in range(reset_at):
        batch.step(np.tile(alloc, (2, 1)))
    batch.reset_fleets([1], [77])
    fresh = FleetSimulator(3)
    fresh.reset([77])
    np.testing.assert_array_equal(batch.health[1], fresh.health[0])
    for _ in range(30):
        assert batch.mission_distance[1] == fresh.mission_distance[0]
        batch.step(np.tile(alloc, (2, 1)))
        fresh.step(alloc[None])
        np.testing.assert_allclose(batch.health[1], fresh.health[0], rtol=1e-13, atol=1e-15)
    assert batch.missions_flown[1] == fresh.missions_flown[0]


def test_state_dict_round_trip_continues_exactly():
    alloc = np.full((4, 2), 0.5)
    a = FleetSimulator(2)
    a.reset([5, 6, 7, 8])
    for _ in range(7):
        a.step(alloc)
    b = FleetSimulator(2)
    b.load_state_dict(a.state_dict())
    for _ in range(40):
        oa, ob = a.step(alloc), b.step(alloc)
        np.testing.assert_array_equal(a.health, b.health)
        np.testing.assert_array_equal(oa.reward, ob.reward)
    with pytest.raises(ValueError, match="shape"):
        FleetSimulator(3).load_state_dict(a.state_dict())
