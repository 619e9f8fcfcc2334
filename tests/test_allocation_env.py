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
