"""The ``prescriptive`` scenario (issue 29) through every ``uav_fleet_v1`` view: PettingZoo's and
Gymnasium's checks, the forecast as the last entries of the observations and the state, the
native vector env and the agent batch bit for bit the single envs across auto-resets, the demand
line of the frames, and bad demands refused by name."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test
from test_maintained_vector_env import (
    assert_info_row,
    assert_obs_row,
    random_actions,
    single_envs_reference,
)
from test_native_sb3_v1 import check_batch_against_parallel_envs, slot_actions

import uav_fleet_env  # noqa: F401  (registers the ids)
from uav_fleet_env import MaintainedFleetAllocationEnv, uav_fleet_v1
from uav_fleet_env.batched import AutoresetMode, MaintainedFleetAgentBatch
from uav_fleet_env.core.demand import DemandParams
from uav_fleet_env.core.maintenance import SCENARIOS

REPO = Path(__file__).resolve().parents[1]
ID = "uav_fleet/MaintainedFleetAllocation-v0"
DEMAND = SCENARIOS["prescriptive"].demand
assert DEMAND is not None
H = DEMAND.forecast
MAX_CYCLES = SCENARIOS["prescriptive"].max_cycles


def _policy(rng, agents):
    """Equal weights (the range cap makes every UAV fly its part), a few maintenance requests."""
    return {a: np.array([1.0, float(rng.random() < 0.05)], np.float32) for a in agents}


# -- PettingZoo and Gymnasium ------------------------------------------------------------------
@pytest.mark.parametrize("n_uavs", [4, 8])
def test_pettingzoo_api_and_seed_tests(n_uavs):
    env = uav_fleet_v1.parallel_env(scenario="prescriptive", n_uavs=n_uavs)
    c = env.sim.n_components
    assert env.observation_space("uav_0").shape == (c + 7 + H,)
    assert env.state_space.shape == (n_uavs * (c + 2) + 5 + H,)
    assert env.sim.uav_range == DEMAND.fleet_range / n_uavs
    for i, agent in enumerate(env.possible_agents):  # the API test samples actions from these
        env.action_space(agent).seed(i)
    parallel_api_test(env, num_cycles=MAX_CYCLES + 10)  # (the whole episode)
    parallel_seed_test(lambda: uav_fleet_v1.parallel_env(scenario="prescriptive", n_uavs=n_uavs))
    # the demand is the episode seed's: another seed, other missions
    env.reset(seed=0)
    first = env.sim.forecast()
    env.reset(seed=0)
    assert env.sim.forecast().tobytes() == first.tobytes()
    env.reset(seed=1)
    assert not np.array_equal(env.sim.forecast(), first)


def test_gymnasium_check_env():
    env = MaintainedFleetAllocationEnv(scenario="prescriptive")
    assert env.observation_space.shape == (4 * (env.sim.n_components + 2) + 5 + H,)
    check_env(env, skip_render_check=True)
    made = gym.make(ID, scenario="prescriptive", n_uavs=8)
    assert made.observation_space.shape == (8 * 12 + 5 + H,)
    obs, _ = made.reset(seed=0)
    assert obs in made.observation_space


# -- the forecast in the observations and the state --------------------------------------------
@pytest.mark.parametrize("observe_fleet", [False, True])
@pytest.mark.parametrize("noise", [0.0, 1.5])
def test_forecast_entries_are_the_cores_forecast(observe_fleet, noise):
    """The last H entries of every observation and of the state are ``sim.forecast() /
    max_distance``, clipped to [0, 1], in float32; exact, the forecast is the missions to come."""
    env = uav_fleet_v1.parallel_env(
        scenario="prescriptive", observe_fleet=observe_fleet, demand={"forecast_noise": noise}
    )
    max_distance = env.sim.mission_params.max_distance
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    forecasts, distances, clipped = [], [], 0
    while env.agents:
        raw = env.sim.forecast()[0] / max_distance
        expected = np.clip(raw, 0.0, 1.0).astype(np.float32)
        clipped += int(np.count_nonzero(raw > 1.0))
        state = env.state()
        assert env.state_space.contains(state)
        assert state[-H:].tobytes() == expected.tobytes()
        for agent, o in obs.items():
            assert env.observation_space(agent).contains(o), agent
            assert o[-H:].tobytes() == expected.tobytes(), agent
        forecasts.append(env.sim.forecast()[0])
        obs, _, _, _, infos = env.step(_policy(rng, env.agents))
        distances.append(infos["uav_0"]["mission_distance"])
    distances = np.array(distances)
    assert len(distances) == MAX_CYCLES and distances.max() <= max_distance
    surge = distances > DEMAND.surge_threshold
    assert surge.any() and not surge.all(), "an episode of lulls and surges"
    if noise == 0.0:
        assert clipped == 0  # (a distance never exceeds max_distance)
        for t, forecast in enumerate(forecasts):  # mission t's forecast: missions t+1 .. t+H
            ahead = distances[t + 1 : t + 1 + H]
            assert forecast[: len(ahead)].tobytes() == ahead.tobytes(), t
    else:
        assert clipped > 0, "a noisy forecast passes max_distance: clipped to 1"


def test_without_demand_the_layout_is_maintenances():
    """``demand=None`` switches the scenario's demand off: no forecast entry, the mission
    generator's distances."""
    env = uav_fleet_v1.parallel_env(scenario="prescriptive", demand=None)
    ref = uav_fleet_v1.parallel_env(scenario="maintenance", uav_range=float("inf"))
    assert env.sim.forecast_length == 0 and env.sim.uav_range == float("inf")
    assert env.observation_space("uav_0") == ref.observation_space("uav_0")
    assert env.state_space == ref.state_space
    obs, _ = env.reset(seed=2)
    ref_obs, _ = ref.reset(seed=2)
    assert obs["uav_1"].tobytes() == ref_obs["uav_1"].tobytes()


# -- the batched views equal the single envs ---------------------------------------------------
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_env_slots_are_the_single_envs_across_an_auto_reset(mode):
    b, seed, kw = 4, 3, {"scenario": "prescriptive"}
    actions = random_actions(b, 4, MAX_CYCLES + 12, seed=1)
    first, steps = single_envs_reference(b, seed, actions, mode, kw)
    envs = gym.make_vec(ID, num_envs=b, autoreset_mode=mode.value, **kw)
    assert envs.single_observation_space.shape == (4 * 12 + 5 + H,)
    obs, infos = envs.reset(seed=seed)
    for j, (o, i) in enumerate(first):
        assert_obs_row(obs, j, o)
        assert_info_row(infos, j, i)
    ends = 0
    for t, rows in enumerate(steps):
        obs, rewards, terms, truncs, infos = envs.step(actions[t])
        for j, row in enumerate(rows):
            where = f"step {t} slot {j}"
            assert_obs_row(obs, j, row["obs"], where)
            assert rewards[j] == row["reward"], where
            assert terms[j] == row["term"] and truncs[j] == row["trunc"], where
            assert_info_row(infos, j, row["info"], where)
            if row["final"] is not None:
                assert_obs_row(infos["final_obs"], j, row["final"][0], where)
                assert_info_row(infos["final_info"], j, row["final"][1], where)
            ends += bool(row["term"] or row["trunc"])
    assert ends == b, "every slot goes through an auto-reset, then plays its next episode"
    envs.close()


def test_agent_batch_is_the_parallel_env():
    kw = {"scenario": "prescriptive", "n_uavs": 4}
    batch = MaintainedFleetAgentBatch(2, **kw)
    assert batch.observation_space == uav_fleet_v1.parallel_env(**kw).observation_space("uav_0")
    actions = slot_actions(2, 4, MAX_CYCLES + 5, seed=4)
    ends, lengths = check_batch_against_parallel_envs(batch, 2, 7, actions, kw)
    assert ends == 2 and lengths == {MAX_CYCLES}
    # from_parallel_env copies the demand (batch_config)
    env = uav_fleet_v1.parallel_env(
        scenario="prescriptive", max_cycles=20, demand=DemandParams(forecast=6, forecast_noise=0.3)
    )
    copy = MaintainedFleetAgentBatch.from_parallel_env(env, num_fleets=2)
    assert copy.params == env.params and copy.sim.forecast_length == 6
    assert copy.observation_space == env.observation_space("uav_0")
    obs, _ = copy.reset(seed=0)
    assert obs[5].tobytes() == env.reset(seed=1)[0]["uav_1"].tobytes()  # fleet 1, uav_1


# -- rendering ---------------------------------------------------------------------------------
def test_frames_show_the_upcoming_regime_and_the_next_forecast_surge():
    env = uav_fleet_v1.parallel_env(scenario="prescriptive", render_mode="ansi")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    kinds = set()
    for _ in range(120):
        line = env.render().splitlines()[1]
        surge = env.sim.mission_distance[0] > DEMAND.surge_threshold
        assert line.startswith(f"demand: upcoming {'surge' if surge else 'lull'} (surge: D > 130)")
        ahead = np.flatnonzero(env.sim.forecast()[0] > DEMAND.surge_threshold)
        if ahead.size:
            k = int(ahead[0]) + 1  # forecast entry i: the mission i + 1 after the upcoming one
            assert line.endswith(f"next forecast surge {k} mission{'s' if k > 1 else ''} later")
        else:
            assert line.endswith(f"no surge in the {H}-mission forecast")
        kinds.add((surge, bool(ahead.size)))
        env.step(_policy(rng, env.agents))
    assert len(kinds) >= 3, kinds
    plain = uav_fleet_v1.parallel_env(render_mode="ansi")
    plain.reset(seed=0)
    assert "demand" not in plain.render()
    frames = []
    for scenario in ("prescriptive", "maintenance"):
        picture = uav_fleet_v1.parallel_env(scenario=scenario, render_mode="rgb_array")
        picture.reset(seed=0)
        frames.append(picture.render())
    assert frames[0].shape == frames[1].shape  # (the frame keeps its size)


# -- bad input ---------------------------------------------------------------------------------
VIEWS = {
    "parallel_env": uav_fleet_v1.parallel_env,
    "gym.make": lambda **kw: gym.make(ID, **kw),
    "gym.make_vec": lambda **kw: gym.make_vec(ID, num_envs=2, **kw),
    "agent_batch": lambda **kw: MaintainedFleetAgentBatch(2, **kw),
}
BAD_DEMANDS = [
    ({"forecast": 400}, ValueError, r"forecast=400 missions is beyond the horizon max_cycles=300"),
    ({"lull_distance": (70, 30)}, ValueError, r"lull_distance is inverted"),
    ({"forecast_noise": -0.1}, ValueError, r"forecast_noise=-0.1 must be >= 0"),
    ({"surge_distance": (50, 60)}, ValueError, r"surge_distance=\(50.0, 60.0\) must lie above"),
    ({"nope": 1}, TypeError, r"demand: unknown field\(s\) \['nope'\]"),
    (
        {"surge_distance": (190, 300)},
        ValueError,
        r"surge_distance=\(190.0, 300.0\) reaches beyond max_distance=200.0",
    ),
    ("lulls", TypeError, "demand must be a DemandParams, a dict or None, got str"),
]


@pytest.mark.parametrize("view", VIEWS.values(), ids=VIEWS)
@pytest.mark.parametrize("demand, exc, match", BAD_DEMANDS)
def test_bad_demand_is_refused_naming_the_field(view, demand, exc, match):
    with pytest.raises(exc, match=match):
        view(scenario="prescriptive", demand=demand)


@pytest.mark.parametrize("view", VIEWS.values(), ids=VIEWS)
def test_surges_beyond_max_distance_are_refused_naming_both(view):
    with pytest.raises(ValueError, match=r"surge_distance=\(190.0, 200.0\) .* max_distance=150"):
        view(scenario="prescriptive", max_distance=150.0)
    with pytest.raises(ValueError, match=r"forecast=30 missions is beyond .* max_cycles=20"):
        view(scenario="prescriptive", max_cycles=20)
    view(scenario="prescriptive", max_distance=300.0, demand={"surge_distance": (190, 300)})


def test_a_long_horizon_with_demand_is_refused_by_name_or_runs():
    pytest.importorskip("resource")  # (the child sets the limit: this process keeps its own)
    code = textwrap.dedent(
        """
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))  # (a guard, not a size)
        from uav_fleet_env import uav_fleet_v1
        try:
            env = uav_fleet_v1.parallel_env(scenario="prescriptive", max_cycles=10**12)
        except ValueError as err:
            print("refused" if "max_cycles" in str(err) else f"unnamed: {err}")
        else:
            try:
                env.reset(seed=0)
                env.step({a: [1.0, 0.0] for a in env.agents})
                print("ran")
            except MemoryError:
                print("MemoryError")
        """
    )
    path = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": path},
    )
    assert out.stdout.strip() in ("refused", "ran"), (out.stdout, out.stderr[-500:])
