"""The PettingZoo env: PettingZoo's own conformance tests, and ours for the holes they leave."""

from __future__ import annotations

import pickle
from fractions import Fraction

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
from uav_fleet_env.core.params import MAX_DISTANCE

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
        ({"uav_0": [1.0], "uav_1": [], "uav_2": [1.0]}, "uav_1.*shape"),
        ({"uav_0": [1.0], "uav_1": [1.0], "uav_2": [[1.0], [2.0, 3.0]]}, "uav_2.*one number"),
        ({"uav_0": 10**400, "uav_1": [1.0], "uav_2": [1.0]}, "uav_0.*float64"),
    ],
)
def test_bad_actions_raise_naming_the_problem(live_env, bad, match):
    with pytest.raises(ValueError, match=match):
        live_env.step(bad)


@pytest.mark.parametrize(
    "value", ["a lot", "1.0", b"1", True, np.bool_(False), [True], 1 + 0j, np.array([1j]), None,
              [None], object(), {"w": 1.0}, np.array(["1"]), np.datetime64("2020")],
)  # fmt: skip
def test_actions_that_are_not_real_numbers_raise_type_error(live_env, value):
    with pytest.raises(TypeError, match=r"action of uav_1 .*expected a real number"):
        live_env.step({"uav_0": [1.0], "uav_1": value, "uav_2": [1.0]})
    assert live_env.num_moves == 0  # nothing was flown


@pytest.mark.parametrize("value", [Fraction(1, 2), [Fraction(1, 2)], [2**70]])
def test_other_real_numbers_are_read_as_their_float_as_v1_reads_them(live_env, value):
    # one reader for both tasks' agents (parallel_env.agent_action): a Fraction is a real number
    twin = uav_fleet_v0.parallel_env(n_uavs=3)
    twin.reset(seed=0)
    acts = {"uav_0": [1.0], "uav_2": [1.0]}
    got = live_env.step({**acts, "uav_1": value})
    want = twin.step({**acts, "uav_1": [float(np.asarray(value, dtype=object).reshape(-1)[0])]})
    assert got[4]["uav_1"]["share"] == want[4]["uav_1"]["share"]
    assert got[1] == want[1]


@pytest.mark.parametrize("actions", [[[1.0], [1.0], [1.0]], ([1.0],) * 3, None, 1.0, "uav_0"])
def test_step_takes_a_dict(live_env, actions):
    with pytest.raises(TypeError, match=r"step\(\) takes a dict \{agent: action\}"):
        live_env.step(actions)


def test_every_single_number_form_is_one_weight(live_env):
    """Scalars, (1,), (1, 1), any numeric dtype, mixed in one step: the same allocation."""
    forms = {"uav_0": 1.0, "uav_1": [1.0], "uav_2": np.array([[2]], dtype=np.int64)}
    _, _, _, _, infos = live_env.step(forms)
    assert [infos[a]["share"] for a in live_env.possible_agents] == [0.25, 0.25, 0.5]
    for dtype in (np.float16, np.float32, np.float64, np.int8, np.uint64, np.int64):
        acts = {
            a: np.array(w, dtype=dtype) for a, w in zip(live_env.agents, (1, 1, 2), strict=True)
        }
        _, _, _, _, infos = live_env.step(acts)
        assert [infos[a]["share"] for a in live_env.possible_agents] == [0.25, 0.25, 0.5]
    _, _, _, _, infos = live_env.step({"uav_0": 1, "uav_1": np.uint64(1), "uav_2": np.float32(2)})
    assert infos["uav_2"]["share"] == 0.5
    _, _, _, _, infos = live_env.step({"uav_0": 2**70, "uav_1": [2**70], "uav_2": [[2**71]]})
    assert [infos[a]["share"] for a in live_env.possible_agents] == [0.25, 0.25, 0.5]


@pytest.mark.parametrize("n_uavs", [2, 4, 12])
def test_huge_weights_still_wear_the_fleet(n_uavs):
    """Weights whose sum overflows used to give every UAV share 0: missions for free."""
    env = uav_fleet_v0.parallel_env(n_uavs=n_uavs)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({a: [4.5e307] for a in env.agents})
    assert [infos[a]["share"] for a in env.possible_agents] == [1.0 / n_uavs] * n_uavs
    assert infos["uav_0"]["hover_distance"] > 0
    _, _, _, _, infos = env.step({a: [1e308 if a == "uav_0" else 1.0] for a in env.agents})
    assert infos["uav_0"]["share"] == 1.0 and infos["uav_1"]["share"] < 1e-300
    missions = 2
    while env.agents:
        env.step({a: [np.finfo(float).max] for a in env.agents})
        missions += 1
    assert missions < 500  # the fleet wears out as under an equal split


@pytest.mark.parametrize("observe_fleet", [False, True])
def test_missions_at_the_distance_bound_end_the_episode_with_finite_state(observe_fleet):
    """One UAV flying whole missions of up to MAX_DISTANCE: NaN healths in 49 of 50 episodes
    before, 41 of them never terminating, observations outside their Box."""
    env = uav_fleet_v0.parallel_env(
        n_uavs=1, max_distance=MAX_DISTANCE, observe_fleet=observe_fleet
    )
    space = env.observation_space("uav_0")
    for seed in range(50):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            obs, _, terms, truncs, infos = env.step({"uav_0": [1.0]})
            assert np.isfinite(infos["uav_0"]["health"]).all()
            assert space.contains(obs["uav_0"]) and env.state_space.contains(env.state())
        assert terms["uav_0"] and not truncs["uav_0"]
        assert infos["uav_0"]["health"].min() < 0 and infos["uav_0"]["failed_component"] >= 0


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
        ({"n_uavs": None}, TypeError, "n_uavs"),
        ({"n_uavs": True}, TypeError, "n_uavs"),
        ({"n_uavs": "4"}, TypeError, "n_uavs"),
        ({"n_uavs": float("nan")}, ValueError, "n_uavs"),
        ({"n_uavs": 10**9}, ValueError, "n_uavs=1000000000 .*GiB"),
        ({"n_uavs": 5000, "observe_fleet": True}, ValueError, "n_uavs=5000 .*observe_fleet"),
        ({"max_cycles": "5"}, TypeError, "max_cycles"),
        ({"max_cycles": False}, TypeError, "max_cycles"),
        ({"max_cycles": float("inf")}, ValueError, "max_cycles"),
        ({"max_distance": "200"}, TypeError, "max_distance"),
        ({"max_distance": True}, TypeError, "max_distance"),
        ({"max_distance": 1e7}, ValueError, "MAX_DISTANCE"),
        ({"max_distance": float("nan")}, ValueError, "max_distance"),
        ({"observe_fleet": "no"}, TypeError, "observe_fleet"),
        ({"observe_fleet": 0}, TypeError, "observe_fleet"),
        ({"observe_fleet": None}, TypeError, "observe_fleet"),
        ({"n_hover_motors": True}, TypeError, "n_hover_motors"),
        ({"n_hover_motors": "4"}, TypeError, "n_hover_motors"),
        ({"n_hover_motors": 10**12}, ValueError, "n_hover_motors"),
        ({"mission": [200.0]}, TypeError, "mission"),
        ({"mission": {"max_distance": "200"}}, TypeError, "max_distance"),
        ({"mission": {1: 2}}, TypeError, "unknown field"),
        ({"degradation": {"wear_scale": None}}, TypeError, "wear_scale"),
        ({"degradation": {"coil_severity_range": (1.0, "2")}}, TypeError, "coil_severity_range"),
        ({"degradation": "default"}, TypeError, "degradation"),
    ],
)
def test_invalid_configuration_raises(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        uav_fleet_v0.parallel_env(**kwargs)


def test_numbers_of_any_numeric_type_configure_the_same_env():
    a = uav_fleet_v0.parallel_env(n_uavs=3, max_cycles=50, max_distance=150, n_hover_motors=4)
    b = uav_fleet_v0.parallel_env(
        n_uavs=np.int64(3), max_cycles=50.0, max_distance=np.float32(150), n_hover_motors=4.0,
        observe_fleet=np.bool_(False),
    )  # fmt: skip
    assert type(b.n_uavs) is int and type(b.max_cycles) is int and b.observe_fleet is False
    _assert_same(_rollout(a, seed=4), _rollout(b, seed=4))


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
