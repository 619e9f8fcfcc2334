"""The demand process of the ``prescriptive`` scenario (issue 29, ``core/demand.py``) in the v1
core: lulls and surges drawn from the seed's fifth child stream (common random numbers with
``maintenance``), an exact or noisy forecast, the range ``fleet_range / n_uavs`` per UAV, and
the batch operations (``reset_fleets``, ``state_dict``, ``assume``) bit for bit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from uav_fleet_env.core.demand import MAX_FORECAST, DemandParams, draw_demand
from uav_fleet_env.core.maintenance import (
    MaintainedFleets,
    build_maintained_fleets,
    scenario_params,
)

N = 8
DEFAULT = DemandParams()
H = DEFAULT.forecast
MAX_CYCLES = scenario_params("prescriptive").max_cycles


def fleets(noise: float = 0.0, n: int = N, scenario: str = "prescriptive") -> MaintainedFleets:
    if scenario != "prescriptive":
        return build_maintained_fleets(n, scenario=scenario)
    return build_maintained_fleets(n, scenario=scenario, demand={"forecast_noise": noise})


def policy(f: MaintainedFleets) -> tuple[np.ndarray, np.ndarray]:
    """Equal shares, maintenance of the up UAVs with a worn component: a policy of each fleet's
    own state (fleets of a batch do not see each other), so slots compare with lone fleets."""
    allocation = np.ones(f.health.shape[:2])
    maintain = f.up & (f.health.min(axis=2) < 0.35)
    return allocation, maintain


RECORDED = ("forecast", "upcoming", "distance", "reward", "covered", "health")


def run(f: MaintainedFleets, missions: int) -> dict[str, list[np.ndarray]]:
    """Fly ``missions`` missions with :func:`policy`; what the fleets saw and got at each."""
    rec: dict[str, list[np.ndarray]] = {k: [] for k in RECORDED}
    for _ in range(missions):
        rec["forecast"].append(f.forecast())
        rec["upcoming"].append(np.array(f.mission_distance))
        out = f.step(*policy(f))
        for k in ("distance", "reward", "covered"):
            rec[k].append(np.array(getattr(out, k)))
        rec["health"].append(np.array(f.health))
    return rec


def assert_same_run(a: dict, b: dict, rows_a=slice(None), rows_b=slice(None)) -> None:
    for k in a:
        np.testing.assert_array_equal(
            np.stack(a[k])[:, rows_a], np.stack(b[k])[:, rows_b], err_msg=k
        )


# -- 1. seeds -------------------------------------------------------------------------------


@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_same_seed_same_demand_forecasts_and_rewards(noise):
    a, b, c = fleets(noise), fleets(noise), fleets(noise)
    a.reset([5, 6])
    b.reset([5, 6])
    c.reset([7, 8])
    np.testing.assert_array_equal(a._demand, b._demand)
    ra, rb, rc = run(a, 60), run(b, 60), run(c, 60)
    assert_same_run(ra, rb)
    # another seed: another demand path, other forecasts and rewards
    assert np.mean(a._demand != c._demand) > 0.9
    assert np.mean(np.stack(ra["forecast"]) != np.stack(rc["forecast"])) > 0.9
    assert np.mean(np.stack(ra["reward"]) != np.stack(rc["reward"])) > 0.5
    # and the two fleets of one batch have their own paths
    assert np.mean(a._demand[0] != a._demand[1]) > 0.9


# -- 2. common random numbers with `maintenance` ------------------------------------------------


def test_prescriptive_shares_the_maintenance_episode_but_the_distances():
    seeds = [3, 4, 11]
    p, m = fleets(), fleets(scenario="maintenance")
    p.reset(seeds)
    m.reset(seeds)
    for name in ("health", "factor", "threshold", "severity", "cruise_fraction", "_noise"):
        np.testing.assert_array_equal(getattr(p, name), getattr(m, name), err_msg=name)
    assert (p.mission_distance != m.mission_distance).all()
    # the demand is the seed's fifth child's draw (ss.spawn(5)[4]), nothing else
    for k, s in enumerate(seeds):
        child = np.random.SeedSequence(s).spawn(5)[4]
        d, z = draw_demand(np.random.default_rng(child), DEFAULT, MAX_CYCLES + H + 1)
        assert z is None
        np.testing.assert_array_equal(p._demand[k], d)
    # the missions after: the same cruise fractions and wear noise, other distances (fewer than
    # repair_time missions: nothing renewed, the hidden parameters stay the drawn ones)
    threshold, severity = np.array(p.threshold), np.array(p.severity)
    for _ in range(6):
        p.step(np.ones((3, N)))
        m.step(np.ones((3, N)))
        for name in ("cruise_fraction", "_noise", "missions_elapsed"):
            np.testing.assert_array_equal(getattr(p, name), getattr(m, name), err_msg=name)
        np.testing.assert_array_equal(p.mission_distance, p._demand[:, p.missions_elapsed[0]])
        assert (p.mission_distance != m.mission_distance).all()
    for f in (p, m):
        np.testing.assert_array_equal(f.threshold, threshold)
        np.testing.assert_array_equal(f.severity, severity)


# -- 3. the process's statistics ----------------------------------------------------------------


def runs_of(lull: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths and kinds (True: lull) of the runs of ``lull``, the truncated last one dropped."""
    starts = np.concatenate([[0], np.flatnonzero(np.diff(lull)) + 1])
    lengths = np.diff(np.concatenate([starts, [len(lull)]]))
    return lengths[:-1], lull[starts][:-1]


@pytest.mark.parametrize(
    "params",
    [DEFAULT, DemandParams(mean_lull=1.5, mean_surge=2.5, lull_distance=(0.0, 10.0))],
    ids=["prescriptive", "short-regimes"],
)
def test_demand_statistics(params):
    # Episodes of 4000 missions: in episodes of 300, the complete runs of a lull are ~10% short
    # of mean_lull (the runs cut by the episode's end are the long ones, the inspection paradox).
    rng = np.random.default_rng(2024)
    lengths, kinds, distances = [], [], []
    for _ in range(400):
        d, z = draw_demand(rng, params, 4000)
        assert z is None and d.shape == (4000,)
        lull = d < params.surge_threshold
        ln, kd = runs_of(lull)
        lengths.append(ln)
        kinds.append(kd)
        distances.append(d)
        # the regimes alternate: no run is followed by one of its kind
        assert (kd[1:] != kd[:-1]).all()
    ln, kd, d = np.concatenate(lengths), np.concatenate(kinds), np.concatenate(distances)
    lull = d < params.surge_threshold
    assert ln.min() >= 1
    assert ln[kd].mean() == pytest.approx(params.mean_lull, rel=0.03)
    assert ln[~kd].mean() == pytest.approx(params.mean_surge, rel=0.03)
    # geometric lengths: the standard deviation sqrt(1 - p) / p
    for mean, sample in ((params.mean_lull, ln[kd]), (params.mean_surge, ln[~kd])):
        p = 1.0 / mean
        assert sample.std() == pytest.approx(np.sqrt(1 - p) / p, rel=0.05)
    (llo, lhi), (slo, shi) = params.lull_distance, params.surge_distance
    assert ((d[lull] >= llo) & (d[lull] <= lhi)).all()
    assert ((d[~lull] >= slo) & (d[~lull] <= shi)).all()
    # uniform over each range: the mean at the middle, the ends reached
    for (lo, hi), x in (((llo, lhi), d[lull]), ((slo, shi), d[~lull])):
        assert x.mean() == pytest.approx(0.5 * (lo + hi), abs=0.01 * (hi - lo))
        assert x.min() < lo + 0.001 * (hi - lo) and x.max() > hi - 0.001 * (hi - lo)
    assert d.mean() == pytest.approx(params.mean_distance, rel=0.01)
    share = params.mean_lull / (params.mean_lull + params.mean_surge)
    assert lull.mean() == pytest.approx(share, abs=0.01)
    # the first mission is a lull with the stationary probability
    first = np.array([x[0] for x in distances]) < params.surge_threshold
    assert first.mean() == pytest.approx(share, abs=0.08)


def test_mean_distance_of_the_defaults():
    assert DEFAULT.mean_distance == pytest.approx((37.5 * 50.0 + 20.0 * 195.0) / 57.5)
    assert fleets().mean_distance == DEFAULT.mean_distance
    assert DEFAULT.lull_distance[1] < DEFAULT.surge_threshold < DEFAULT.surge_distance[0]


def test_regimes_of_one_mission_alternate():
    d, _ = draw_demand(np.random.default_rng(0), DemandParams(mean_lull=1, mean_surge=1), 500)
    lull = d < DEFAULT.surge_threshold
    assert (lull[1:] != lull[:-1]).all()


def test_very_long_regimes_are_cheap():
    # a mean far beyond the episode: one regime all along (the lengths are capped, so the
    # draw's memory stays that of the episode)
    params = DemandParams(mean_lull=1e15, mean_surge=1e300)
    for seed in range(20):
        d, _ = draw_demand(np.random.default_rng(seed), params, 331)
        lull = d < params.surge_threshold
        assert lull.all() or not lull.any()


# -- 4. the forecast ------------------------------------------------------------------------------


def test_forecast_is_the_distances_flown_next():
    f = fleets()
    f.reset([1, 2])
    assert f.forecast_length == H
    rec = run(f, MAX_CYCLES)
    assert f.truncated.all()
    flown = np.stack(rec["distance"])  # (T, B)
    np.testing.assert_array_equal(flown, np.stack(rec["upcoming"]))
    for t in range(MAX_CYCLES):
        fc = rec["forecast"][t]
        assert fc.shape == (2, H) and fc.dtype == np.float64
        k = min(H, MAX_CYCLES - t - 1)  # the missions of the episode still ahead
        np.testing.assert_array_equal(fc[:, :k], flown[t + 1 : t + 1 + k].T)
    # both regimes seen (the forecast announces surges)
    assert (flown > DEFAULT.surge_threshold).any() and (flown < DEFAULT.surge_threshold).any()
    # a new array each call (a caller may write into it)
    out = f.forecast()
    out[:] = -1.0
    assert (f.forecast() >= 0).all()


def test_noisy_forecast_is_revised_and_unbiased():
    sigma = 0.2
    f = fleets(noise=sigma)
    f.reset([1, 2, 3])
    rec = run(f, MAX_CYCLES)
    flown = np.stack(rec["distance"])
    np.testing.assert_array_equal(flown, np.stack(rec["upcoming"]))  # the upcoming: exact
    errors, revised = [], []
    for t in range(MAX_CYCLES - H - 1):
        fc = rec["forecast"][t]
        assert (fc >= 0).all()
        true = flown[t + 1 : t + 1 + H].T
        errors.append(fc / true - 1.0)
        # the entry for mission t + 1 + k at t, and the same mission's entry at t + 1
        revised.append(fc[:, 1:] != rec["forecast"][t + 1][:, :-1])
    err, rev = np.concatenate(errors), np.concatenate(revised)
    assert np.mean(err != 0) > 0.999
    assert err.mean() == pytest.approx(0.0, abs=0.01)
    assert err.std() == pytest.approx(sigma, rel=0.05)
    assert rev.mean() > 0.999
    # the exact forecast's path: the noise leaves the demand as it is (its own draws, after)
    g = fleets()
    g.reset([1, 2, 3])
    np.testing.assert_array_equal(f._demand, g._demand)


def test_very_noisy_forecast_is_clipped_at_zero():
    f = fleets(noise=1.5)
    f.reset([9])
    fcs = np.stack(run(f, 50)["forecast"])
    assert fcs.min() == 0.0 and np.mean(fcs == 0.0) > 0.1  # max(0, 1 + 1.5 z): P(z < -2/3)


def test_no_forecast():
    f = build_maintained_fleets(N, scenario="prescriptive", demand={"forecast": 0})
    f.reset([1, 2])
    assert f.forecast_length == 0 and f.forecast().shape == (2, 0)
    m = fleets(scenario="maintenance")
    m.reset([1, 2])
    assert m.forecast_length == 0 and m.forecast().shape == (2, 0)
    with pytest.raises(RuntimeError, match="before reset"):
        fleets().forecast()


# -- 5. reset_fleets ------------------------------------------------------------------------------


@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_reset_fleets_runs_the_fresh_episode(noise):
    seeds, k, m = [1, 2, 3], 40, 80
    ref = fleets(noise)
    ref.reset(seeds)
    ref_run = run(ref, k + m)
    f = fleets(noise)
    f.reset(seeds)
    run(f, k)
    f.reset_fleets([1], [99])
    lone = fleets(noise)
    lone.reset([99])
    np.testing.assert_array_equal(f._demand[1], lone._demand[0])
    np.testing.assert_array_equal(f.mission_distance[1], lone.mission_distance[0])
    np.testing.assert_array_equal(f.forecast()[1], lone.forecast()[0])
    after = run(f, m)
    assert_same_run(after, run(lone, m), [1], [0])
    later = {key: value[k:] for key, value in ref_run.items()}
    assert_same_run(after, later, [0, 2], [0, 2])
    assert (np.stack(after["distance"])[:, 1] != np.stack(later["distance"])[:, 1]).any()


# -- 6. state_dict / load_state_dict ---------------------------------------------------------------


@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_state_round_trip_continues_bit_for_bit(noise):
    f = fleets(noise)
    f.reset([4, 5])
    run(f, 37)
    state = f.state_dict()
    assert state["demand"] is not None
    assert (state["demand_noise"] is not None) == (noise > 0)
    g = fleets(noise)
    g.load_state_dict(state)
    np.testing.assert_array_equal(g.forecast(), f.forecast())
    np.testing.assert_array_equal(g.mission_distance, f.mission_distance)
    ra, rb = run(f, 120), run(g, 120)
    assert_same_run(ra, rb)
    # the state is a copy: flying on did not change it
    h = fleets(noise)
    h.load_state_dict(state)
    np.testing.assert_array_equal(h._demand, state["demand"])
    assert_same_run(run(h, 120), rb)


def test_state_of_another_scenario_is_refused():
    p = fleets()
    p.reset([1])
    m = fleets(scenario="maintenance")
    m.reset([3])
    before = m.state_dict()
    with pytest.raises(
        ValueError, match=r"demand arrays \(shape \(1, 331\)\) are not these fleets' \(none\)"
    ):
        m.load_state_dict(p.state_dict())
    # refused before anything changed
    assert all(
        np.array_equal(before[k], v) for k, v in m.state_dict().items() if isinstance(v, np.ndarray)
    )
    with pytest.raises(ValueError, match=r"demand arrays \(none\) are not these fleets' \(shape"):
        fleets().load_state_dict(m.state_dict())
    short = build_maintained_fleets(N, scenario="prescriptive", demand={"forecast": 10})
    with pytest.raises(ValueError, match="demand forecast"):
        short.load_state_dict(p.state_dict())
    noisy = fleets(0.2)
    with pytest.raises(ValueError, match="demand_noise arrays"):
        noisy.load_state_dict(p.state_dict())


# -- 7. assume -------------------------------------------------------------------------------------


@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_assume_copies_what_src_sees_not_its_future(noise):
    src = fleets(noise)
    src.reset([1, 2])
    run(src, 25)
    index = np.array([0, 1, 1, 0])
    copies = fleets(noise)
    copies.reset([10, 11, 12, 13])
    copies.assume(src, index)
    t = src.missions_elapsed[index]
    np.testing.assert_array_equal(copies.missions_elapsed, t)
    np.testing.assert_array_equal(copies.mission_distance, src.mission_distance[index])
    np.testing.assert_array_equal(copies.cruise_fraction, src.cruise_fraction[index])
    seen = src.forecast()[index]
    np.testing.assert_array_equal(copies.forecast(), seen)
    if noise:  # src's policy saw a noisy forecast, not the truth
        assert (seen != src._demand[index][:, t[0] + 1 : t[0] + 1 + H]).all()
    # beyond the window, the copies' demand is their own, not src's true path
    beyond = slice(t[0] + H + 1, None)
    assert np.mean(copies._demand[:, beyond] != src._demand[index][:, beyond]) > 0.9
    # flying on, the copies fly what the forecast said
    out = copies.step(np.ones((4, N)))
    np.testing.assert_array_equal(out.distance, src.mission_distance[index])
    np.testing.assert_array_equal(copies.mission_distance, seen[:, 0])
    np.testing.assert_array_equal(copies.forecast()[:, : H - 1], seen[:, 1:])
    # and src is as it was
    ref = fleets(noise)
    ref.reset([1, 2])
    run(ref, 25)
    np.testing.assert_array_equal(src._demand, ref._demand)
    np.testing.assert_array_equal(src.forecast(), ref.forecast())


# -- 8. the range --------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [4, 8, 12])
def test_range_is_the_fleet_range_shared(n):
    assert fleets(n=n).uav_range == 200.0 / n
    assert fleets(scenario="maintenance", n=n).uav_range == 80.0


def test_smaller_uav_range_wins():
    f = build_maintained_fleets(8, scenario="prescriptive", uav_range=10)
    assert f.uav_range == 10.0
    g = build_maintained_fleets(8, scenario="prescriptive", uav_range=100)
    assert g.uav_range == 25.0
    h = build_maintained_fleets(8, scenario="prescriptive", demand={"fleet_range": 400})
    assert h.uav_range == 50.0


def surge_with_all_up(seed: int) -> MaintainedFleets:
    """A one-fleet batch flown with equal shares up to a surge mission with every UAV up."""
    f = fleets()
    f.reset([seed])
    for _ in range(MAX_CYCLES - 1):
        if f.mission_distance[0] > DEFAULT.surge_threshold and f.up[0].all():
            return f
        f.step(np.ones((1, N)))
    raise AssertionError(f"seed {seed}: no surge with every UAV up")


def test_a_surge_needs_every_uav():
    cap = 200.0 / N
    f = surge_with_all_up(1)
    d = float(f.mission_distance[0])
    assert d > 190.0
    g = MaintainedFleets(N, f.params)
    g.load_state_dict(f.state_dict())
    out = f.step(np.ones((1, N)))
    assert out.flew.all()
    assert out.covered[0] == pytest.approx(min(d, N * cap)) and out.covered[0] == d
    assert (out.flown <= cap).all()
    # one UAV in maintenance: the other seven fly at most 25 each, 175 < D
    maintain = np.zeros((1, N), dtype=bool)
    maintain[0, 0] = True
    out = g.step(np.ones((1, N)), maintain)
    assert out.maintenance_started[0, 0] and out.flew.sum() == N - 1
    assert out.covered[0] == pytest.approx((N - 1) * cap)
    assert out.covered[0] < d
    np.testing.assert_allclose(out.flown[0, 1:], cap)
    assert out.flown[0, 0] == 0.0


def test_a_lull_does_not_need_every_uav():
    f = fleets()
    f.reset([3])
    for _ in range(MAX_CYCLES):
        if f.mission_distance[0] < DEFAULT.lull_distance[1] and f.up[0].all():
            break
        f.step(np.ones((1, N)))
    d = float(f.mission_distance[0])
    assert d <= 70.0
    maintain = np.zeros((1, N), dtype=bool)
    maintain[0, 0] = True
    out = f.step(np.ones((1, N)), maintain)
    assert out.maintenance_started[0, 0]
    assert out.covered[0] == d  # 7 UAVs of 25 each carry a lull's mission whole


# -- 9. validation -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "error", "match"),
    [
        ({"lull_distance": (70.0, 30.0)}, ValueError, "lull_distance is inverted"),
        ({"surge_distance": (200.0, 190.0)}, ValueError, "surge_distance is inverted"),
        ({"lull_distance": (-1.0, 70.0)}, ValueError, "lull_distance"),
        ({"surge_distance": (40.0, 60.0)}, ValueError, r"surge_distance=.* must lie above"),
        ({"surge_distance": (70.0, 200.0)}, ValueError, r"surge_distance=.* must lie above"),
        ({"lull_distance": (30.0,)}, ValueError, "lull_distance"),
        ({"surge_distance": 190.0}, TypeError, "surge_distance"),
        ({"mean_lull": 0.5}, ValueError, "mean_lull"),
        ({"mean_surge": 0}, ValueError, "mean_surge"),
        ({"mean_lull": float("nan")}, ValueError, "mean_lull"),
        ({"mean_surge": float("inf")}, ValueError, "mean_surge"),
        ({"forecast_noise": -0.1}, ValueError, "forecast_noise"),
        ({"forecast": -1}, ValueError, "forecast"),
        ({"forecast": 2.5}, ValueError, "forecast"),
        ({"forecast": True}, TypeError, "forecast"),
        ({"forecast": MAX_FORECAST + 1}, ValueError, "MAX_FORECAST"),
        ({"fleet_range": 0}, ValueError, "fleet_range"),
        ({"fleet_range": -5.0}, ValueError, "fleet_range"),
    ],
)
def test_demand_params_are_checked(fields, error, match):
    with pytest.raises(error, match=match):
        DemandParams(**fields)
    with pytest.raises(error, match=match):  # and as the envs' dict
        build_maintained_fleets(N, scenario="prescriptive", demand=fields)


def test_forecast_at_most_the_episode():
    with pytest.raises(ValueError, match=r"forecast=30 .*max_cycles=20"):
        scenario_params("prescriptive", max_cycles=20)
    with pytest.raises(ValueError, match=r"forecast=31 .*max_cycles=30"):
        build_maintained_fleets(N, scenario="prescriptive", max_cycles=30, demand={"forecast": 31})
    f = build_maintained_fleets(N, scenario="prescriptive", max_cycles=30)  # the whole episode
    f.reset([0])
    rec = run(f, 30)
    assert f.truncated.all()
    np.testing.assert_array_equal(rec["forecast"][0][0, :29], np.stack(rec["distance"])[1:, 0])


def test_demand_value_is_checked():
    with pytest.raises(TypeError, match=r"unknown field.*mean_lul"):
        build_maintained_fleets(N, scenario="prescriptive", demand={"mean_lul": 5})
    for bad in (5, "surge", [("mean_lull", 5)]):
        with pytest.raises(TypeError, match="demand must be a DemandParams, a dict or None"):
            build_maintained_fleets(N, scenario="prescriptive", demand=bad)
    # None: no demand process (the mission generator's distances)
    f = build_maintained_fleets(N, scenario="prescriptive", demand=None)
    assert f.params.demand is None and f.uav_range == float("inf")


def test_surge_beyond_the_mission_scale_is_refused():
    with pytest.raises(ValueError, match=r"surge_distance=.*beyond max_distance=150"):
        build_maintained_fleets(N, scenario="prescriptive", max_distance=150)
    with pytest.raises(ValueError, match="beyond max_distance=200"):
        MaintainedFleets(
            N, scenario_params("prescriptive", demand=DemandParams(surge_distance=(190, 250)))
        )
    build_maintained_fleets(N, scenario="prescriptive", max_distance=200)  # just reached: fine


# -- 10. a fixed number of draws -------------------------------------------------------------------


@pytest.mark.parametrize(
    "other",
    [
        DemandParams(mean_lull=2.0),  # a short mean (numpy's geometric: another method)
        DemandParams(mean_lull=1.0, mean_surge=1.0),
        DemandParams(mean_lull=1e6, mean_surge=300.0),
        DemandParams(mean_lull=3.0, mean_surge=2.9),
        DemandParams(lull_distance=(0.0, 10.0), surge_distance=(11.0, 12.0)),
        DemandParams(forecast=3),  # (exact: the forecast's length draws nothing)
    ],
)
def test_a_fixed_number_of_draws(other):
    n = 331
    after = []
    for params in (DEFAULT, other):
        rng = np.random.default_rng(17)
        d, z = draw_demand(rng, params, n)
        assert z is None and d.shape == (n,)
        after.append(rng.random(4))
    np.testing.assert_array_equal(after[0], after[1])
    # ... and so is the forecast's noise, drawn after the distances (with the same forecast)
    if other.forecast == DEFAULT.forecast:
        z = [
            draw_demand(np.random.default_rng(17), replace(p, forecast_noise=0.1), n)[1]
            for p in (DEFAULT, other)
        ]
        assert z[0] is not None and z[0].shape == (n, DEFAULT.forecast)
        np.testing.assert_array_equal(z[0], z[1])


def test_distances_keep_their_place_in_the_range():
    # a fixed number of draws: the same uniform places each mission in its regime's range,
    # whatever the ranges
    a, _ = draw_demand(np.random.default_rng(5), DEFAULT, 331)
    other = DemandParams(lull_distance=(0.0, 1.0), surge_distance=(2.0, 3.0))
    b, _ = draw_demand(np.random.default_rng(5), other, 331)
    lull_a, lull_b = a < DEFAULT.surge_threshold, b < other.surge_threshold
    np.testing.assert_array_equal(lull_a, lull_b)
    pos_a = np.where(lull_a, (a - 30.0) / 40.0, (a - 190.0) / 10.0)
    pos_b = np.where(lull_b, b, b - 2.0)
    np.testing.assert_allclose(pos_a, pos_b, atol=1e-12)


def test_a_used_seed_sequence_gives_the_child_after_its_spawned_ones():
    ss = np.random.SeedSequence(5)
    ss.spawn(2)
    f = fleets()
    f.reset([ss])
    child = np.random.SeedSequence(5, spawn_key=(6,))
    want, _ = draw_demand(np.random.Generator(np.random.PCG64(child)), f.params.demand, 331)
    assert np.array_equal(f._demand[0], want)
    assert ss.n_children_spawned == 7  # the four streams and the demand's, counted


def test_no_forecast_after_the_episodes_end():
    f = fleets()
    f.reset([3])
    for _ in range(f.params.max_cycles - 5):
        f.step(*policy(f))
    fc = f.forecast()[0]
    assert (fc[:4] > 0).all() and (fc[4:] == 0).all()  # missions 296..299 are the last
