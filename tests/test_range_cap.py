"""The range cap of ``uav_fleet_v1`` (issue 25, item 6): every baseline's shares water-filled
under ``uav_range / D`` (no UAV beyond its range while another has slack), and every wear filter
told what each UAV flew, ``min(a_i D, uav_range)``, as the simulator flies it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from baselines.availability import LIFE_MARGIN, AvailabilityObservation, FleetPolicy, range_filled
from baselines.harness import evaluate_availability, paired
from baselines.registry import make_fleet_policy
from uav_fleet_env.allocation import masked_allocation, water_fill
from uav_fleet_env.core.maintenance import MaintainedFleets, scenario_params

FAST = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow], max_examples=100)
RANGE = 40.0
# 4 UAVs of range 40 on missions of up to 200: with one UAV in the hangar, or shares apart, a
# share of a long mission is beyond the range while another UAV has slack
PARAMS = scenario_params("maintenance", max_cycles=60, uav_range=RANGE)
TOL = 1e-9

# -- water_fill: the maths --------------------------------------------------------------------


@st.composite
def shares_and_cap(draw):
    """(B, N) rows on the simplex (some UAVs at 0: down or given nothing), (B, 1) caps."""
    b, n = draw(st.integers(1, 4)), draw(st.integers(1, 8))
    w = draw(hnp.arrays(float, (b, n), elements=st.floats(0.0, 1e3)))
    w[:, 0] += 1e-3  # every row has a UAV with a share
    zero = draw(hnp.arrays(bool, (b, n)))
    zero[:, 0] = False
    w[zero] = 0.0
    cap = draw(hnp.arrays(float, (b, 1), elements=st.floats(1e-3, 1.5)))
    return w / w.sum(axis=1, keepdims=True), cap


_TINY = np.array([[5.0e-4, 1.1e-309, 0.49975, 0.49975]])


@FAST
@given(shares_and_cap())
# a share so small that the room left for it rounds to 0 once the others are capped
@example((_TINY / _TINY.sum(), np.array([[1 / 3]])))
def test_water_filled_shares_keep_their_total_under_the_cap(case):
    s, cap = case
    out = water_fill(s, cap)
    assert out.shape == s.shape
    assert (out <= cap).all() and (out >= 0).all()
    assert (out[s == 0] == 0).all()  # a UAV given nothing (down) keeps nothing
    caps_sum = (cap * (s > 0)).sum(axis=1)
    # the total is kept where the caps can carry it, else every UAV with a share is at its cap
    np.testing.assert_allclose(out.sum(axis=1), np.minimum(1.0, caps_sum), rtol=1e-12)
    short = caps_sum < 1.0
    at_cap = np.broadcast_to(cap, s.shape)[short] * (s[short] > 0)
    np.testing.assert_allclose(out[short], at_cap, rtol=1e-12)
    # below the cap, every UAV has its share times one common factor >= 1 (the excess goes in
    # proportion to the shares)
    for row, srow, c in zip(out, s, cap[:, 0], strict=True):
        free = (row < c) & (srow > 0)
        if free.any():
            lam = row[free] / srow[free]
            np.testing.assert_allclose(lam, lam[0], rtol=1e-9)
            assert lam[0] >= 1.0 - 1e-12


@FAST
@given(shares_and_cap())
def test_rows_the_cap_does_not_bind_are_returned_bit_for_bit(case):
    s, cap = case
    loose = (s <= cap).all(axis=1)
    out = water_fill(s, cap)
    np.testing.assert_array_equal(out[loose], s[loose])
    if loose.all():
        assert water_fill(s, cap) is s  # nothing to do: the very array
    np.testing.assert_array_equal(water_fill(s, np.inf), s)


@FAST
@given(shares_and_cap(), st.integers(0, 7), st.floats(1.0, 10.0), st.randoms())
def test_water_filling_is_monotone_and_order_equivariant(case, i, factor, rnd):
    s, cap = case
    i %= s.shape[1]
    out = water_fill(s, cap)
    # the order of the shares is kept
    for row, srow in zip(out, s, strict=True):
        order = np.argsort(srow, kind="stable")
        assert (np.diff(row[order]) >= -1e-12).all()
    # a UAV whose weight grows never gets less
    w = s.copy()
    w[:, i] *= factor
    more = water_fill(w / w.sum(axis=1, keepdims=True), cap)
    assert (more[:, i] >= out[:, i] - 1e-12).all()
    # relabelling the UAVs relabels the result
    perm = np.array(rnd.sample(range(s.shape[1]), s.shape[1]))
    np.testing.assert_allclose(water_fill(s[:, perm], cap), out[:, perm], rtol=1e-12, atol=1e-15)


def test_water_filling_by_hand():
    out = water_fill(np.array([[0.7, 0.2, 0.1, 0.0]]), np.array([[0.4]]))
    # 0.3 over the cap, split 2:1 between the others; the down UAV keeps 0
    np.testing.assert_allclose(out, [[0.4, 0.4, 0.2, 0.0]])
    out = water_fill(np.array([[0.5, 0.3, 0.2]]), np.array([[0.3]]))
    np.testing.assert_allclose(out, [[0.3, 0.3, 0.3]])  # the caps carry less than the mission
    out = water_fill(np.array([[0.6, 0.3, 0.1]]), np.array([[0.7, 0.2, 0.5]]))  # per-UAV caps
    np.testing.assert_allclose(out, [[0.6 * 8 / 7, 0.2, 0.1 * 8 / 7]])


@pytest.mark.parametrize(
    ("shares", "cap", "match"),
    [
        ([[0.5, np.nan]], 0.4, "share nan at index \\(0, 1\\)"),
        ([[1.2, -0.2]], 0.4, "share -0.2 at index \\(0, 1\\)"),
        ([[0.5, 0.5]], 0.0, "cap 0.0 at index"),
        ([[0.5, 0.5]], np.nan, "cap nan at index"),
    ],
)
def test_water_fill_names_bad_input(shares, cap, match):
    with pytest.raises(ValueError, match=match):
        water_fill(np.array(shares), cap)


def test_masked_allocation_is_what_the_simulator_flies():
    """Bit for bit the shares the simulator flies, UAVs in the hangar and all-zero rows too."""
    sim = MaintainedFleets(4, PARAMS)
    sim.reset(list(range(5)))
    weights = np.array([[1, 2, 3, 4], [0, 0, 0, 0], [0, 5, 0, 0], [0, 0, 0, 0], [3, 1, 2, 0.5]])
    maintain = np.zeros((5, 4), bool)
    maintain[[1, 2, 4], [0, 1, 3]] = True  # these UAVs start maintenance: they do not fly
    out = sim.step(weights, maintain)
    assert out.maintenance_started.sum() == 3
    np.testing.assert_array_equal(masked_allocation(weights, out.flew), out.share)
    np.testing.assert_array_equal(masked_allocation(weights, np.zeros((5, 4), bool)), 0.0)


# -- the policies on the simulator ------------------------------------------------------------
POLICIES = [
    "proportional+rtf",
    "wear_aware+life10",
    "stagger+life10",
    "oracle+life10",
    "oracle_stagger+rtf",
    "rollout+life10",
    "oracle_rollout+life10",
]


def fly_episodes(
    policy: FleetPolicy, params=PARAMS, n: int = 4, fleets: int = 8, check=None
) -> tuple[int, int]:
    """Fly ``fleets`` episodes of ``params``; ``check(obs, out)`` after every mission. Returns
    how many missions of a fleet had a UAV at its range, and how many of them could have had
    another UAV with slack."""
    sim = MaintainedFleets(n, params)
    sim.reset(list(range(fleets)))
    policy.reset(fleets, n)
    capped = bound = 0
    while not sim.done.all():
        obs = AvailabilityObservation.of(sim)
        weights, maintain = policy.act(obs)
        out = sim.step(weights, maintain)
        if check is not None:
            check(obs, out)
        flew = out.flew & out.active[:, None]
        at_range = (flew & (out.flown >= RANGE * (1 - TOL))).any(axis=1)
        slack_possible = flew.sum(axis=1) * RANGE > out.distance * (1 + TOL)
        capped += int(np.count_nonzero(at_range))
        bound += int(np.count_nonzero(at_range & slack_possible))
    return capped, bound


@pytest.mark.parametrize("name", POLICIES)
def test_no_uav_is_given_more_than_its_range_while_another_has_slack(name):
    """No distance is lost to the range cap that a UAV with slack could have flown: the fleet
    covers ``min(D, range * UAVs flying)`` of every mission, except where a wear-aware policy
    holds a UAV at LIFE_MARGIN of its estimated remaining life (then no UAV flies less than
    its range while distance is lost, unless it is held at that margin)."""
    policy = make_fleet_policy(name)
    life_capped = name.split("+")[0] not in ("equal", "proportional")

    def check(obs, out):
        flew = out.flew & out.active[:, None]
        some = flew.any(axis=1)
        best = np.minimum(out.distance, flew.sum(axis=1) * RANGE)
        lost = some & (out.covered < best * (1 - TOL))
        if not life_capped:
            assert not lost.any(), (name, out.covered[lost][:3], best[lost][:3])
        # distance is lost only past UAVs at their range (held-back UAVs hand their part on)
        at_range = (flew & (out.flown >= RANGE * (1 - TOL))).any(axis=1)
        assert not (lost & ~at_range).any(), (name, out.flown[lost & ~at_range][:3])

    _, bound = fly_episodes(policy, check=check)
    assert bound > 10, f"the cap bound in {bound} missions only: the test checks little"


def test_range_filled_holds_a_uav_at_its_life_margin_and_fills_the_rest_under_the_range():
    """``range_filled`` on a real observation with a chosen remaining-life estimate: the UAV
    whose estimate is short flies LIFE_MARGIN of it, the others share the rest up to the range;
    where the caps cannot carry the mission, the short UAV still flies only its margin."""
    sim = MaintainedFleets(4, PARAMS)
    sim.reset(list(range(64)))
    obs = AvailabilityObservation.of(sim)
    d = obs.hover + obs.cruise
    long_ = d > 3.2 * RANGE  # three UAVs at the range cannot carry these missions
    assert long_.any() and (~long_ & (d > 1.2 * RANGE)).any()
    remaining = np.full(obs.health.shape, 1e9)
    remaining[:, 0] = 0.0  # UAV 0: no life left by this estimate
    weights = np.array([4.0, 1.0, 1.0, 1.0])[None].repeat(64, 0)  # UAV 0 asked for most
    flying = np.ones((64, 4), bool)
    out = range_filled(weights, flying, obs, remaining)
    share = masked_allocation(out, flying)
    flown = np.minimum(share * d[:, None], RANGE)
    binds = 4 / 7 * d > RANGE  # UAV 0's share beyond the range: where the fill acts
    assert binds.any()
    np.testing.assert_allclose(flown[binds, 0], 0.0, atol=1e-6)  # held at its (empty) life
    want = np.minimum(d[binds], 3 * RANGE)  # the others carry what the range lets them
    np.testing.assert_allclose(flown[binds, 1:].sum(axis=1), want, rtol=1e-9)
    np.testing.assert_array_equal(out[~binds], weights[~binds])  # untouched where none binds
    # without an estimate: plain water-filling, every UAV up to its range
    plain = masked_allocation(range_filled(weights, flying, obs), flying) * d[:, None]
    np.testing.assert_allclose(np.minimum(plain, RANGE)[binds].sum(axis=1),
                               np.minimum(d[binds], 4 * RANGE), rtol=1e-9)  # fmt: skip
    assert LIFE_MARGIN == 0.5


@pytest.mark.parametrize(
    ("name", "scenario"),
    [
        ("wear_aware+life10", "maintenance"),
        ("stagger+rtf", "maintenance"),
        ("equal+life10", "maintenance"),
        ("rollout+life10", "maintenance"),  # the planner's decision, not its base rule's
        ("wear_aware+life10", "repair"),  # requests are ignored there: the UAV flies
    ],
)
def test_the_wear_filter_is_told_what_each_uav_flew(name, scenario):
    """Each part's recorded distance is what the simulator flew it: the hover motors the UAV's
    hover distance, the pusher its cruise distance, both capped at the range."""
    policy = make_fleet_policy(name)
    params = scenario_params(scenario, max_cycles=60, uav_range=RANGE)
    layout = MaintainedFleets(4, params).layout

    def check(obs, out):
        assert policy.wear_filter is not None, name
        state = policy.wear_filter.filter_state()
        assert state is not None
        flown = state["flown"][out.active]
        want = np.where(layout.is_hover, out.hover[..., None], out.cruise[..., None])[out.active]
        np.testing.assert_allclose(flown, want, rtol=TOL, atol=TOL)

    capped, _ = fly_episodes(policy, params, check=check)
    assert capped > 10, f"the cap bound in {capped} missions only: the test checks little"


class RangeBlind(FleetPolicy):
    """``wear_aware+life10`` as it flew before the range-aware allocation: its weights as they
    are (the simulator drops what is beyond a UAV's range), and the filter told every UAV flew
    its whole share."""

    def __init__(self) -> None:
        self.rule = make_fleet_policy("wear_aware+life10")

    def reset(self, batch: int, n_uavs: int) -> None:
        self.rule.reset(batch, n_uavs)

    def act(self, obs):
        weights, maintain = self.rule.decide(obs)
        share = masked_allocation(weights, obs.up & ~maintain)
        self.rule.wear_filter.record(share * (obs.hover + obs.cruise)[:, None], obs)
        return weights, maintain


def test_the_range_aware_wear_aware_returns_more_than_the_range_blind_one():
    """Paired episodes at 4 UAVs of range 40: the distance no longer lost is worth more than the
    wear it costs (a UAV near its end of life, e.g. one waiting for the hangar's one slot, is
    held at LIFE_MARGIN of its estimated life instead of flying the others' excess)."""
    res = evaluate_availability(
        {"aware": make_fleet_policy("wear_aware+life10"), "blind": RangeBlind()},
        4, scenario_params("maintenance", uav_range=RANGE), episodes=200, seed=0,
    )  # fmt: skip
    d = paired(res["aware"], res["blind"])
    assert d.ci95[0] > 0, d


@pytest.mark.parametrize(
    ("shares", "cap", "want"),
    [  # found by hypothesis in CI: subnormal shares overflowed the common factor to inf
        ([1.0, 2.22285101e-311, 2.22285101e-311], 0.5, [0.5, 0.25, 0.25]),
        ([1.0, 5e-324, 5e-324], 0.5, [0.5, 0.25, 0.25]),
    ],
)
def test_water_fill_with_subnormal_shares(shares, cap, want):
    out = water_fill(np.array([shares]), np.array([[cap]]))
    np.testing.assert_allclose(out[0], want, rtol=1e-12)
