"""The centralized Gymnasium view of uav_fleet_v1: Gymnasium's checker, and equality bit for bit
with the ParallelEnv (agent_death="mask") it wraps."""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uav_fleet_env  # noqa: F401  (registers the ids)
from uav_fleet_env import MaintainedFleetAllocationEnv, uav_fleet_v1
from uav_fleet_env.batched import MaintainedFleetAllocationVectorEnv
from uav_fleet_env.maintained_allocation_env import TEAM_INFO_KEYS
from uav_fleet_env.observation import maintained_state
from uav_fleet_env.parallel_env import FleetParallelEnv

ID = "uav_fleet/MaintainedFleetAllocation-v0"
# Long missions and no range cap: failures within a few missions, so the one hangar slot is
# contended (queued repairs, refused requests) and the whole fleet is sometimes down.
BUSY = {"n_uavs": 3, "max_distance": 600.0, "uav_range": float("inf"), "max_cycles": 200}


def _random_action(rng, n, encoding="weight", p_request=0.2):
    share = rng.uniform(-6, 6, n) if encoding == "logit" else rng.random(n)
    return np.concatenate([share, (rng.random(n) < p_request).astype(float)]).astype(np.float32)


def _as_dict(action, n):
    return {f"uav_{i}": np.array([action[i], action[n + i]]) for i in range(n)}


def _assert_info_is_the_parallel_envs(info, infos):
    agents = list(infos)
    assert list(info) == list(infos[agents[0]])
    for key, value in info.items():
        if key in TEAM_INFO_KEYS:
            assert all(infos[a][key] == value for a in agents), key
            assert type(value) is type(infos[agents[0]][key]), key
        else:
            assert len(value) == len(agents), key
            for i, a in enumerate(agents):
                np.testing.assert_array_equal(value[i], infos[a][key], err_msg=key)


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")  # logits: [-5, 5]
@pytest.mark.parametrize("n_uavs", [1, 3])
@pytest.mark.parametrize("encoding", ["weight", "logit"])
def test_gymnasium_check_env(n_uavs, encoding):
    check_env(
        MaintainedFleetAllocationEnv(n_uavs=n_uavs, action_encoding=encoding),
        skip_render_check=True,
    )


def test_registered_id_makes_the_env():
    env = gym.make(ID, n_uavs=3)
    assert env.spec is not None and env.spec.id == ID
    obs, info = env.reset(seed=0)
    assert obs.shape == (3 * 12 + 5,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert env.action_space == gym.spaces.Box(0.0, 1.0, (6,), np.float32)
    assert info["health"].shape == (3, 10)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and isinstance(reward, float)
    assert not terminated and not truncated


def test_spaces_are_the_parallel_envs():
    env = MaintainedFleetAllocationEnv(n_uavs=5, scenario="repair", n_hover_motors=2)
    multi = uav_fleet_v1.parallel_env(n_uavs=5, scenario="repair", n_hover_motors=2)
    assert env.observation_space == multi.state_space
    assert env.observation_space.shape == (5 * (6 + 2) + 5,)
    logit = MaintainedFleetAllocationEnv(n_uavs=3, action_encoding="logit").action_space
    assert logit.shape == (6,) and logit.dtype == np.float32
    np.testing.assert_array_equal(logit.low, [-5, -5, -5, 0, 0, 0])
    np.testing.assert_array_equal(logit.high, [5, 5, 5, 1, 1, 1])


def test_arguments_are_v1s_without_observe_fleet_and_agent_death():
    # The single env is the vector env's slot: its arguments are the vector env's, without
    # the two it sets itself, and those are v1's without the two a flat action cannot mean.
    ours = inspect.signature(MaintainedFleetAllocationVectorEnv.__init__).parameters
    ours = {k: p for k, p in ours.items() if k not in ("num_envs", "autoreset_mode")}
    v1 = inspect.signature(FleetParallelEnv.__init__).parameters
    expected = [p for name, p in v1.items() if name not in ("task", "observe_fleet", "agent_death")]
    assert sorted((p.name, p.default) for p in ours.values()) == sorted(
        (p.name, p.default) for p in expected
    )
    for key in ("observe_fleet", "agent_death", "num_envs", "autoreset_mode"):
        with pytest.raises(TypeError, match=f"unknown keyword argument '{key}'"):
            MaintainedFleetAllocationEnv(n_uavs=3, **{key: None})


@pytest.mark.parametrize("encoding", ["weight", "logit"])
def test_same_episode_as_the_parallel_env_bit_for_bit(encoding):
    """A long random episode with failures, queued repairs, returns, maintenance and refusals:
    state, reward, flags and infos identical at every step."""
    central = MaintainedFleetAllocationEnv(**BUSY, action_encoding=encoding)
    multi = uav_fleet_v1.parallel_env(**BUSY, action_encoding=encoding, agent_death="mask")
    n = BUSY["n_uavs"]
    obs, info = central.reset(seed=5)
    _, infos = multi.reset(seed=5)
    np.testing.assert_array_equal(obs, multi.state())
    _assert_info_is_the_parallel_envs(info, infos)
    rng = np.random.default_rng(1)
    seen = dict.fromkeys(["failed", "returned", "maintenance_started", "maintenance_refused"], 0)
    nobody_up = queued = steps = 0
    done = False
    while not done:
        action = _random_action(rng, n, encoding)
        obs, reward, terminated, truncated, info = central.step(action)
        _, rewards, terms, truncs, infos = multi.step(_as_dict(action, n))
        np.testing.assert_array_equal(obs, multi.state())
        assert obs.dtype == np.float32
        assert all(r == reward for r in rewards.values())
        assert all(t is terminated for t in terms.values())
        assert all(t is truncated for t in truncs.values())
        _assert_info_is_the_parallel_envs(info, infos)
        for key in seen:
            seen[key] += int(info[key].sum())
        nobody_up += not info["up"].any()
        queued += info["queued_repairs"] > 0
        steps += 1
        done = terminated or truncated
    assert truncated and steps == BUSY["max_cycles"] and not multi.agents
    assert all(seen.values()) and nobody_up and queued, (seen, nobody_up, queued)


def test_same_seed_same_episode_and_unseeded_resets_continue():
    a, b = (MaintainedFleetAllocationEnv(**BUSY) for _ in range(2))
    multi = uav_fleet_v1.parallel_env(**BUSY, agent_death="mask")
    for seed in (3, None):
        obs_a, _ = a.reset(seed=seed)
        obs_b, _ = b.reset(seed=seed)
        multi.reset(seed=seed)
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(obs_a, multi.state())
        rng = np.random.default_rng(0)
        for _ in range(40):
            action = _random_action(rng, 3)
            out_a, out_b = a.step(action), b.step(action)
            multi.step(_as_dict(action, 3))
            np.testing.assert_array_equal(out_a[0], out_b[0])
            np.testing.assert_array_equal(out_a[0], multi.state())
            assert out_a[1:4] == out_b[1:4]
    different, _ = b.reset(seed=4)
    assert not np.array_equal(different, a.reset(seed=3)[0])


def test_a_down_uavs_action_is_ignored():
    envs = [MaintainedFleetAllocationEnv(**BUSY) for _ in range(2)]
    for env in envs:
        env.reset(seed=0)
    _, _, _, _, info = envs[0].step([1, 1, 1, 0, 1, 0])  # uav_1 to maintenance
    envs[1].step([1, 1, 1, 0, 1, 0])
    assert info["up"].tolist() == [True, False, True]
    _, _, _, _, a = envs[0].step([1, 0, 1, 0, 0, 0])
    _, _, _, _, b = envs[1].step([1, 1e9, 1, 0, 1, 0])  # a huge share, a request: ignored
    assert a["share"][1] == 0.0 and a["share"][0] == a["share"][2] == 0.5
    assert b["maintenance_requested"][1] and not b["maintenance_started"][1]
    for key in a.keys() - {"maintenance_requested"}:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_array_equal(maintained_state(envs[0].sim), maintained_state(envs[1].sim))


def test_any_real_dtype_is_an_action():
    env = MaintainedFleetAllocationEnv(n_uavs=2)
    env.reset(seed=0)
    forms = ([1, 3, 0, 0], np.array([1, 3, 0, 0], np.uint8), np.array([1, 3, 0, 0], np.float16))
    for action in (*forms, (1.0, 3.0, 0.0, 0.4)):
        _, _, _, _, info = env.step(action)
        np.testing.assert_array_equal(info["share"], [0.25, 0.75])
        assert not info["maintenance_requested"].any()


@pytest.mark.parametrize(
    "action, match",
    [
        ([1.0, np.nan, 1.0, 0, 0, 0], r"share weight for uav_1: nan is NaN"),
        ([1.0, 1.0, np.inf, 0, 0, 0], r"share weight for uav_2: inf is inf"),
        ([1.0, 1.0, -0.5, 0, 0, 0], r"share weight for uav_2: -0\.5 is negative"),
        ([1.0, 1.0, 1.0, 0, np.nan, 0], r"maintenance request of uav_1 is NaN"),
        ([1.0, 1.0, 1.0, 0, 0], r"shape \(5,\); expected \(6,\)"),
        (np.ones((2, 3)), r"shape \(2, 3\); expected \(6,\)"),
        (np.ones(3), r"shape \(3,\); expected \(6,\)"),
        ([[1.0], [1.0, 2.0]], r"expected \(6,\)"),
    ],
)
def test_bad_actions_raise_value_error_naming_it(action, match):
    env = MaintainedFleetAllocationEnv(n_uavs=3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    assert env.num_moves == 0


def test_a_down_uavs_pair_is_validated_before_it_is_ignored():
    env = MaintainedFleetAllocationEnv(**BUSY)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(BUSY["max_cycles"]):
        _, _, terminated, truncated, info = env.step(_random_action(rng, BUSY["n_uavs"]))
        assert not (terminated or truncated), "no UAV went down in a whole episode"
        if not info["up"].all():
            break
    down = int(np.flatnonzero(~info["up"])[0])
    action = np.ones(2 * BUSY["n_uavs"])
    action[down] = np.nan
    moves = env.num_moves
    with pytest.raises(ValueError, match=rf"share weight for uav_{down}: nan is NaN"):
        env.step(action)
    assert env.num_moves == moves


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
def test_stable_baselines3_check_env():
    checker = pytest.importorskip("stable_baselines3.common.env_checker")
    checker.check_env(MaintainedFleetAllocationEnv(n_uavs=3), warn=True)


@pytest.mark.parametrize(
    "action",
    [np.ones(6, bool), ["1"] * 6, np.ones(6, complex), [1.0] * 5 + [None], None, "abcdef"],
)
def test_actions_that_are_not_real_numbers_raise_type_error(action):
    env = MaintainedFleetAllocationEnv(n_uavs=3)
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"dtype .*expected real .*of shape \(6,\)"):
        env.step(action)
    assert env.num_moves == 0


def test_logit_encoding():
    env = MaintainedFleetAllocationEnv(n_uavs=3, action_encoding="logit")
    multi = uav_fleet_v1.parallel_env(n_uavs=3, action_encoding="logit", agent_death="mask")
    env.reset(seed=0)
    multi.reset(seed=0)
    _, _, _, _, info = env.step([2.0, 2.0, 2.0, 0, 0, 0])
    np.testing.assert_allclose(info["share"], [1 / 3] * 3)
    # beyond the bounds: clipped, as the ParallelEnv does
    _, _, _, _, info = env.step([100.0, -100.0, 0.0, 0, 0, 0])
    multi.step(_as_dict([2.0, 2.0, 2.0, 0, 0, 0], 3))
    _, _, _, _, infos = multi.step(_as_dict([5.0, -5.0, 0.0, 0, 0, 0], 3))
    _assert_info_is_the_parallel_envs(info, infos)
    e = np.exp([5.0, -5.0, 0.0])
    np.testing.assert_allclose(info["share"], e / e.sum())
    with pytest.raises(ValueError, match=r"share logit for uav_0: nan is NaN.*action_encoding"):
        env.step([np.nan, 0.0, 0.0, 0, 0, 0])


def test_info_keys_are_the_same_at_reset_and_step():
    env = MaintainedFleetAllocationEnv(n_uavs=2)
    _, info0 = env.reset(seed=0)
    _, _, _, _, info1 = env.step(np.array([0.3, 0.7, 0.0, 1.0], np.float32))
    assert list(info0) == list(info1)
    for key in info0.keys() - set(TEAM_INFO_KEYS):
        assert info0[key].shape[0] == 2 and info0[key].dtype == info1[key].dtype, key
    assert info1["maintenance_started"].tolist() == [False, True]


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"n_uav": 3}, TypeError, "did you mean 'n_uavs'"),
        ({"max_cycle": 3}, TypeError, "did you mean 'max_cycles'"),
        ({"horizon": 3}, TypeError, "'horizon'; it is now called 'max_cycles'"),
        ({"observe_fleet": True}, TypeError, "unknown keyword argument 'observe_fleet'"),
        ({"agent_death": "mask"}, TypeError, "unknown keyword argument 'agent_death'"),
        ({"scenario": "maintenence"}, ValueError, "did you mean 'maintenance'"),
        ({"action_encoding": "logits"}, ValueError, "did you mean 'logit'"),
        ({"n_uavs": 0}, ValueError, "n_uavs"),
        ({"hangar_slots": True}, TypeError, "hangar_slots"),
        ({"render_mode": "video"}, ValueError, "render_mode"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*not in the possible render_modes")  # gym.make's own
def test_invalid_configuration_raises_as_v1_does(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        MaintainedFleetAllocationEnv(**kwargs)
    with pytest.raises(exc, match=match):
        gym.make(ID, **kwargs)


def test_step_outside_an_episode_raises():
    env = MaintainedFleetAllocationEnv(n_uavs=2, max_cycles=1)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.ones(4))
    env.reset(seed=0)
    *_, truncated, _ = env.step(np.zeros(4))
    assert truncated
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(np.zeros(4))


def test_render_is_the_parallel_envs():
    env = MaintainedFleetAllocationEnv(n_uavs=2, render_mode="ansi")
    multi = uav_fleet_v1.parallel_env(n_uavs=2, render_mode="ansi", agent_death="mask")
    env.reset(seed=0)
    multi.reset(seed=0)
    env.step([1, 1, 0, 1])
    multi.step(_as_dict([1, 1, 0, 1], 2))
    assert env.render() == multi.render() and "maint" in env.render()


# -- gym.make_vec ------------------------------------------------------------------------------


def _rollout_vec(envs, steps=60, seed=0):
    rng = np.random.default_rng(seed)
    trace = [envs.reset(seed=seed)]
    b, width = envs.action_space.shape
    for _ in range(steps):
        trace.append(envs.step(np.stack([_random_action(rng, width // 2) for _ in range(b)])))
    return trace


OBSERVATION_WRAPPERS = {
    "NormalizeObservation": lambda env: gym.wrappers.vector.NormalizeObservation(env),
    "FlattenObservation": lambda env: gym.wrappers.vector.FlattenObservation(env),
    "DtypeObservation": lambda env: gym.wrappers.vector.DtypeObservation(env, np.float64),
    "RescaleObservation": lambda env: gym.wrappers.vector.RescaleObservation(env, -1.0, 1.0),
}
"""Gymnasium's vector observation wrappers, which refuse a SameStep env (from gymnasium 1.1)."""


@pytest.mark.parametrize("wrap", OBSERVATION_WRAPPERS.values(), ids=OBSERVATION_WRAPPERS)
def test_make_vec_default_goes_through_gymnasiums_observation_wrappers(wrap):
    """The default autoreset mode is Gymnasium's (NextStep): its observation wrappers take the
    env and step it across auto-resets."""
    envs = gym.make_vec(ID, num_envs=2, **{**BUSY, "max_cycles": 5})
    assert envs.metadata["autoreset_mode"].value == "NextStep"
    wrapped = wrap(envs)
    obs, _ = wrapped.reset(seed=0)
    assert obs.shape == wrapped.observation_space.shape and np.isfinite(obs).all()
    if not isinstance(wrapped, gym.wrappers.vector.NormalizeObservation):  # its space is the
        assert obs in wrapped.observation_space  # env's before gymnasium 1.4: values leave it
    rng, ends = np.random.default_rng(0), 0
    for _ in range(12):
        obs, _, terms, truncs, _ = wrapped.step(np.stack([_random_action(rng, 3)] * 2))
        assert obs.shape == wrapped.observation_space.shape and np.isfinite(obs).all()
        ends += int((terms | truncs).sum())
    assert ends >= 2, "the rollout must go through auto-resets"


def test_make_vec_call_get_attr_set_attr_are_sync_vector_envs():
    envs = gym.make_vec(ID, num_envs=2, n_uavs=2)
    assert envs.get_attr("n_uavs") == (2, 2) and envs.get_attr("max_cycles") == envs.call(
        "max_cycles"
    )
    envs.set_attr("tag", ["a", "b"])
    assert envs.get_attr("tag") == ("a", "b")
    assert envs.call("check_action", [1, 1, 0, 0]) == (None, None)
    with pytest.raises(ValueError, match="Got `3` values for 2 environments"):
        envs.set_attr("tag", [1, 2, 3])


@pytest.mark.parametrize("mode", [None, "SameStep"])
def test_make_vec_is_the_sync_vector_env_of_the_single_envs(mode):
    """The vector entry point only adds checks: its episodes, auto-resets included, are those
    of Gymnasium's SyncVectorEnv of gym.make'd single envs, bit for bit."""
    kw = {} if mode is None else {"autoreset_mode": mode}
    if mode is not None and not hasattr(gym.vector, "AutoresetMode"):
        pytest.skip("SyncVectorEnv has autoreset modes from gymnasium 1.1")
    vector_kwargs = {} if mode is None else {"vector_kwargs": kw}
    envs = gym.make_vec(ID, num_envs=3, **kw, **{**BUSY, "max_cycles": 15})
    sync = gym.make_vec(
        ID, num_envs=3, vectorization_mode="sync", **vector_kwargs, **{**BUSY, "max_cycles": 15}
    )
    assert type(envs).__name__ == "MaintainedFleetAllocationVectorEnv"
    assert envs.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    assert envs.action_space == sync.action_space
    assert envs.observation_space == sync.observation_space
    ours, theirs = _rollout_vec(envs), _rollout_vec(sync)
    ends = sum(int(t[2].sum() + t[3].sum()) for t in ours[1:])
    assert ends >= 3, "the rollout must go through auto-resets"
    assert_same_output(ours, theirs)


def assert_same_output(x, y):
    """``x`` and ``y`` (vector env outputs, infos included) are equal bit for bit: the same keys,
    lengths, dtypes and values, object arrays (``final_obs``) element by element."""
    if isinstance(x, dict):
        assert x.keys() == y.keys()
        for key in x:
            assert_same_output(x[key], y[key])
    elif isinstance(x, tuple | list) or (isinstance(x, np.ndarray) and x.dtype == object):
        assert len(x) == len(y)
        for a, b in zip(x, y, strict=True):
            assert_same_output(a, b)
    else:
        np.testing.assert_array_equal(x, y)
        assert np.asarray(x).dtype == np.asarray(y).dtype


@pytest.mark.parametrize(
    "num_envs, exc, match",
    [
        (0, ValueError, "num_envs=0 must be an integer >= 1"),
        (-2, ValueError, "num_envs=-2 must be an integer >= 1"),
        (2.5, ValueError, "num_envs=2.5 must be an integer"),
        (float("nan"), ValueError, "num_envs=nan"),
        pytest.param(
            10**7, ValueError, "num_envs=10000000 is more than the .* fleets of 4 UAVs", id="10**7"
        ),
        pytest.param(10**400, ValueError, r"num_envs=2\*\*1328 is more than", id="10**400"),
        ("2", TypeError, "num_envs must be an integer"),
        (None, TypeError, "num_envs must be an integer"),
        (True, TypeError, "num_envs must be an integer"),
    ],
)
def test_make_vec_refuses_a_bad_num_envs_naming_it(num_envs, exc, match):
    with pytest.raises(exc, match=match):
        gym.make_vec(ID, num_envs=num_envs)


def test_make_vec_refuses_bad_arguments_naming_them():
    with pytest.raises(TypeError, match="did you mean 'n_uavs'"):
        gym.make_vec(ID, num_envs=2, n_uav=3)
    with pytest.raises(ValueError, match="max_cycles"):
        gym.make_vec(ID, num_envs=2, max_cycles=0)
    with pytest.raises(ValueError, match="autoreset_mode='Sometimes'"):
        gym.make_vec(ID, num_envs=2, autoreset_mode="Sometimes")
    assert gym.make_vec(ID, num_envs=2.0, n_uavs=2).num_envs == 2  # as n_uavs: 2.0 counts


@pytest.mark.parametrize(
    "slot, index, value, exc, match",
    [
        (1, 1, np.nan, ValueError, r"slot 1: step\(\): invalid share weight for uav_1: nan is NaN"),
        (0, 2, -1.0, ValueError, r"slot 0: .*share weight for uav_2: -1.0 is negative"),
        (2, 0, np.inf, ValueError, r"slot 2: .*share weight for uav_0: inf is inf"),
        (2, 4, np.nan, ValueError, r"slot 2: step\(\): maintenance request of uav_1 is NaN"),
    ],
)
def test_make_vec_bad_action_names_the_slot_and_the_uav_and_moves_no_slot(
    slot, index, value, exc, match
):
    envs, twin = (gym.make_vec(ID, num_envs=3, n_uavs=3) for _ in range(2))
    for e in (envs, twin):
        e.reset(seed=0)
    good = np.ones((3, 6)) * [1, 1, 1, 0, 0, 0]
    bad = good.copy()
    bad[slot, index] = value
    with pytest.raises(exc, match=match):
        envs.step(bad)
    assert list(envs.get_attr("num_moves")) == [0, 0, 0]
    np.testing.assert_array_equal(envs.step(good)[0], twin.step(good)[0])


def test_make_vec_bad_action_shapes_and_types_name_the_actions():
    envs = gym.make_vec(ID, num_envs=2, n_uavs=2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions have shape \(2, 3\); expected \(2, 4\)"):
        envs.step(np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"actions have shape \(4,\); expected \(2, 4\)"):
        envs.step(np.ones(4))
    with pytest.raises(TypeError, match="actions have dtype bool"):
        envs.step(np.ones((2, 4), bool))
    with pytest.raises(ValueError, match=r"actions are .*; expected \(2, 4\)"):
        envs.step([[1, 1, 0, 0], [1, 1, 0]])  # ragged
    assert list(envs.get_attr("num_moves")) == [0, 0]
