"""The PettingZoo env: PettingZoo's own conformance tests, and ours for the holes they leave."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    state_test,
)

from uav_fleet_env import uav_fleet_v0
from uav_fleet_env.core import FleetSimulator, episode_seeds

FLEET_SIZES = [1, 2, 4, 12, 32]


@pytest.mark.parametrize("n_uavs", FLEET_SIZES)
def test_pettingzoo_conformance(n_uavs):
    parallel_api_test(uav_fleet_v0.parallel_env(n_uavs=n_uavs), num_cycles=100)
    parallel_seed_test(lambda: uav_fleet_v0.parallel_env(n_uavs=n_uavs))
    api_test(uav_fleet_v0.env(n_uavs=n_uavs), num_cycles=100)
    state_test(uav_fleet_v0.env(n_uavs=n_uavs), uav_fleet_v0.parallel_env(n_uavs=n_uavs))


@pytest.mark.parametrize("n_uavs", [1, 4])
def test_pettingzoo_render(n_uavs, capsys):
    render_test(lambda render_mode=None: uav_fleet_v0.env(n_uavs=n_uavs, render_mode=render_mode))
    assert "pB" in capsys.readouterr().out  # human mode prints the table


def test_pettingzoo_max_cycles():
    max_cycles_test(uav_fleet_v0)


def _rollout(env, seed, action_seed=0, steps=10_000):
    """Seeded random weights until the episode ends; every output recorded."""
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos, env.state())]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: rng.random(1).astype(np.float32) for a in env.agents}
        out = env.step(actions)
        trace.append((*out, env.state()))
    return trace


def _assert_same(x, y):
    if isinstance(x, dict):
        assert x.keys() == y.keys()
        for k in x:
            _assert_same(x[k], y[k])
    elif isinstance(x, tuple | list):
        assert len(x) == len(y)
        for a, b in zip(x, y, strict=True):
            _assert_same(a, b)
    else:
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("n_uavs", [1, 4, 12])
def test_full_episode_determinism_including_reset(n_uavs):
    a = _rollout(uav_fleet_v0.parallel_env(n_uavs=n_uavs), seed=42)
    b = _rollout(uav_fleet_v0.parallel_env(n_uavs=n_uavs), seed=42)
    assert len(a) > 5
    _assert_same(a, b)
    c = _rollout(uav_fleet_v0.parallel_env(n_uavs=n_uavs), seed=43)
    assert not np.array_equal(a[0][0]["uav_0"], c[0][0]["uav_0"]), "different seeds, same fleet"


def test_unseeded_resets_continue_deterministically():
    def episodes(env):
        env.reset(seed=5)
        return [env.reset()[0]["uav_0"] for _ in range(3)]

    e1 = episodes(uav_fleet_v0.parallel_env())
    e2 = episodes(uav_fleet_v0.parallel_env())
    _assert_same(e1, e2)
    assert not np.array_equal(e1[0], e1[1])


@pytest.mark.parametrize("n_uavs", FLEET_SIZES)
@pytest.mark.parametrize("observe_fleet", [False, True])
def test_observations_and_state_in_their_spaces_every_step(n_uavs, observe_fleet):
    env = uav_fleet_v0.parallel_env(n_uavs=n_uavs, observe_fleet=observe_fleet, max_distance=100)
    for step in _rollout(env, seed=1):
        obs = step[0]
        state = step[-1]
        for agent, o in obs.items():
            space = env.observation_space(agent)
            assert o.dtype == space.dtype and space.contains(o), (agent, o)
        assert env.state_space.contains(state)
        for t in step[2:4] if len(step) > 3 else ():
            assert all(type(v) is bool for v in t.values())


def test_info_keys_identical_at_reset_and_every_step():
    trace = _rollout(uav_fleet_v0.parallel_env(n_uavs=3), seed=2)
    keys = {a: set(i) for a, i in trace[0][1].items()}
    for step in trace[1:]:
        assert {a: set(i) for a, i in step[4].items()} == keys


def test_spaces_are_one_object_per_agent():
    env = uav_fleet_v0.parallel_env(n_uavs=3)
    assert env.observation_space("uav_1") is env.observation_space("uav_1")
    assert env.action_space("uav_1") is not env.action_space("uav_2")


def test_pickle_round_trip_mid_episode():
    env = uav_fleet_v0.parallel_env(n_uavs=4)
    env.reset(seed=9)
    acts = {a: np.array([0.5], np.float32) for a in env.agents}
    for _ in range(5):
        env.step(acts)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        _assert_same(env.step(acts), clone.step(acts))


def test_env_episode_equals_batched_harness_episode():
    seeds = episode_seeds(11, 3)
    sim = FleetSimulator(4)
    sim.reset(seeds)
    env = uav_fleet_v0.parallel_env(n_uavs=4)
    env.reset(seed=seeds[2])
    alloc = np.array([0.4, 0.3, 0.2, 0.1])
    while env.agents:
        env.step({a: [w] for a, w in zip(env.agents, alloc, strict=True)})
        sim.step(np.tile(alloc, (3, 1)))
        np.testing.assert_allclose(env.sim.health[0], sim.health[2], rtol=1e-13, atol=1e-15)
    assert env.num_moves == sim.missions_flown[2]


def test_rewards_and_infos_follow_the_allocation():
    env = uav_fleet_v0.parallel_env(n_uavs=2)
    obs, _ = env.reset(seed=0)
    d = env.sim.mission_distance[0]
    p = env.sim.cruise_fraction[0]
    np.testing.assert_allclose(obs["uav_0"][-2:], [d * (1 - p) / 200, d * p / 200], rtol=1e-6)
    _, rew, terms, truncs, infos = env.step({"uav_0": [0.0], "uav_1": [0.0]})  # equal split
    assert rew == {"uav_0": d, "uav_1": d} and not any(terms.values()) and not any(truncs.values())
    assert infos["uav_0"]["share"] == 0.5
    np.testing.assert_allclose(infos["uav_1"]["hover_distance"], 0.5 * d * (1 - p))
    np.testing.assert_allclose(infos["uav_1"]["cruise_distance"], 0.5 * d * p)


def test_termination_on_failure_keeps_negative_health_in_info():
    env = uav_fleet_v0.parallel_env(n_uavs=2)
    env.reset(seed=3)
    rewards = []
    while env.agents:
        _, rew, terms, truncs, infos = env.step({"uav_0": [1.0], "uav_1": [0.0]})
        rewards.append(rew["uav_0"])
    assert all(terms.values()) and not any(truncs.values())
    assert rewards[-1] == 0.0 and all(r > 0 for r in rewards[:-1] if r)
    assert infos["uav_0"]["health"].min() < 0 and infos["uav_0"]["failed_component"] >= 0
    assert infos["uav_1"]["failed_component"] == -1
    assert env.step({}) == ({}, {}, {}, {}, {})


def test_truncation_at_max_cycles():
    env = uav_fleet_v0.parallel_env(n_uavs=4, max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terms, truncs, _ = env.step({a: [1.0] for a in env.agents})
    assert all(truncs.values()) and not any(terms.values()) and env.agents == []


# -- bad input ---------------------------------------------------------------------------------


@pytest.fixture
def live_env():
    env = uav_fleet_v0.parallel_env(n_uavs=3)
    env.reset(seed=0)
    return env


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"uav_0": [float("nan")], "uav_1": [1.0], "uav_2": [1.0]}, "uav_0.*NaN"),
        ({"uav_0": [1.0], "uav_1": [float("inf")], "uav_2": [1.0]}, "uav_1.*inf"),
        ({"uav_0": [1.0], "uav_1": [1.0], "uav_2": [-0.1]}, "uav_2.*negative"),
        ({"uav_0": [1.0, 2.0], "uav_1": [1.0], "uav_2": [1.0]}, "uav_0.*shape"),
        ({"uav_0": [1.0], "uav_1": [1.0]}, "missing.*uav_2"),
        ({"uav_0": [1.0], "uav_1": [1.0], "uav_2": [1.0], "uav_9": [1.0]}, "unknown.*uav_9"),
        ({"uav_0": "a lot", "uav_1": [1.0], "uav_2": [1.0]}, "numbers"),
    ],
)
def test_bad_actions_raise_naming_the_problem(live_env, bad, match):
    with pytest.raises(ValueError, match=match):
        live_env.step(bad)


def test_step_before_reset_and_after_end():
    env = uav_fleet_v0.parallel_env(n_uavs=2, max_cycles=1)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({"uav_0": [1.0], "uav_1": [1.0]})
    with pytest.raises(RuntimeError, match="before reset"):
        env.state()
    env.reset(seed=0)
    env.step({"uav_0": [1.0], "uav_1": [1.0]})
    with pytest.raises(ValueError, match="episode has ended"):
        env.step({"uav_0": [1.0], "uav_1": [1.0]})
    assert env.step({}) == ({}, {}, {}, {}, {})


def test_unknown_agent_in_space_lookup():
    env = uav_fleet_v0.parallel_env(n_uavs=2)
    with pytest.raises(KeyError, match="uav_7"):
        env.observation_space("uav_7")


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"n_uav": 8}, TypeError, "n_uav.*did you mean 'n_uavs'"),
        ({"n_uavs": 0}, ValueError, "n_uavs"),
        ({"n_uavs": 2.5}, ValueError, "n_uavs"),
        ({"max_cycles": 0}, ValueError, "max_cycles"),
        ({"max_distance": -10}, ValueError, "max_distance"),
        ({"mission": {"min_distance": 300.0}}, ValueError, "inverted"),
        ({"degradation": {"onset_threshold_range": (0.6, 0.4)}}, ValueError, "inverted"),
        ({"degradation": {"severity": 1.0}}, TypeError, "unknown field"),
        ({"render_mode": "video"}, ValueError, "render_mode"),
        ({"n_hover_motors": 0}, ValueError, "n_hover_motors"),
    ],
)
def test_invalid_configuration_raises(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        uav_fleet_v0.parallel_env(**kwargs)


def test_hover_motor_count_changes_layout():
    env = uav_fleet_v0.parallel_env(n_uavs=2, n_hover_motors=6)
    obs, _ = env.reset(seed=0)
    assert obs["uav_0"].shape == (16,) and env.state().shape == (30,)
    assert env.component_names[-2:] == ("pusher_bearing", "pusher_coil")


def test_registered_with_pettingzoo():
    import pettingzoo

    if not hasattr(pettingzoo, "make"):
        pytest.skip("pettingzoo < 1.27 has no registry; import uav_fleet_v0 directly")
    import uav_fleet_env  # noqa: F401  (registers)

    env = pettingzoo.make("parallel", "uav_fleet/UAVFleet-v0", n_uavs=3)
    assert env.unwrapped.n_uavs == 3 if hasattr(env, "unwrapped") else env.n_uavs == 3
