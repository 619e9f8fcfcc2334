"""The simulator core: closed-form maths, physical properties, batching and random streams."""

from __future__ import annotations

import math
from fractions import Fraction

import gymnasium
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_fleet_env import uav_fleet_v0
from uav_fleet_env.core import (
    ComponentLayout,
    DegradationParams,
    FleetSimulator,
    MissionParams,
    dynamics,
    episode_seeds,
    growth_integral,
    integrate_mission,
    inverse_growth_integral,
    lognormal_wear,
    maintenance,
    memory,
    streams,
)
from uav_fleet_env.core.dynamics import MIN_LOG_GROWTH
from uav_fleet_env.core.params import MAX_DISTANCE, MAX_WEAR_RATE, MIN_WEAR_RATE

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
        assert out.reward[0] == (0.0 if out.terminated[0] else distance)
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
            assert o.reward[0] == out.reward[b] and o.terminated[0] == out.terminated[b]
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


# -- long missions: the overflow branch, and bit-for-bit equality everywhere else (issue 13) -----


def _integrate_mission_before_cap(
    health, factor, threshold, log_severity, distance, z, wear_mean, wear_var, log_pre_growth
):
    """``integrate_mission`` as it was before overflowing regimes were capped (verbatim): results
    must not change by one bit wherever it stayed finite."""
    lg1 = max(log_pre_growth, MIN_LOG_GROWTH)
    lg2 = np.maximum(log_severity, MIN_LOG_GROWTH)
    pre = health > threshold
    l1 = np.where(pre, distance, 0.0)
    e1 = np.expm1(l1 * lg1)
    i1 = e1 / lg1
    w1 = lognormal_wear(
        wear_mean * factor * i1, wear_var * factor * factor * e1 * (e1 + 2) / (2 * lg1), z[..., 0]
    )
    margin = health - threshold
    cross = pre & (w1 >= margin)
    h1 = health - w1
    f1 = factor * (1.0 + e1)
    x1 = l1
    if cross.any():
        y = np.where(cross, margin * i1 / np.where(cross, w1, 1.0), 0.0)
        x1 = np.where(cross, np.log1p(y * lg1) / lg1, l1)
        h1 = np.where(cross, threshold, h1)
        f1 = np.where(cross, factor * (1.0 + y * lg1), f1)
    l2 = np.maximum(distance - x1, 0.0)
    if not l2.any():
        return h1, f1, np.full_like(h1, np.inf)
    e2 = np.expm1(l2 * lg2)
    i2 = e2 / lg2
    w2 = lognormal_wear(
        wear_mean * f1 * i2, wear_var * f1 * f1 * e2 * (e2 + 2) / (2 * lg2), z[..., 1]
    )
    h2 = h1 - w2
    f2 = f1 * (1.0 + e2)
    progress = np.full_like(h2, np.inf)
    crossed_zero = (h2 < 0) & (h1 >= 0)
    if crossed_zero.any():
        y0 = np.where(crossed_zero, h1 * i2 / np.where(crossed_zero, w2, 1.0), 0.0)
        x0 = inverse_growth_integral(y0, log_severity)
        frac = (x1 + x0) / np.where(crossed_zero, distance, 1.0)
        progress = np.where(crossed_zero, frac, np.inf)
    return h2, f2, progress


def _random_mission_inputs(rng, shape, log10_distance, max_severity, pre_growth, rate):
    """Arbitrary states (any health, threshold, factor) and a distance per component."""
    c = shape[-1]
    health = rng.uniform(-0.05, 1.0, shape)
    threshold = rng.uniform(0.01, 1.0, shape)
    factor = np.exp(rng.uniform(0.0, 6.0, shape))
    log_severity = np.log(rng.uniform(1.0, max_severity, shape))
    distance = 10.0 ** rng.uniform(-3.0, log10_distance, shape) * (rng.random(shape) < 0.9)
    z = rng.standard_normal((*shape, 2), dtype=np.float32)
    wear_mean = rate * rng.uniform(0.2, 1.0, c)
    wear_var = wear_mean**2 * rng.uniform(0.0, 1 / 3, c)  # a uniform u: variance <= mean**2 / 3
    return health, factor, threshold, log_severity, distance, z, wear_mean, wear_var, pre_growth


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    log10_distance=st.floats(0.0, math.log10(MAX_DISTANCE)),
    max_severity=st.floats(1.0, 2.0),
    log_pre_growth=st.floats(0.0, math.log(1.999)),
    rate=st.sampled_from([1e-9, 6e-4, 1e-2]),
)
def test_capping_changes_nothing_where_the_old_formulas_stay_finite(
    seed, log10_distance, max_severity, log_pre_growth, rate
):
    """Batched with overflowing rows or not, every UAV whose old result involved no overflow (no
    FloatingPointError with over/invalid raising) gets bit-identical health, factor, progress;
    every other one now gets finite health and factor and a progress in [0, 1]."""
    rng = np.random.default_rng(seed)
    args = _random_mission_inputs(rng, (16, 10), log10_distance, max_severity, log_pre_growth, rate)
    health, factor, progress = integrate_mission(*args)
    assert np.isfinite(health).all() and np.isfinite(factor).all()
    crossed = np.isfinite(progress)
    assert ((progress[crossed] >= 0) & (progress[crossed] <= 1)).all()
    for u in range(16):
        row = tuple(a[u] if isinstance(a, np.ndarray) and a.ndim > 1 else a for a in args)
        try:
            with np.errstate(over="raise", invalid="raise"):
                old = _integrate_mission_before_cap(*row)
        except FloatingPointError:
            continue
        for x, y in zip(old, (health[u], factor[u], progress[u]), strict=True):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("n_uavs, max_distance", [(1, 200.0), (4, 200.0), (12, 1000.0)])
def test_cap_is_never_reached_in_normal_missions(monkeypatch, n_uavs, max_distance):
    """Whole episodes: the capped recomputation is never entered, and every health equals the
    old formula's bit for bit."""
    calls = {"regime": 0, "wear_regime": 0}

    def counting(name, fn):
        def wrapped(*args):
            calls[name] += 1
            return fn(*args)

        return wrapped

    monkeypatch.setattr(dynamics, "_regime", counting("regime", dynamics._regime))
    monkeypatch.setattr(dynamics, "_wear_regime", counting("wear_regime", dynamics._wear_regime))
    seeds = episode_seeds(3, 64)
    alloc = np.random.default_rng(0).dirichlet(np.ones(n_uavs), size=(400, len(seeds)))

    def run():
        sim = FleetSimulator(n_uavs, mission=MissionParams(max_distance=max_distance))
        sim.reset(seeds)
        trace = []
        for a in alloc:
            if sim.done.all():
                break
            sim.step(a)
            trace.append((sim.health.copy(), sim.factor.copy()))
        return trace

    new = run()
    assert calls["wear_regime"] > 0 and calls["regime"] == calls["wear_regime"]
    monkeypatch.setattr(maintenance, "integrate_mission", _integrate_mission_before_cap)
    old = run()
    assert len(new) == len(old) > 10
    for x, y in zip(new, old, strict=True):
        np.testing.assert_array_equal(x[0], y[0])
        np.testing.assert_array_equal(x[1], y[1])


@pytest.mark.parametrize("severity", [(1.004, 1.012), (2.0, 2.0)])
@pytest.mark.parametrize("pre_onset_growth", [1.001, 1.999])
def test_missions_up_to_the_distance_bound_fail_with_finite_state(severity, pre_onset_growth):
    """The old formulas gave NaN health here (so ``health < 0`` never fired) and inf factors."""
    params = DegradationParams(
        bearing_severity_range=severity,
        coil_severity_range=severity,
        pre_onset_growth=pre_onset_growth,
    )
    sim = FleetSimulator(1, degradation=params, mission=MissionParams(max_distance=MAX_DISTANCE))
    sim.reset(episode_seeds(0, 200))
    for distance in (3e4, 1e5, MAX_DISTANCE):
        d = np.full(sim.health.shape, distance)
        health, factor, progress = integrate_mission(
            sim.health, sim.factor, sim.threshold, sim._log_severity, d, sim._noise,
            sim._wear_mean, sim._wear_var, sim._log_pre_growth,
        )  # fmt: skip
        assert np.isfinite(health).all() and (health < -1.0).all()
        assert np.isfinite(factor).all() and (factor >= sim.factor).all()
        assert ((progress > 0) & (progress <= 1)).all()
        # No component lasts 3e4 units: the crossing lies within the first few thousand.
        assert (progress * distance < 5e3).all()
    # The same crossing whatever the distance once it is decided: the cap only cuts what follows.
    at = {}
    for distance in (2e4, MAX_DISTANCE):
        _, _, p = integrate_mission(
            sim.health, sim.factor, sim.threshold, sim._log_severity,
            np.full(sim.health.shape, distance), np.zeros_like(sim._noise),
            sim._wear_mean, sim._wear_var, sim._log_pre_growth,
        )  # fmt: skip
        at[distance] = p * distance
    np.testing.assert_allclose(at[2e4], at[MAX_DISTANCE], rtol=1e-6)
    out = sim.step(np.ones((200, 1)))
    assert np.isfinite(sim.health).all() and np.isfinite(sim.factor).all()
    assert out.terminated[out.distance > 5e3].all()
    assert (out.first_failure[out.terminated] >= 0).all()


def test_wear_cap_decides_the_outcome():
    """At the cap the mean wear is WEAR_CAP and the lognormal spread is small: even a 20-sigma
    low draw wears far more than a whole health."""
    lg = np.array([MIN_LOG_GROWTH, math.log(1.001), math.log(2.0)])
    for rate in (MIN_WEAR_RATE, 6e-4, MAX_WEAR_RATE):
        cap = np.log1p(dynamics.WEAR_CAP * lg / rate) / lg
        e = np.expm1(cap * lg)
        mean = rate * e / lg
        np.testing.assert_allclose(mean, dynamics.WEAR_CAP, rtol=1e-9)
        w = lognormal_wear(mean, rate**2 / 3 * e * (e + 2) / (2 * lg), np.full(3, -20.0))
        assert (w > 100.0).all() and np.isfinite(e * (e + 2)).all()


# -- parameters: types, bounds, and the memory guard ---------------------------------------------


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"wear_scale": "2e-4"}, TypeError, "wear_scale"),
        ({"wear_scale": None}, TypeError, "wear_scale"),
        ({"initial_factor": True}, TypeError, "initial_factor"),
        ({"pre_onset_growth": 1 + 0j}, TypeError, "pre_onset_growth"),
        ({"initial_health_mean": [0.9]}, TypeError, "initial_health_mean"),
        ({"sparse_depth": float("nan")}, ValueError, "sparse_depth"),
        ({"initial_factor": float("inf")}, ValueError, "initial_factor"),
        ({"wear_scale": 10**400}, ValueError, "wear_scale"),
        ({"onset_threshold_range": "ab"}, TypeError, "onset_threshold_range"),
        ({"onset_threshold_range": 0.5}, TypeError, "onset_threshold_range"),
        ({"onset_threshold_range": None}, TypeError, "onset_threshold_range"),
        ({"onset_threshold_range": (0.4, "0.6")}, TypeError, r"onset_threshold_range\[1\]"),
        ({"coil_severity_range": (True, 1.01)}, TypeError, r"coil_severity_range\[0\]"),
        ({"bearing_wear_range": (1.0, 2.0, 3.0)}, ValueError, "bearing_wear_range"),
        ({"initial_health_scheme": None}, TypeError, "initial_health_scheme"),
        ({"initial_health_scheme": ["sparse"]}, TypeError, "initial_health_scheme"),
        ({"wear_scale": 0.3}, ValueError, "MAX_WEAR_RATE"),
        ({"initial_factor": 1e4}, ValueError, "MAX_WEAR_RATE"),
        ({"wear_scale": 1e-13}, ValueError, "MIN_WEAR_RATE"),
        ({"bearing_wear_range": (0.0, 1e-9)}, ValueError, "MIN_WEAR_RATE"),
    ],
)
def test_degradation_params_name_the_bad_field(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        DegradationParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"max_distance": "200"}, TypeError, "max_distance"),
        ({"max_distance": True}, TypeError, "max_distance"),
        ({"max_distance": None}, TypeError, "max_distance"),
        ({"max_distance": float("inf")}, ValueError, "max_distance"),
        ({"max_distance": MAX_DISTANCE * 1.000001}, ValueError, "MAX_DISTANCE"),
        ({"min_distance": b"0"}, TypeError, "min_distance"),
        ({"cruise_fraction_range": "0.3"}, TypeError, "cruise_fraction_range"),
        ({"cruise_fraction_range": (0.3, None)}, TypeError, "cruise_fraction_range"),
        ({"segment_order": 1}, TypeError, "segment_order"),
    ],
)
def test_mission_params_name_the_bad_field(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        MissionParams(**kwargs)


def test_params_store_plain_floats():
    """A Fraction, a numpy scalar or a list computes like the float it means (no object arrays)."""
    d = DegradationParams(wear_scale=Fraction(1, 5000), coil_wear_range=[np.float32(1.0), 4])
    assert d.wear_scale == 2e-4 and type(d.wear_scale) is float
    assert d.coil_wear_range == (1.0, 4.0) and d == DegradationParams()
    m = MissionParams(max_distance=np.int64(200), cruise_fraction_range=np.array([0.3, 0.7]))
    assert m == MissionParams() and type(m.max_distance) is float
    assert MissionParams(max_distance=MAX_DISTANCE).max_distance == MAX_DISTANCE
    assert ComponentLayout(np.int64(4)).n_components == 10
    assert ComponentLayout(6.0).n_components == 14
    sim = FleetSimulator(2, degradation=d, mission=m)
    sim.reset([0])
    assert sim._wear_mean.dtype == np.float64


@pytest.mark.parametrize(
    "n_hover_motors, exc",
    [(True, TypeError), ("4", TypeError), (None, TypeError), (2.5, ValueError)],
)
def test_component_layout_needs_an_integer(n_hover_motors, exc):
    with pytest.raises(exc, match="n_hover_motors"):
        ComponentLayout(n_hover_motors)


@pytest.mark.parametrize(
    "n_uavs, exc, match",
    [
        (None, TypeError, "n_uavs"),
        (True, TypeError, "n_uavs"),
        ("4", TypeError, "n_uavs"),
        (float("inf"), ValueError, "n_uavs"),
        (10**9, ValueError, "n_uavs=1000000000 .* GiB .*MAX_FLEET_BYTES"),
        (10**40, ValueError, "n_uavs=.* GiB"),
    ],
)
def test_simulator_refuses_bad_or_gigantic_fleets(n_uavs, exc, match):
    with pytest.raises(exc, match=match):
        FleetSimulator(n_uavs)


def test_memory_estimate_covers_a_measured_fleet():
    """BYTES_PER_COMPONENT is an upper estimate of a reset's and a failing mission's peak."""
    import tracemalloc

    n = 2000
    tracemalloc.start()
    try:
        sim = FleetSimulator(n, mission=MissionParams(max_distance=MAX_DISTANCE))
        sim.reset([0])
        sim.step(np.full((1, n), 1.0 / n))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak <= memory.fleet_bytes(n, sim.n_components)
    with pytest.raises(ValueError, match="n_uavs"):
        FleetSimulator(memory.MAX_FLEET_BYTES // (10 * memory.BYTES_PER_COMPONENT) + 1)


def test_a_batch_too_large_for_memory_is_refused_before_drawing_it():
    sim = FleetSimulator(1000)
    too_many = memory.MAX_BATCH_BYTES // memory.fleet_bytes(1000, sim.n_components) + 1
    with pytest.raises(ValueError, match=rf"batch of {too_many} fleets .* MAX_BATCH_BYTES"):
        sim.reset([None] * too_many)
    with pytest.raises(ValueError, match="MAX_BATCH_BYTES"):
        gymnasium.make_vec(
            "uav_fleet/UAVFleetAllocation-v0", num_envs=too_many, n_uavs=1000
        ).reset()


# -- speed (issue 14): the fast paths give the very bits of the general ones ----------------------


def _lognormal_wear_before_fast_path(mean, var, z):
    s2 = np.log1p(var / np.maximum(mean * mean, np.finfo(float).tiny))
    return mean * np.exp(np.sqrt(s2) * z - 0.5 * s2)


def _regime_before_fast_path(length, log_growth, factor, wear_mean, wear_var, z):
    e = np.expm1(length * log_growth)
    i = e / log_growth
    var = wear_var * factor * factor * e * (e + 2) / (2 * log_growth)
    w = _lognormal_wear_before_fast_path(wear_mean * factor * i, var, z)
    return i, w, factor * (1.0 + e), var


def _wear_regime_before_fast_path(length, log_growth, factor, wear_mean, wear_var, z):
    with np.errstate(over="ignore", invalid="ignore"):
        i, w, f, var = _regime_before_fast_path(length, log_growth, factor, wear_mean, wear_var, z)
        if np.isfinite(w + var + f).all():
            return i, w, f
        ok = np.isfinite(w) & np.isfinite(var) & np.isfinite(f)
        decided = np.log1p(dynamics.WEAR_CAP * log_growth / (wear_mean * factor)) / log_growth
        capped = np.where(ok, length, np.minimum(length, decided))
        i, w, f, var = _regime_before_fast_path(capped, log_growth, factor, wear_mean, wear_var, z)
    if not np.isfinite(w + var + f).all():
        raise FloatingPointError("overflowed even over its capped distance")
    return i, w, f


def _integrate_mission_before_fast_path(
    health, factor, threshold, log_severity, distance, z, wear_mean, wear_var, log_pre_growth
):
    """``integrate_mission`` with its overflow cap, as it was before issue 14 (verbatim): both
    regimes over every component, every crossing over the whole batch."""
    lg1 = max(log_pre_growth, MIN_LOG_GROWTH)
    lg2 = np.maximum(log_severity, MIN_LOG_GROWTH)
    pre = health > threshold
    l1 = np.where(pre, distance, 0.0)
    i1, w1, f1 = _wear_regime_before_fast_path(l1, lg1, factor, wear_mean, wear_var, z[..., 0])
    margin = health - threshold
    cross = pre & (w1 >= margin)
    h1 = health - w1
    x1 = l1
    if cross.any():
        y = np.where(cross, margin * i1 / np.where(cross, w1, 1.0), 0.0)
        x1 = np.where(cross, np.log1p(y * lg1) / lg1, l1)
        h1 = np.where(cross, threshold, h1)
        f1 = np.where(cross, factor * (1.0 + y * lg1), f1)
    l2 = np.maximum(distance - x1, 0.0)
    if not l2.any():
        return h1, f1, np.full_like(h1, np.inf)
    i2, w2, f2 = _wear_regime_before_fast_path(l2, lg2, f1, wear_mean, wear_var, z[..., 1])
    h2 = h1 - w2
    progress = np.full_like(h2, np.inf)
    crossed_zero = (h2 < 0) & (h1 >= 0)
    if crossed_zero.any():
        y0 = np.where(crossed_zero, h1 * i2 / np.where(crossed_zero, w2, 1.0), 0.0)
        x0 = inverse_growth_integral(y0, log_severity)
        frac = (x1 + x0) / np.where(crossed_zero, distance, 1.0)
        progress = np.where(crossed_zero, frac, np.inf)
    return h2, f2, progress


def _mission_states(
    rng, shape, log10_distance, max_severity, pre_growth, rate, zeros, signed, onset
):
    """Arbitrary states as in _random_mission_inputs, plus what the fast path must get right:
    components at and past onset (or all before it, or all past it), failed ones, idle ones
    (distance 0, -0.0, whole fleets)."""
    args = list(_random_mission_inputs(rng, shape, log10_distance, max_severity, pre_growth, rate))
    health, threshold, distance = args[0], args[2], args[4]
    if onset == "before":  # early in an episode
        health[...] = rng.uniform(0.6, 1.0, shape)
        threshold[...] = rng.uniform(0.01, 0.5, shape)
    else:
        health[rng.random(shape) < 0.2] = -0.01  # failed already
        health[rng.random(shape) < 0.1] = 0.0
        if onset == "past":
            threshold[...] = 1.0
    distance[rng.random(shape) < zeros] = 0.0
    distance[: shape[0] // 4] = 0.0  # idle (frozen) fleets
    if signed:
        distance[rng.random(shape) < 0.1] = -0.0
    return args


def _assert_same_bits(new, old):
    for x, y in zip(new, old, strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)
        assert (np.signbit(x) == np.signbit(y)).all()


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_fleets=st.sampled_from([1, 3, 64]),
    log10_distance=st.floats(0.0, math.log10(MAX_DISTANCE)),
    max_severity=st.floats(1.0, 2.0),
    log_pre_growth=st.floats(0.0, math.log(1.999)),
    rate=st.sampled_from([1e-9, 6e-4, 1e-2]),
    zeros=st.sampled_from([0.0, 0.3]),
    signed=st.booleans(),
    onset=st.sampled_from(["mixed", "before", "past"]),
    full_wear=st.booleans(),
)
def test_fast_path_equals_the_general_path_bit_for_bit(
    seed, n_fleets, log10_distance, max_severity, log_pre_growth, rate, zeros, signed, onset,
    full_wear,
):  # fmt: skip
    """One regime evaluation per component plus the crossing ones gathered out of the batch
    (integrate_mission) == both regimes over every component (_integrate_regime_by_regime)
    == the code before issue 14, including overflowing and failing components."""
    rng = np.random.default_rng(seed)
    args = _mission_states(
        rng, (n_fleets, 4, 10), log10_distance, max_severity, log_pre_growth, rate, zeros, signed,
        onset,
    )  # fmt: skip
    if full_wear:  # the simulator passes the wear moments per component
        args[6], args[7] = (np.broadcast_to(a, args[0].shape).copy() for a in args[6:8])
    results = []
    for fn in (
        integrate_mission,
        dynamics._integrate_regime_by_regime,
        _integrate_mission_before_fast_path,
    ):
        try:
            results.append(fn(*args))
        except FloatingPointError:
            results.append(None)
    if results[2] is None:  # then the general paths raise too
        assert results[0] is None and results[1] is None
        return
    _assert_same_bits(results[0], results[2])
    _assert_same_bits(results[1], results[2])


def _outcome(fn, args):
    try:
        return fn(*args)
    except FloatingPointError as e:
        return str(e)


def test_other_dtypes_and_shapes_take_the_general_path_unchanged():
    rng = np.random.default_rng(5)
    args = _mission_states(rng, (8, 3, 10), 3.0, 1.02, math.log(1.001), 6e-4, 0.2, True, "mixed")
    as32 = lambda which: [a.astype(np.float32) if i in which else a for i, a in enumerate(args)]  # noqa: E731
    variants = [
        as32({4}),  # float32 distances
        as32({0, 3}),  # float32 health and severity
        [a[0] for a in args[:6]] + args[6:],  # one fleet, (N, C)
        [*args[:8], np.float64(args[8])],  # a numpy scalar growth
        [*args[:4], -args[4], *args[5:]],  # negative distances
        [*args[:5], args[5].astype(np.float64), *args[6:]],  # float64 noise
        [np.asfortranarray(a) if isinstance(a, np.ndarray) else a for a in args],  # F order
        [a[:, ::-1] if isinstance(a, np.ndarray) and a.ndim > 1 else a for a in args],  # views
    ]
    for v in variants:
        new, old = _outcome(integrate_mission, v), _outcome(_integrate_mission_before_fast_path, v)
        if isinstance(old, str):
            assert isinstance(new, str) and "overflowed even over its capped distance" in new
        else:
            _assert_same_bits(new, old)


def _old_reset_fleets(sim, indices, seeds):
    """Slot by slot, in the order given: one ``reset_fleets`` call per pair."""
    for i, seed in zip(indices, seeds, strict=True):
        sim.reset_fleets([i], [seed])


RESETS = [([1, 6, 3], [11, 12, 13]), ([0], ["seq"]), ([7, 7, -1, 2], [1, 2, 3, 4]), ([5], [None])]


@pytest.mark.parametrize("scheme", ["normalised", "sparse", "uniform"])
@pytest.mark.parametrize("steps_before", [0, 5, 15, 16])
def test_batched_reset_fleets_equals_slot_by_slot(scheme, steps_before):
    """All slots of an auto-reset in one call (each from its own generators, one indexed write
    per array) == the slots one call each, whatever the position in the noise chunk; repeated
    and negative slots too."""
    deg = {"initial_health_scheme": scheme, "wear_scale": 1e-3}
    sims = [FleetSimulator(3, degradation=deg) for _ in range(2)]
    alloc = np.random.default_rng(1).dirichlet(np.ones(3), size=(60, 8))
    for s in sims:
        s.reset(list(range(8)))
        for a in alloc[:steps_before]:
            s.step(a)
    for k, (idx, seeds) in enumerate(RESETS):
        entropy = np.random.SeedSequence().entropy
        for s, reset in zip(sims, (FleetSimulator.reset_fleets, _old_reset_fleets), strict=True):
            given = [  # a SeedSequence is spawned from: each simulator gets its own copy
                np.random.SeedSequence(4)
                if x == "seq"
                else np.random.SeedSequence(entropy)
                if x is None
                else x
                for x in seeds
            ]
            reset(s, idx, given)
        a, b = sims[0].state_dict(), sims[1].state_dict()
        for key in a:
            if key != "streams":
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{key} after reset {k}")
        assert repr(a["streams"]) == repr(b["streams"])
        legs = (sims[1].mission_hover, sims[1].mission_cruise)
        for x, y in zip(sims[0].upcoming_legs(), legs, strict=True):
            np.testing.assert_array_equal(x, y)
        for a_t in alloc[steps_before + 10 * k : steps_before + 10 * k + 10]:
            oa, ob = sims[0].step(a_t), sims[1].step(a_t)
            for f in ("reward", "terminated", "failed_component", "first_failure", "hover"):
                np.testing.assert_array_equal(getattr(oa, f), getattr(ob, f))
            np.testing.assert_array_equal(sims[0].health, sims[1].health)


def test_reset_fleets_keeps_its_errors():
    sim = FleetSimulator(2)
    with pytest.raises(RuntimeError, match="before reset"):
        sim.reset_fleets([0], [1])
    sim.reset([1, 2])
    with pytest.raises(ValueError, match="2 indices but 1 seeds"):
        sim.reset_fleets([0, 1], [1])
    with pytest.raises(IndexError, match="index 5 is out of bounds for axis 0 with size 2"):
        sim.reset_fleets([5], [1])
    sim.reset_fleets([], [])  # nothing to do


@pytest.mark.parametrize("scheme", ["normalised", "sparse", "uniform"])
def test_draw_fleets_equals_draw_fleet_per_generator(scheme):
    params = DegradationParams(initial_health_scheme=scheme)
    layout = ComponentLayout(4)
    many = streams.draw_fleets([np.random.default_rng(s) for s in range(5)], 3, layout, params)
    for s in range(5):
        one = streams.draw_fleet(np.random.default_rng(s), 3, layout, params)
        for key, value in one.items():
            np.testing.assert_array_equal(many[key][s], value)


def _weights_to_allocation_before_fast_path(weights, names=None):
    """``weights_to_allocation`` before issue 14 (verbatim, its checks included)."""
    w = np.asarray(weights)
    if w.dtype.kind not in "iuf":
        raise TypeError(f"dtype {w.dtype}")
    w = w.astype(float, copy=False)
    bad = ~np.isfinite(w) | (w < 0)
    if bad.any():
        raise ValueError("bad")
    with np.errstate(over="ignore"):
        total = w.sum(axis=-1, keepdims=True)
    if np.isinf(total).any():
        big = np.isinf(total)
        w = np.where(big, w / np.where(big, w.max(axis=-1, keepdims=True), 1.0), w)
        total = np.where(big, w.sum(axis=-1, keepdims=True), total)
    n = w.shape[-1]
    return np.divide(w, total, out=np.full_like(w, 1.0 / n), where=total > 0)


WEIGHTS = [0.0, -0.0, 1.0, 0.25, 3.0, 1e-300, 5e-324, 1e307, 1.7e308, -1.0, np.nan, np.inf]


@given(
    w=st.lists(st.lists(st.sampled_from(WEIGHTS), min_size=3, max_size=3), min_size=1, max_size=5),
    dtype=st.sampled_from([np.float64, np.float32, np.int64]),
)
def test_weights_fast_path_equals_the_general_one(w, dtype):
    """The usual weights' shortcut gives the bits of the general path; the rest still raise."""
    from uav_fleet_env.allocation import weights_to_allocation

    with np.errstate(over="ignore", invalid="ignore"):
        weights = np.array(w).astype(dtype)
    try:
        expected = _weights_to_allocation_before_fast_path(weights)
    except ValueError:
        with pytest.raises(ValueError, match="invalid share weight"):
            weights_to_allocation(weights)
        return
    _assert_same_bits([weights_to_allocation(weights)], [expected])
    _assert_same_bits([weights_to_allocation(weights[0])], [expected[0]])


def _attribute_failures_before_fast_path(sim, progress):
    """``FleetSimulator._attribute_failures`` before issue 14 (verbatim): every fleet at once."""
    crossed = np.isfinite(progress)
    b = progress.shape[0]
    if not crossed.any():
        return np.full((b, sim.n_uavs), -1), np.full((b, 2), -1)
    if sim.mission_params.segment_order == "hover_first":
        p = sim.cruise_fraction[:, None, None]
        when = np.where(sim._is_hover, (1.0 - p) * progress, (1.0 - p) + p * progress)
    else:
        when = progress
    per_uav = np.where(crossed.any(axis=2), when.argmin(axis=2), -1)
    flat = when.reshape(b, -1).argmin(axis=1)
    fleet = np.stack([flat // sim.n_components, flat % sim.n_components], axis=1)
    fleet[~crossed.any(axis=(1, 2))] = -1
    return per_uav, fleet


@settings(max_examples=50, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    order=st.sampled_from(["hover_first", "interleaved"]),
    density=st.sampled_from([0.0, 0.002, 0.05, 0.5]),
)
def test_failures_attributed_fleet_by_fleet_as_over_the_whole_batch(seed, order, density):
    """The one core's first crossings (of each failed UAV, and of each fleet) are v0's whole-batch
    argmins, ties included."""
    from uav_fleet_env.core.maintenance import fleet_first_crossings

    rng = np.random.default_rng(seed)
    sim = FleetSimulator(3, mission={"segment_order": order})
    sim.reset(list(range(40)))
    progress = np.where(rng.random((40, 3, 10)) < density, rng.random((40, 3, 10)), np.inf)
    progress[rng.random((40, 3, 10)) < density / 4] = 0.5  # ties
    per_uav, fleet = _attribute_failures_before_fast_path(sim, progress)
    fb, fi = np.nonzero(np.isfinite(progress).any(axis=2))
    when = sim._timeline(progress[fb, fi], fb)
    out = np.full((40, 2), -1, dtype=np.int64)
    first, out = fleet_first_crossings(when, fb, fi, out)
    _assert_same_bits([first, out], [per_uav[fb, fi], fleet])


def test_upcoming_legs_are_the_properties_read_only():
    """The hover/cruise distances computed with the chunk equal the properties' formula after a
    step, an auto-reset and a state restore, and cannot be written into."""
    sim = FleetSimulator(2)
    sim.reset([1, 2, 3])
    checks = [
        lambda: None,
        lambda: sim.step(np.full((3, 2), 0.5)),
        lambda: sim.reset_fleets([2], [9]),
    ]
    checks.append(lambda: sim.load_state_dict(sim.state_dict()))
    for change in checks * 9:  # through a chunk boundary
        change()
        hover, cruise = sim.upcoming_legs()
        np.testing.assert_array_equal(hover, sim.mission_hover)
        np.testing.assert_array_equal(cruise, sim.mission_cruise)
        with pytest.raises(ValueError, match="read-only"):
            hover[0] = 1.0
        assert sim.mission_hover.flags.writeable


# -- the one core: v0's rule set ------------------------------------------------------------------
def test_v0_rules_are_checked_by_name():
    from uav_fleet_env.core.maintenance import V0_RULES, MaintenanceParams

    fields = {f.name: getattr(V0_RULES, f.name) for f in V0_RULES.__dataclass_fields__.values()}
    with pytest.raises(ValueError, match="failure_ends=True with repair_time=10"):
        MaintenanceParams(**{**fields, "repair_time": 10})
    with pytest.raises(TypeError, match="failure_ends must be a bool"):
        MaintenanceParams(**{**fields, "failure_ends": 1})
    with pytest.raises(ValueError, match="max_cycles"):
        FleetSimulator(2, max_cycles=10**13)
    with pytest.raises(ValueError, match="max_cycles"):
        uav_fleet_v0.parallel_env(n_uavs=2, max_cycles=2**63)


def test_v0_flies_its_allocation_as_given_and_the_first_failure_ends_the_episode():
    from uav_fleet_env.core import MaintainedFleets
    from uav_fleet_env.core.maintenance import V0_RULES

    v0, weights = FleetSimulator(2), MaintainedFleets(2, V0_RULES)
    for s in (v0, weights):
        s.reset([3])
    a = np.array([[2.0, 2.0]])  # not on the simplex: v0 trusts it, share weights are normalised
    np.testing.assert_array_equal(v0.step(a).share, a)
    np.testing.assert_array_equal(weights.step(a).share, [[0.5, 0.5]])
    sim = FleetSimulator(3, mission={"max_distance": 4000.0}, max_cycles=50)
    sim.reset([1])
    while not sim.done[0]:
        out = sim.step(np.full((1, 3), 1 / 3))
    assert out.terminated[0] and not out.truncated[0] and out.failed[0].any()
    assert (out.first_failure[0] >= 0).all() and sim.missions_completed[0] == sim.missions_flown[
        0
    ] - 1
    assert sim.status[0][out.failed[0]].tolist() == [4] * int(out.failed[0].sum())  # LOST
