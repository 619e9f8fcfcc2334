"""The centralized Gymnasium view: Gymnasium's checker, and equality with the PettingZoo env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uav_fleet_env  # noqa: F401  (registers the ids)
from uav_fleet_env import UAVFleetAllocationEnv, uav_fleet_v0


@pytest.mark.parametrize("n_uavs", [1, 2, 4, 12, 32])
def test_gymnasium_check_env(n_uavs):
    check_env(UAVFleetAllocationEnv(n_uavs=n_uavs), skip_render_check=True)


def test_registered_id_makes_the_env():
    env = gym.make("uav_fleet/UAVFleetAllocation-v0", n_uavs=5, max_distance=100)
    obs, info = env.reset(seed=0)
    assert obs.shape == (52,) and info["health"].shape == (5, 10)


def test_same_core_as_the_pettingzoo_env():
    """Same seed and allocation: identical state, reward and termination at every step."""
    central = UAVFleetAllocationEnv(n_uavs=3)
    multi = uav_fleet_v0.parallel_env(n_uavs=3)
    obs, _ = central.reset(seed=21)
    multi.reset(seed=21)
    np.testing.assert_array_equal(obs, multi.state())
    rng = np.random.default_rng(0)
    done = False
    while not done:
        w = rng.random(3)
        obs, r, term, trunc, info = central.step(w)
        _, rewards, terms, _, infos = multi.step({f"uav_{i}": [w[i]] for i in range(3)})
        np.testing.assert_array_equal(obs, multi.state())
        assert r == rewards["uav_0"] and term == terms["uav_0"]
        np.testing.assert_array_equal(info["health"][1], infos["uav_1"]["health"])
        done = term or trunc
    assert term


def test_info_keys_same_at_reset_and_step():
    env = UAVFleetAllocationEnv(n_uavs=2)
    _, info0 = env.reset(seed=0)
    _, _, _, _, info1 = env.step(np.array([0.3, 0.7], np.float32))
    assert info0.keys() == info1.keys()


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([np.nan, 1.0]), "NaN"),
        (np.array([1.0, -1.0]), "negative"),
        (np.array([1.0, 1.0, 1.0]), "shape"),
        (np.array([[1.0, 1.0]]), "shape"),
    ],
)
def test_bad_actions_raise(action, match):
    env = UAVFleetAllocationEnv(n_uavs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


@pytest.mark.parametrize(
    "action, exc, match",
    [
        (["1.0", "1.0"], TypeError, "real share weights"),
        (np.array([b"1", b"2"]), TypeError, "real share weights"),
        (np.array([1 + 0j, 1.0]), TypeError, "real share weights"),
        (np.array([True, False]), TypeError, "real share weights"),
        (np.array([1.0, None]), TypeError, "real share weights"),
        (None, TypeError, "real share weights"),
        ("ab", TypeError, "real share weights"),
        ([[1.0], [1.0, 2.0]], ValueError, "share weights"),
        (1.0, ValueError, "shape"),
        (np.ones((2, 1)), ValueError, "shape"),
        (np.array([np.inf, 1.0]), ValueError, "inf"),
    ],
)
def test_actions_that_are_not_share_weights_raise_naming_the_action(action, exc, match):
    env = UAVFleetAllocationEnv(n_uavs=2)
    env.reset(seed=0)
    with pytest.raises(exc, match=match):
        env.step(action)
    assert env.num_moves == 0


def test_any_numeric_dtype_is_a_weight_vector():
    env = UAVFleetAllocationEnv(n_uavs=2)
    env.reset(seed=0)
    for action in ([1, 3], np.array([1, 3], np.uint8), np.array([1, 3], np.float16), (1.0, 3.0)):
        _, _, _, _, info = env.step(action)
        np.testing.assert_array_equal(info["allocation"], [0.25, 0.75])


@pytest.mark.parametrize("n_uavs", [2, 4, 7])
def test_huge_weights_still_wear_the_fleet(n_uavs):
    """Weights whose sum overflows used to give an all-zero allocation: missions for free."""
    env = UAVFleetAllocationEnv(n_uavs=n_uavs)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.full(n_uavs, 4.5e307))
    np.testing.assert_array_equal(info["allocation"], np.full(n_uavs, 1.0 / n_uavs))
    assert (info["hover_distance"] > 0).all()
    _, _, _, _, info = env.step(np.array([1e308] + [1.0] * (n_uavs - 1)))
    assert info["allocation"][0] == 1.0 and info["allocation"].sum() == 1.0
    missions, done = 2, False
    while not done:
        *_, term, trunc, _ = env.step(np.full(n_uavs, np.finfo(np.float32).max, np.float32))
        missions, done = missions + 1, term or trunc
    assert term and missions < 500


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"n_uavs": None}, TypeError, "n_uavs"),
        ({"n_uavs": 10**9}, ValueError, "n_uavs.*GiB"),
        ({"max_cycles": True}, TypeError, "max_cycles"),
        ({"max_distance": "200"}, TypeError, "max_distance"),
        ({"max_distance": 2e6}, ValueError, "MAX_DISTANCE"),
        ({"n_hover_motors": None}, TypeError, "n_hover_motors"),
    ],
)
def test_invalid_configuration_raises(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        UAVFleetAllocationEnv(**kwargs)


def test_missions_at_the_distance_bound_end_the_episode_with_finite_state():
    env = UAVFleetAllocationEnv(n_uavs=1, max_distance=1e6)
    for seed in range(30):
        env.reset(seed=seed)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(np.ones(1))
            assert np.isfinite(info["health"]).all() and env.observation_space.contains(obs)
            done = term or trunc
        assert term


def test_step_outside_an_episode_raises():
    env = UAVFleetAllocationEnv(n_uavs=2, max_cycles=1)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.ones(2))
    env.reset(seed=0)
    env.step(np.ones(2))
    with pytest.raises(RuntimeError, match="ended"):
        env.step(np.ones(2))


def test_render_modes():
    env = UAVFleetAllocationEnv(n_uavs=2, render_mode="ansi")
    env.reset(seed=0)
    assert "uav" in env.render()
    env = UAVFleetAllocationEnv(n_uavs=2, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
