"""Allocator observation features: layout, non-privileged memory, per-slot resets."""

from __future__ import annotations

import numpy as np
import pytest

from allocator.features import FeatureConfig, FleetFeatures
from baselines.registry import make_policy
from uav_fleet_env.core import FleetSimulator, episode_seeds
from uav_fleet_env.observation import fleet_observation


def _sim(n_uavs: int, batch: int = 3) -> FleetSimulator:
    sim = FleetSimulator(n_uavs)
    sim.reset(episode_seeds(0, batch))
    return sim


@pytest.mark.parametrize("kind", ["state", "wear_rate", "prognostic"])
@pytest.mark.parametrize("n_uavs", [2, 5])
def test_layout_starts_with_the_state_and_has_the_declared_size(kind, n_uavs):
    sim = _sim(n_uavs)
    cfg = FeatureConfig(n_uavs=n_uavs, kind=kind, action="direct")
    feats = FleetFeatures(cfg)
    obs = fleet_observation(sim, privileged=False)
    feats.reset(obs)
    x = feats.observe(obs)
    assert x.shape == (3, cfg.obs_dim) and x.dtype == np.float32 and np.isfinite(x).all()
    np.testing.assert_array_equal(x[:, : obs.state().shape[1]], obs.state())


def test_prognostic_shares_follow_the_wear_aware_filter():
    """The prognostic capacity shares are wear_aware's (no lookahead) when it flies them."""
    sim = _sim(4)
    feats = FleetFeatures(FeatureConfig(n_uavs=4, kind="prognostic", action="direct"))
    reference = make_policy("wear_aware", lookahead_weight=0.0)
    reference.reset(3, 4)
    feats.reset(fleet_observation(sim, privileged=False))
    for _ in range(20):
        obs = fleet_observation(sim, privileged=False)
        x = feats.observe(obs)
        shares = x[:, -5:-1]
        expected = reference.act(obs)
        np.testing.assert_allclose(shares, expected, rtol=1e-5, atol=1e-6)
        feats.record(expected, obs.hover, obs.cruise)
        sim.step(expected)


def test_wear_rate_estimate_rises_after_onset():
    sim = FleetSimulator(1)
    sim.reset([3])
    feats = FleetFeatures(FeatureConfig(n_uavs=1, kind="wear_rate", action="direct"))
    feats.reset(fleet_observation(sim, privileged=False))
    first = None
    while not sim.done[0]:
        obs = fleet_observation(sim, privileged=False)
        x = feats.observe(obs)[0, 12:]
        first = x if first is None else first
        feats.record(np.ones((1, 1)), obs.hover, obs.cruise)
        sim.step(np.ones((1, 1)))
    np.testing.assert_allclose(first, 0.0, atol=1e-12)  # the prior: factor 1 at the start
    assert x.max() > 0.3  # near failure the observed rate is well above nominal


def test_unknown_feature_kind_raises():
    with pytest.raises(ValueError, match="feature kind"):
        FeatureConfig(n_uavs=2, kind="hidden_state")


@pytest.mark.parametrize("kind", ["wear_rate", "prognostic"])
def test_slot_reset_equals_a_fresh_episode(kind):
    alloc = np.array([0.5, 0.3, 0.2])
    cfg = FeatureConfig(n_uavs=3, kind=kind, action="direct")
    batch, feats = _sim(3, batch=2), FleetFeatures(cfg)
    feats.reset(fleet_observation(batch, privileged=False))
    for _ in range(12):
        obs = fleet_observation(batch, privileged=False)
        feats.observe(obs)
        feats.record(np.tile(alloc, (2, 1)), obs.hover, obs.cruise)
        batch.step(np.tile(alloc, (2, 1)))
    batch.reset_fleets([1], [123])
    feats.reset(fleet_observation(batch, privileged=False), np.array([1]))
    single, fresh = FleetSimulator(3), FleetFeatures(cfg)
    single.reset([123])
    fresh.reset(fleet_observation(single, privileged=False))
    for _ in range(12):
        ob, os_ = (
            fleet_observation(batch, privileged=False),
            fleet_observation(single, privileged=False),
        )
        np.testing.assert_allclose(feats.observe(ob)[1], fresh.observe(os_)[0], rtol=1e-6)
        feats.record(np.tile(alloc, (2, 1)), ob.hover, ob.cruise)
        fresh.record(alloc[None], os_.hover, os_.cruise)
        batch.step(np.tile(alloc, (2, 1)))
        single.step(alloc[None])


def test_residual_action_needs_prognostic_features_and_a_known_mode():
    with pytest.raises(ValueError, match="features must be 'prognostic'"):
        FeatureConfig(n_uavs=2, kind="state", action="residual")
    with pytest.raises(ValueError, match="action 'relative'"):
        FeatureConfig(n_uavs=2, action="relative")
    with pytest.raises(ValueError, match="prior 'oracle'"):
        FeatureConfig(n_uavs=2, action="residual", prior="oracle")


@pytest.mark.parametrize("prior", ["wear_aware", "wear_aware_tuned"])
def test_residual_uniform_action_flies_exactly_its_prior(prior):
    """The uniform action maps to the prior baseline's allocation, step after step."""
    sim = _sim(4)
    feats = FleetFeatures(FeatureConfig(n_uavs=4, action="residual", prior=prior))
    reference = make_policy(prior)
    reference.reset(3, 4)
    feats.reset(fleet_observation(sim, privileged=False))
    uniform = np.full((3, 4), 0.25, np.float32)
    for _ in range(20):
        obs = fleet_observation(sim, privileged=False)
        feats.observe(obs)
        alloc = feats.allocation(uniform)
        np.testing.assert_allclose(alloc, reference.act(obs), rtol=1e-12, atol=1e-12)
        feats.record(alloc, obs.hover, obs.cruise)
        sim.step(alloc)


def test_residual_action_reweights_the_prior_and_stays_on_the_simplex():
    sim = _sim(3)
    feats = FleetFeatures(FeatureConfig(n_uavs=3, action="residual"))
    obs = fleet_observation(sim, privileged=False)
    feats.reset(obs)
    feats.observe(obs)
    prior = feats.allocation(np.full((3, 3), 1 / 3))
    action = np.array([[0.6, 0.2, 0.2]] * 3)
    alloc = feats.allocation(action)
    np.testing.assert_allclose(alloc.sum(1), 1.0)
    expected = prior * action / (prior * action).sum(1, keepdims=True)
    np.testing.assert_allclose(alloc, expected)
    assert (alloc[:, 0] > prior[:, 0]).all()


def test_residual_allocation_before_any_observation_raises():
    feats = FleetFeatures(FeatureConfig(n_uavs=3, action="residual"))
    with pytest.raises(RuntimeError, match="observe"):
        feats.allocation(np.full((2, 3), 1 / 3))


@pytest.mark.parametrize("action", ["direct", "residual"])
def test_bad_actions_are_refused_not_mapped_to_an_allocation(action):
    feats = FleetFeatures(FeatureConfig(n_uavs=3, action=action))
    with pytest.raises(ValueError, match="finite"):
        feats.allocation(np.array([[0.5, np.nan, 0.5]]))
    with pytest.raises(ValueError, match="non-negative"):
        feats.allocation(np.array([[0.5, -0.1, 0.6]]))
    with pytest.raises(ValueError, match=r"shape \(B, 3\)"):
        feats.allocation(np.full((2, 4), 0.25))
