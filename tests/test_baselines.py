"""Allocation policies: valid simplices for any fleet, the behaviour each promises, the ceiling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from baselines.fluid import capacity_shares, lookahead_shares, remaining_distance, uav_capacity
from baselines.harness import evaluate
from baselines.oracle import OraclePolicy
from baselines.policy import StatePolicy
from baselines.registry import DEFAULT_POLICIES, POLICIES, make_policies, make_policy
from baselines.wear_filter import WearAwarePolicy, sharpen
from uav_fleet_env.core import (
    ComponentLayout,
    DegradationParams,
    FleetSimulator,
    MissionParams,
    episode_seeds,
    integrate_mission,
)
from uav_fleet_env.observation import FleetObservation, fleet_observation, fleet_state

FLEET_SIZES = (1, 2, 4, 12, 32)
LAYOUT = ComponentLayout()
C = LAYOUT.n_components


def obs_from_health(health: np.ndarray, hover: float = 60.0, cruise: float = 40.0):
    b = health.shape[0]
    return FleetObservation(
        health=health,
        hover=np.full(b, hover),
        cruise=np.full(b, cruise),
        active=np.ones(b, dtype=bool),
        mission=MissionParams(),
        layout=LAYOUT,
        degradation=DegradationParams(),
    )


def assert_simplex(a: np.ndarray, shape: tuple[int, int]) -> None:
    assert a.shape == shape
    assert np.isfinite(a).all()
    assert (a >= 0).all()
    np.testing.assert_allclose(a.sum(axis=1), 1.0, atol=1e-9)


@pytest.mark.parametrize("name", sorted(POLICIES))
@pytest.mark.parametrize("n", FLEET_SIZES)
def test_every_policy_returns_a_simplex_while_flying(name, n):
    sim = FleetSimulator(n)
    sim.reset(episode_seeds(3, 5))
    policy = make_policy(name)
    policy.reset(5, n)
    # Fly to the end of the shortest episode so done (frozen) fleets are seen too.
    for _ in range(400):
        a = policy.act(fleet_observation(sim, policy.privileged))
        assert_simplex(a, (5, n))
        sim.step(a)
        if sim.done.sum() >= 2:
            break
    assert sim.done.any()


@given(
    health=arrays(float, (3, 5, C), elements=st.floats(0.0, 1.0)),
    zero_rows=st.booleans(),
)
def test_health_policies_simplex_on_arbitrary_health(health, zero_rows):
    if zero_rows:
        health[0] = 0.0  # a fleet with everything at 0: the fallback must still be a simplex
    for name in ("equal", "proportional", "softmax_min"):
        assert_simplex(make_policy(name).act(obs_from_health(health)), (3, 5))


@pytest.mark.parametrize("n", FLEET_SIZES)
def test_equal_is_exactly_one_over_n(n):
    a = make_policy("equal").act(obs_from_health(np.random.default_rng(0).random((4, n, C))))
    assert np.array_equal(a, np.full((4, n), 1.0 / n))


def test_proportional_all_zero_falls_back_to_equal():
    a = make_policy("proportional").act(obs_from_health(np.zeros((2, 3, C))))
    assert np.array_equal(a, np.full((2, 3), 1.0 / 3))


@given(
    health=arrays(float, (1, 4, C), elements=st.floats(0.05, 1.0)),
    uav=st.integers(0, 3),
    boost=st.floats(0.01, 0.5),
)
def test_proportional_is_monotone_in_health(health, uav, boost):
    p = make_policy("proportional")
    before = p.act(obs_from_health(health))[0]
    better = health.copy()
    better[0, uav] = np.minimum(better[0, uav] + boost, 1.0)  # every component of one UAV
    after = p.act(obs_from_health(better))[0]
    others = np.arange(4) != uav
    assert after[uav] >= before[uav] - 1e-12
    assert (after[others] <= before[others] + 1e-12).all()
    # Exactly proportional to the weakest health, so strictly ordered as it is.
    weakest = health[0].min(axis=1)
    np.testing.assert_allclose(before, weakest / weakest.sum(), rtol=1e-12)


def test_softmax_min_is_nearly_equal_as_in_reference():
    """The paper's code's baseline: softmax of healths in [0, 1] hardly departs from 1/N."""
    health = np.ones((1, 2, C))
    health[0, 1] = 0.5
    a = make_policy("softmax_min").act(obs_from_health(health))[0]
    np.testing.assert_allclose(a, np.exp([1.0, 0.5]) / np.exp([1.0, 0.5]).sum())


def test_remaining_distance_is_exact_on_the_mean_path():
    """Flying the predicted distance without noise ends exactly at health 0."""
    rng = np.random.default_rng(0)
    shape = (200, C)
    health = rng.uniform(0.05, 1.0, shape)
    factor = rng.uniform(1.0, 3.0, shape)
    threshold = rng.uniform(0.45, 0.6, shape)
    log_sev = np.log(rng.uniform(1.004, 1.012, shape))
    wear_mean = np.full(C, 6e-4)
    log_pre = np.log(1.001)
    r = remaining_distance(health, factor, threshold, log_sev, wear_mean, log_pre)
    z = np.zeros((*shape, 2))
    no_var = np.zeros(C)
    for scale, sign in ((0.999, 1), (1.001, -1)):
        h, _, _ = integrate_mission(
            health, factor, threshold, log_sev, r * scale, z, wear_mean, no_var, log_pre
        )
        assert (np.sign(h) == sign).all()


def test_uav_capacity_is_weakest_hover_and_pusher_component():
    rem = np.arange(2 * C, dtype=float).reshape(1, 2, C)[..., ::-1].copy()
    hover, cruise = uav_capacity(rem, LAYOUT)
    np.testing.assert_array_equal(hover, rem[..., LAYOUT.is_hover].min(-1))
    np.testing.assert_array_equal(cruise, rem[..., ~LAYOUT.is_hover].min(-1))


def test_capacity_shares_equalise_failure_times():
    hover_cap = np.array([[100.0, 300.0, 50.0]])
    cruise_cap = np.array([[500.0, 150.0, 500.0]])
    h, c = np.array([60.0]), np.array([40.0])
    a = capacity_shares(hover_cap, cruise_cap, h, c)[0]
    copies = np.minimum(hover_cap / h, cruise_cap / c)[0]
    np.testing.assert_allclose(a, copies / copies.sum())
    time_to_fail = copies / a  # missions of this kind until each UAV fails
    np.testing.assert_allclose(time_to_fail, time_to_fail[0])


def test_lookahead_sends_hover_heavy_mission_to_spare_hover():
    """UAV 0 has spare hover capacity (its pusher binds): it takes most of a hover-heavy
    mission and little of a cruise-heavy one."""
    hover_cap = np.array([[400.0, 200.0]])
    cruise_cap = np.array([[200.0, 200.0]])
    heavy = lookahead_shares(hover_cap, cruise_cap, np.array([70.0]), np.array([30.0]), 0.5)
    light = lookahead_shares(hover_cap, cruise_cap, np.array([30.0]), np.array([70.0]), 0.5)
    assert heavy[0, 0] > 0.9
    assert light[0, 0] <= 0.5 + 1e-12


@given(
    caps=arrays(float, (2, 3, 4), elements=st.floats(0.0, 1e4)),
    hover=st.floats(0.0, 200.0),
    cruise=st.floats(0.0, 200.0),
)
def test_capacity_rules_always_give_a_simplex(caps, hover, cruise):
    h, c = np.full(3, hover), np.full(3, cruise)
    assert_simplex(capacity_shares(caps[0], caps[1], h, c), (3, 4))
    assert_simplex(lookahead_shares(caps[0], caps[1], h, c, 0.5), (3, 4))


def test_oracle_refuses_to_act_without_the_simulator():
    with pytest.raises(ValueError, match="privileged"):
        OraclePolicy().act(obs_from_health(np.ones((1, 2, C))))


def test_only_the_oracles_are_privileged():
    privileged = {n for n in POLICIES if make_policy(n).privileged}
    assert privileged == {"oracle", "oracle_proportional"}


def test_wear_aware_never_gets_the_simulator():
    sim = FleetSimulator(3)
    sim.reset([1])
    assert fleet_observation(sim, privileged=False).sim is None
    assert_simplex(WearAwarePolicy().act(fleet_observation(sim, False)), (1, 3))


def test_wear_aware_reset_forgets_the_episode():
    sim = FleetSimulator(4)
    p = make_policy("wear_aware")
    runs = []
    for _ in range(2):
        sim.reset(episode_seeds(5, 3))
        p.reset(3, 4)
        allocs = []
        for _ in range(30):
            allocs.append(p.act(fleet_observation(sim, False)))
            sim.step(allocs[-1])
        runs.append(np.stack(allocs))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_state_policy_sees_the_centralized_state_and_normalises_weights():
    sim = FleetSimulator(3)
    sim.reset(episode_seeds(0, 2))
    seen = []

    def fn(state):
        seen.append(state)
        return np.tile([2.0, 1.0, 1.0], (state.shape[0], 1))

    a = StatePolicy(fn, output="weights").act(fleet_observation(sim, False))
    np.testing.assert_allclose(a, np.tile([0.5, 0.25, 0.25], (2, 1)))
    expected = fleet_state(sim.health, sim.mission_hover, sim.mission_cruise, 200.0)
    np.testing.assert_array_equal(seen[0], expected)


def test_state_policy_rejects_bad_construction():
    with pytest.raises(TypeError, match="callable"):
        StatePolicy(42)
    with pytest.raises(ValueError, match="output"):
        StatePolicy(lambda s: s, output="logits")


def test_unknown_policy_name_is_a_clear_error():
    with pytest.raises(ValueError, match=r"unknown policy 'orcale'.*did you mean 'oracle'"):
        make_policy("orcale")
    with pytest.raises(ValueError, match="more than once"):
        make_policies(["equal", "equal"])
    assert set(DEFAULT_POLICIES) <= set(POLICIES)


def test_oracle_beats_equal_and_proportional_over_500_paired_episodes():
    r = evaluate(["equal", "proportional", "oracle"], 4, 200.0, episodes=500, seed=11)
    for vs in ("equal", "proportional"):
        lo, hi = r.paired("oracle", vs).ci95
        assert lo > 0, f"oracle - {vs}: 95 % interval [{lo:.3f}, {hi:.3f}] not above 0"


def test_wear_aware_beats_proportional_over_500_paired_episodes():
    r = evaluate(["proportional", "wear_aware"], 4, 200.0, episodes=500, seed=12)
    assert r.paired("wear_aware", "proportional").ci95[0] > 0


def test_sharpen_one_is_the_identity_and_above_one_favours_the_larger_shares():
    rng = np.random.default_rng(3)
    shares = rng.dirichlet(np.ones(5), size=50)
    assert sharpen(shares, 1.0) is shares
    sharp = sharpen(shares, 1.2)
    assert_simplex(sharp, shares.shape)
    # order kept, and the largest share grows while the smallest shrinks
    np.testing.assert_array_equal(np.argsort(sharp, 1), np.argsort(shares, 1))
    assert (sharp.max(1) > shares.max(1)).all() and (sharp.min(1) < shares.min(1)).all()


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_wear_aware_rejects_a_bad_sharpness(bad):
    with pytest.raises(ValueError, match="sharpness"):
        WearAwarePolicy(sharpness=bad)


def test_wear_aware_tuned_is_wear_aware_with_its_two_knobs():
    from baselines.wear_filter import TUNED_LOOKAHEAD_WEIGHT, TUNED_SHARPNESS

    tuned = make_policy("wear_aware_tuned")
    assert (tuned.name, tuned.lookahead_weight, tuned.sharpness) == (
        "wear_aware_tuned",
        TUNED_LOOKAHEAD_WEIGHT,
        TUNED_SHARPNESS,
    )
    assert not tuned.privileged and "wear_aware_tuned" in DEFAULT_POLICIES
    mine = WearAwarePolicy(TUNED_LOOKAHEAD_WEIGHT, TUNED_SHARPNESS)
    r = evaluate({"tuned": tuned, "mine": mine}, 3, 200.0, episodes=8, seed=4)
    np.testing.assert_array_equal(r.metrics["tuned"].missions, r.metrics["mine"].missions)


def test_wear_aware_tuned_beats_wear_aware_on_episodes_it_was_not_tuned_on():
    """Tuned on seed 1 (scripts/tune_wear_aware.py); the gain holds on other episodes."""
    r = evaluate(["wear_aware", "wear_aware_tuned"], 4, 200.0, episodes=1000, seed=12)
    assert r.paired("wear_aware_tuned", "wear_aware").ci95[0] > 0
