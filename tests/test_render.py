"""``rgb_array`` frames: v1's show each UAV's status, v0's are as before."""

from __future__ import annotations

import hashlib

import matplotlib
import numpy as np
import pytest

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.render import rgb_array

# sha256 of the v0 frame below, drawn by render.py before v1's frame showed statuses; the
# pixels depend on matplotlib's version (its fonts and rasteriser)
V0_FRAME_SHA256 = "232b5622e212cf2dd9e95e8469625f9f2adcef28c00d5d86dc8438bfaaf955b6"
V0_FRAME_MATPLOTLIB = "3.11.2"


def test_v0_frame_is_unchanged():
    env = uav_fleet_v0.parallel_env(n_uavs=4, render_mode="rgb_array")
    env.reset(seed=3)
    for _ in range(5):
        env.step({a: np.array([1.0], dtype=np.float32) for a in env.agents})
    frame = env.render()
    assert frame.shape == (192, 512, 3) and frame.dtype == np.uint8
    if matplotlib.__version__ != V0_FRAME_MATPLOTLIB:
        pytest.skip(f"the recorded frame is matplotlib {V0_FRAME_MATPLOTLIB}'s")
    assert hashlib.sha256(frame.tobytes()).hexdigest() == V0_FRAME_SHA256


def rows_that_differ(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.flatnonzero((a != b).any(axis=(1, 2)))


@pytest.mark.parametrize("agent_death", ["mask", "remove"])
def test_v1_frame_shows_maintenance_and_repair(agent_death):
    """uav_1 flies nearly everything until it fails (repair); uav_0 then asks for maintenance
    (two hangar slots, so both are in at once). Their rows differ from the frame of the same
    healths with every UAV up; a frame marking only uav_3 differs lower down."""
    env = uav_fleet_v1.parallel_env(
        n_uavs=4, scenario="maintenance", hangar_slots=2, agent_death=agent_death,
        render_mode="rgb_array",
    )  # fmt: skip
    env.reset(seed=0)
    first = env.render()
    for _ in range(100):
        repairing = "repair" in env.render("ansi").splitlines()[3]
        _, _, _, _, infos = env.step({
            a: np.array([10.0 if a == "uav_1" else 0.1, float(a == "uav_0" and repairing)],
                        dtype=np.float32)
            for a in env.agents
        })  # fmt: skip
        status = [line.split()[-2] for line in env.render("ansi").splitlines()[2:6]]
        if status[:2] == ["maint", "repair"]:
            break
    else:
        pytest.fail("no mission with uav_0 in maintenance and uav_1 in repair")
    frame = env.render()
    assert frame.shape == first.shape == (192, 512, 3) and frame.dtype == np.uint8
    # the same picture with every UAV up, and with only uav_3 down
    args = (env.sim.health[0], env.component_names, env.render("ansi").splitlines()[0])
    shares = [infos.get(a, {}).get("share", 0.0) for a in env.possible_agents]
    up = rgb_array(*args, ["up"] * 4, shares)
    only_3 = rgb_array(*args, ["up", "up", "up", "repair 9"], shares)
    marked = rows_that_differ(frame, up)
    assert marked.size > 0
    assert marked.max() < rows_that_differ(only_3, up).min()  # uav_0/1's rows, above uav_3's
