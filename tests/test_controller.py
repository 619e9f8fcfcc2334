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
    result = evaluate({"allocator": policy}, n_uavs=4, max_distance=200, episodes=6, seed=7)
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


# -- pretrained allocators by name, from any working directory ------------------------------------
def test_from_pretrained_loads_by_name_from_another_directory(tmp_path, monkeypatch):
    """A user's script outside the clone loads the shipped allocators by name (package data)."""
    from allocator.pretrained import available

    monkeypatch.chdir(tmp_path)
    names = available()
    assert {f"uav_fleet_v0-n{n}{kind}" for n in (4, 8, 12) for kind in ("", "-direct")} <= set(
        names
    )
    assert names.index("uav_fleet_v0-n4") < names.index("uav_fleet_v0-n12")  # natural order
    env = uav_fleet_v0.parallel_env(n_uavs=4, max_distance=200)
    by_name = FleetController.from_pretrained("uav_fleet_v0-n4", env)
    by_file = FleetController(PRETRAINED / "uav_fleet_v0-n4.pt", env)
    env.reset(seed=5)
    while env.agents:  # the same allocator: the same allocations, mission for mission
        a, b = by_name(env), by_file(env)
        assert all((a[k] == b[k]).all() for k in a)
        env.step(a)
    policy = AllocatorPolicy.from_pretrained("uav_fleet_v0-n8.pt", n_uavs=8)  # .pt is fine
    assert policy.n_uavs == 8
    with pytest.raises(ValueError, match="not 4"):
        AllocatorPolicy.from_pretrained("uav_fleet_v0-n8", n_uavs=4)


@pytest.mark.parametrize(
    ("name", "suggested"),
    [("uav_fleet_v0-n5", "'uav_fleet_v0-n4'"), ("uav_fleet_v0_n4", "'uav_fleet_v0-n4'"),
     ("n4-direkt", None)],
)  # fmt: skip
def test_an_unknown_pretrained_name_lists_the_available_ones(name, suggested):
    from allocator.pretrained import available

    with pytest.raises(ValueError, match=f"no pretrained allocator named '{name}'") as err:
        AllocatorPolicy.from_pretrained(name)
    message = str(err.value)
    assert "available: " + ", ".join(available()) in message
    if suggested:
        assert "did you mean" in message and suggested in message
    with pytest.raises(ValueError, match="available: "):
        FleetController.from_pretrained(name, uav_fleet_v0.parallel_env(n_uavs=4))


def test_a_pretrained_name_given_as_a_missing_path_points_to_from_pretrained(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # allocator/pretrained/... is relative to the clone only
    with pytest.raises(FileNotFoundError, match=r"from_pretrained\('uav_fleet_v0-n4'\)"):
        AllocatorPolicy.from_checkpoint("allocator/pretrained/uav_fleet_v0-n4.pt")


def test_the_pretrained_readme_snippet_runs_from_another_directory(tmp_path, monkeypatch):
    import re

    text = (PRETRAINED / "README.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    monkeypatch.chdir(tmp_path)
    scope: dict = {"__name__": "pretrained_readme"}
    exec(compile(code, str(PRETRAINED / "README.md"), "exec"), scope)
    assert scope["policy"].n_uavs == 4
    # every file the README's table lists is a name from_pretrained knows
    listed = re.findall(r"^\| `(uav_fleet_v[01]-[^`]+)\.pt` \|", text, flags=re.M)
    assert sorted(listed) == sorted(scope["available"]())
