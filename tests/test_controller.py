"""The trained allocator as the centralized controller of the PettingZoo fleet."""

from __future__ import annotations

from pathlib import Path

import pytest

from allocator.policy import AllocatorPolicy, FleetController
from baselines.harness import evaluate
from uav_fleet_env import uav_fleet_v0
from uav_fleet_env.core import episode_seeds

PRETRAINED = Path(__file__).resolve().parents[1] / "allocator" / "pretrained"


def test_controller_on_the_parallel_env_flies_the_harness_episodes():
    """Reading only env.state(), the controller completes exactly the harness's missions."""
    checkpoint = PRETRAINED / "uav_fleet_v0-n4.pt"
    env = uav_fleet_v0.parallel_env(n_uavs=4, max_distance=200)
    controller = FleetController(checkpoint, env)
    flown = []
    for seed in episode_seeds(7, 6):
        env.reset(seed=seed)
        while env.agents:
            actions = controller(env)
            assert set(actions) == set(env.agents)
            env.step(actions)
        flown.append(env.num_moves - 1)  # num_moves counts the failing mission too
    policy = AllocatorPolicy.from_checkpoint(checkpoint)
    result = evaluate({"allocator": policy}, fleet_size=4, max_distance=200, episodes=6, seed=7)
    assert flown == result.metrics["allocator"].missions.tolist()
    other = uav_fleet_v0.parallel_env(n_uavs=4, max_distance=200)
    other.reset(seed=0)
    with pytest.raises(ValueError, match="another env"):
        controller(other)


def test_controller_rejects_another_fleet_or_mission_range():
    checkpoint = PRETRAINED / "uav_fleet_v0-n4.pt"
    with pytest.raises(ValueError, match="for 4 UAVs, the env has 8"):
        FleetController(checkpoint, uav_fleet_v0.parallel_env(n_uavs=8))
    with pytest.raises(ValueError, match=r"max_distance=200\.0, env has 100"):
        FleetController(checkpoint, uav_fleet_v0.parallel_env(n_uavs=4, max_distance=100))
    with pytest.raises(ValueError, match="4 hover motors, the env's have 6"):
        FleetController(checkpoint, uav_fleet_v0.parallel_env(n_uavs=4, n_hover_motors=6))
    with pytest.raises(ValueError, match="published degradation model"):
        FleetController(
            checkpoint, uav_fleet_v0.parallel_env(n_uavs=4, degradation={"wear_scale": 3e-4})
        )


def test_controller_before_reset_or_after_the_episode_says_reset_first():
    env = uav_fleet_v0.parallel_env(n_uavs=4, max_distance=200)
    controller = FleetController(PRETRAINED / "uav_fleet_v0-n4.pt", env)
    with pytest.raises(RuntimeError, match="reset the env first"):
        controller(env)
    env.reset(seed=3)
    while env.agents:
        env.step(controller(env))
    with pytest.raises(RuntimeError, match="episode has ended: reset the env first"):
        controller(env)
    env.reset(seed=3)
    assert set(controller(env)) == set(env.agents)
