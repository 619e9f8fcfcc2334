"""The batched envs (issue 14): the native Gymnasium vector env of the allocation view and the
native multi-agent batch (and its SB3 ``VecEnv``), each checked bit for bit against the single envs
they batch, across auto-resets, plus their spaces, seeding, options and bad input."""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest
from test_maintained_allocation_env import OBSERVATION_WRAPPERS, assert_same_output

import uav_fleet_env  # noqa: F401  (registers the ids)
from uav_fleet_env import UAVFleetAllocationEnv, uav_fleet_v0
from uav_fleet_env.batched import (
    AutoresetMode,
    UAVFleetAgentBatch,
    UAVFleetAllocationVectorEnv,
    make_allocation_vec_env,
)
from uav_fleet_env.batched.allocation_vector import INFO_KEYS

ID = "uav_fleet/UAVFleetAllocation-v0"
# Short episodes that end both ways: failures (wear) and truncations (max_cycles).
KW = {"n_uavs": 3, "max_cycles": 6, "degradation": {"wear_scale": 1.5e-3}}
STEPS = 40
MODES = [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED]


def random_actions(b: int, n: int, steps: int, seed: int = 0) -> np.ndarray:
    """Share weights, with some all-zero rows (the equal split) and weights above 1."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.0, 1.5, (steps, b, n))
    w[rng.random((steps, b)) < 0.1] = 0.0
    return w.astype(np.float32)


def assert_info_row(vec_info: dict, j: int, single: dict) -> None:
    assert set(INFO_KEYS) == set(single)
    for key in INFO_KEYS:
        np.testing.assert_array_equal(vec_info[key][j], single[key], err_msg=key)
        assert vec_info[key][j].dtype == np.asarray(single[key]).dtype, key


# -- the Gymnasium vector env ----------------------------------------------------------------
def single_envs_reference(b: int, seed: int, actions: np.ndarray, mode: AutoresetMode, kw):
    """What B single envs do under ``mode``: slot j is reset(seed=seed + j), later reset().

    Each step gives per slot a dict: the step's ``obs``/``reward``/``term``/``trunc``/``info``
    as the vector env must return them, ``final`` (obs, info) of an episode that ended in
    SameStep, and ``reset`` (obs, info) of the caller's reset of an ended slot in Disabled.
    """
    envs = [UAVFleetAllocationEnv(**kw) for _ in range(b)]
    first = [env.reset(seed=seed + j) for j, env in enumerate(envs)]
    pending = [False] * b
    steps = []
    for t in range(len(actions)):
        rows = []
        for j, env in enumerate(envs):
            row: dict = {"final": None, "reset": None}
            if mode == AutoresetMode.NEXT_STEP and pending[j]:
                row["obs"], row["info"] = env.reset()
                row.update(reward=0.0, term=False, trunc=False)
            else:
                obs, reward, term, trunc, info = env.step(actions[t, j])
                row.update(obs=obs, reward=reward, term=term, trunc=trunc, info=info)
                if term or trunc:
                    if mode == AutoresetMode.SAME_STEP:
                        row["final"] = (obs, info)
                        row["obs"], row["info"] = env.reset()
                    elif mode == AutoresetMode.DISABLED:
                        row["reset"] = env.reset()
            pending[j] = row["term"] or row["trunc"]
            rows.append(row)
        steps.append(rows)
    return first, steps


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("b", [1, 3, 8])
def test_vector_env_equals_single_envs_bit_for_bit(b, mode):
    """Every slot's whole trajectory, several auto-resets deep, is the single env's."""
    seed = 11
    actions = random_actions(b, KW["n_uavs"], STEPS, seed=b)
    first, steps = single_envs_reference(b, seed, actions, mode, KW)
    envs = gym.make_vec(ID, num_envs=b, autoreset_mode=mode.value, **KW)
    obs, infos = envs.reset(seed=seed)
    for j, (o, i) in enumerate(first):
        np.testing.assert_array_equal(obs[j], o)
        assert_info_row(infos, j, i)
    ends = np.zeros(b, int)
    kinds = set()
    for t, rows in enumerate(steps):
        obs, rewards, terms, truncs, infos = envs.step(actions[t])
        assert obs.dtype == np.float32 and rewards.dtype == np.float64
        assert terms.dtype == truncs.dtype == np.bool_
        # SameStep: the final observations are there when some slot ended, and only then
        assert ("final_obs" in infos) == any(row["final"] is not None for row in rows)
        for j, row in enumerate(rows):
            where = f"step {t} slot {j}"
            np.testing.assert_array_equal(obs[j], row["obs"], err_msg=where)
            assert rewards[j] == row["reward"], where
            assert terms[j] == row["term"] and truncs[j] == row["trunc"], where
            assert_info_row(infos, j, row["info"])
            if "final_obs" in infos:
                ended = row["final"] is not None
                assert infos["_final_obs"][j] == infos["_final_info"][j] == ended, where
                if ended:
                    np.testing.assert_array_equal(infos["final_obs"][j], row["final"][0])
                    assert_info_row(infos["final_info"], j, row["final"][1])
            if row["term"] or row["trunc"]:
                ends[j] += 1
                kinds.add("term" if row["term"] else "trunc")
        if mode == AutoresetMode.DISABLED and (terms | truncs).any():
            before = obs
            obs, infos = envs.reset(options={"reset_mask": terms | truncs})
            for j, row in enumerate(rows):
                if row["reset"] is None:
                    np.testing.assert_array_equal(obs[j], before[j])
                else:
                    np.testing.assert_array_equal(obs[j], row["reset"][0])
                    assert_info_row(infos, j, row["reset"][1])
    assert ends.min() >= 3, "every slot must go through several auto-resets"
    assert kinds == {"term", "trunc"}, "episodes must end both ways"
    envs.close()


@pytest.mark.parametrize(
    "mode", [None, *MODES[:2]], ids=lambda m: "default" if m is None else m.value
)
def test_vector_env_equals_gymnasiums_sync_vector_env(mode):
    """Same results as Gymnasium's own SyncVectorEnv of single envs, slot for slot and bit for
    bit, across auto-resets: observations, rewards, flags and infos (their keys, masks, dtypes
    and values, final_obs and final_info included), by default and in each autoreset mode."""
    if mode is not None and not hasattr(gym.vector, "AutoresetMode"):
        pytest.skip("SyncVectorEnv has autoreset modes from gymnasium 1.1")
    b = 4
    kw = {} if mode is None else {"autoreset_mode": mode}
    sync = gym.make_vec(ID, num_envs=b, vectorization_mode="sync", vector_kwargs=kw, **KW)
    native = gym.make_vec(ID, num_envs=b, **kw, **KW)
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    assert native.single_observation_space == sync.single_observation_space
    assert native.observation_space == sync.observation_space
    assert native.action_space == sync.action_space
    assert_same_output(native.reset(seed=5), sync.reset(seed=5))
    keys = set()
    for a in random_actions(b, KW["n_uavs"], 30, seed=2):
        out = native.step(a)
        assert_same_output(out, sync.step(a))
        keys.add(frozenset(out[4]))
    # the rollout went through auto-resets; in SameStep, steps with and without final_obs
    assert native.metadata["autoreset_mode"] != AutoresetMode.SAME_STEP or len(keys) == 2
    sync.close()
    native.close()


def test_make_vec_builds_the_native_env_with_batched_spaces():
    envs = gym.make_vec(ID, num_envs=5, n_uavs=4, max_distance=100)
    assert isinstance(envs, UAVFleetAllocationVectorEnv) and isinstance(envs, gym.vector.VectorEnv)
    assert envs.num_envs == 5 and envs.spec is not None and envs.spec.id == ID
    single = UAVFleetAllocationEnv(n_uavs=4, max_distance=100)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space == gym.vector.utils.batch_space(single.observation_space, 5)
    assert envs.action_space.shape == (5, 4) and envs.observation_space.shape == (5, 42)
    # Gymnasium's default autoreset mode (1.0 has no argument: NextStep is the only mode)
    default = inspect.signature(gym.vector.SyncVectorEnv).parameters.get("autoreset_mode")
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert default is None or default.default == AutoresetMode.NEXT_STEP
    assert envs.sim.mission_params.max_distance == 100
    # the sync route still gives B single envs
    sync = gym.make_vec(ID, num_envs=2, vectorization_mode="sync", n_uavs=4)
    assert not isinstance(sync, UAVFleetAllocationVectorEnv)
    sync.close()


FINAL_KEYS = {"final_obs", "_final_obs", "final_info", "_final_info"}


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_obs_in_space_and_info_keys_constant_every_step(mode):
    """env_checker-style: obs in the space, flags bool, the same info keys/shapes/dtypes at reset
    and every step, each with its all-True mask; SameStep's final_* keys only when a slot ended."""
    envs = gym.make_vec(ID, num_envs=6, autoreset_mode=mode, **KW)
    envs.action_space.seed(0)
    obs, infos = envs.reset(seed=0)
    signature = {k: (np.shape(v), np.asarray(v).dtype) for k, v in infos.items()}
    assert obs in envs.observation_space
    assert set(infos) == set(INFO_KEYS) | {f"_{k}" for k in INFO_KEYS}
    assert all(infos[f"_{k}"].all() for k in INFO_KEYS)
    for _ in range(60):
        obs, rewards, terms, truncs, infos = envs.step(envs.action_space.sample())
        assert obs in envs.observation_space, obs
        assert rewards.shape == terms.shape == truncs.shape == (6,)
        assert not (terms & truncs).any()
        ended = mode == AutoresetMode.SAME_STEP and (terms | truncs).any()
        assert set(infos) & FINAL_KEYS == (FINAL_KEYS if ended else set())
        if ended:
            np.testing.assert_array_equal(infos["_final_obs"], terms | truncs)
            assert [o is None for o in infos["final_obs"]] == list(~(terms | truncs))
        assert {
            k: (np.shape(v), np.asarray(v).dtype) for k, v in infos.items() if k not in FINAL_KEYS
        } == signature
        assert all(infos[f"_{k}"].all() for k in INFO_KEYS)
        if mode == AutoresetMode.DISABLED and (terms | truncs).any():
            obs, infos = envs.reset(options={"reset_mask": terms | truncs})
            assert obs in envs.observation_space
    envs.close()


def test_reset_seed_lists_and_unseeded_resets_continue_each_slot():
    seeds = [7, None, 3]
    envs = gym.make_vec(ID, num_envs=3, **KW)
    obs, _ = envs.reset(seed=seeds)
    singles = [UAVFleetAllocationEnv(**KW) for _ in seeds]
    np.testing.assert_array_equal(obs[0], singles[0].reset(seed=7)[0])
    np.testing.assert_array_equal(obs[2], singles[2].reset(seed=3)[0])
    # an unseeded reset continues every slot's stream, like the single env's reset()
    obs, _ = envs.reset()
    np.testing.assert_array_equal(obs[0], singles[0].reset()[0])
    np.testing.assert_array_equal(obs[2], singles[2].reset()[0])
    # seed=s is seed=[s, s + 1, ...]
    a, _ = envs.reset(seed=40)
    b, _ = envs.reset(seed=[40, 41, 42])
    np.testing.assert_array_equal(a, b)
    assert len({row.tobytes() for row in a}) == 3
    with pytest.raises(ValueError, match="one per slot"):
        envs.reset(seed=[1, 2])
    with pytest.raises(TypeError, match="seed"):
        envs.reset(seed="0")
    with pytest.raises(TypeError, match=r"seed\[1\]"):
        envs.reset(seed=[1, 2.5, 3])


def test_reset_mask_restarts_only_the_masked_slots():
    envs = gym.make_vec(ID, num_envs=3, autoreset_mode="NextStep", **KW)
    singles = [UAVFleetAllocationEnv(**KW) for _ in range(3)]
    envs.reset(seed=0)
    for j, env in enumerate(singles):
        env.reset(seed=j)
    w = np.full((3, KW["n_uavs"]), 0.5)
    obs, *_, infos = envs.step(w)
    for env in singles:
        env.step(w[0])
    mask = np.array([False, True, False])
    obs2, infos2 = envs.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs2[[0, 2]], obs[[0, 2]])
    np.testing.assert_array_equal(obs2[1], singles[1].reset()[0])
    for key in INFO_KEYS:  # unmasked slots report their last info, under a False mask
        np.testing.assert_array_equal(infos2[key][[0, 2]], infos[key][[0, 2]])
        np.testing.assert_array_equal(infos2[f"_{key}"], mask)
    assert infos2["failed_component"][1].tolist() == [-1] * KW["n_uavs"]
    obs3, *_ = envs.step(w)
    np.testing.assert_array_equal(obs3[1], singles[1].step(w[1])[0])
    np.testing.assert_array_equal(obs3[0], singles[0].step(w[0])[0])
    for bad, err in [
        ([True, False, True], TypeError),
        (np.ones(3, int), TypeError),
        (np.ones(2, bool), ValueError),
    ]:
        with pytest.raises(err, match="reset_mask"):
            envs.reset(options={"reset_mask": bad})
    # other options are ignored, as by the single env
    envs.reset(seed=0, options={"something": 1})
    fresh = gym.make_vec(ID, num_envs=3, **KW)
    with pytest.raises(RuntimeError, match="full reset"):
        fresh.reset(options={"reset_mask": mask})


def test_disabled_mode_refuses_to_step_an_ended_slot():
    envs = gym.make_vec(
        ID, num_envs=2, autoreset_mode=AutoresetMode.DISABLED, n_uavs=2, max_cycles=1
    )
    envs.reset(seed=0)
    *_, truncs, _ = envs.step(np.ones((2, 2)))
    assert truncs.all()
    with pytest.raises(RuntimeError, match=r"slot\(s\) \[0, 1\].*reset_mask"):
        envs.step(np.ones((2, 2)))
    envs.reset(options={"reset_mask": np.array([True, True])})
    envs.step(np.ones((2, 2)))


GYM_VERSION = tuple(int(x) for x in gym.__version__.split(".")[:2])


@pytest.mark.parametrize("mode", MODES[:2], ids=lambda m: m.value)
def test_gymnasium_episode_statistics_match_the_single_env(mode):
    """RecordEpisodeStatistics reads metadata['autoreset_mode']: lengths and returns are the
    single env's. It counts SameStep episodes right from gymnasium 1.4 (1.1-1.3 treat every env
    as NextStep, which the module docstring warns about)."""
    if mode == AutoresetMode.SAME_STEP and GYM_VERSION < (1, 4):
        pytest.skip("RecordEpisodeStatistics handles SameStep from gymnasium 1.4")
    envs = gym.wrappers.vector.RecordEpisodeStatistics(
        gym.make_vec(ID, num_envs=2, autoreset_mode=mode, **KW)
    )
    envs.reset(seed=0)
    single = UAVFleetAllocationEnv(**KW)
    single.reset(seed=0)
    lengths, returns, total, n = [], [], 0.0, 0
    w = np.full((2, KW["n_uavs"]), 1.0)
    for _ in range(30):
        *_, infos = envs.step(w)
        if "episode" in infos and infos["_episode"][0]:
            lengths.append(int(infos["episode"]["l"][0]))
            returns.append(float(infos["episode"]["r"][0]))
    expected_l, expected_r = [], []
    while len(expected_l) < len(lengths):
        _, r, term, trunc, _ = single.step(w[0])
        total, n = total + r, n + 1
        if term or trunc:
            expected_l.append(n)
            expected_r.append(total)
            total, n = 0.0, 0
            single.reset()
    assert len(lengths) >= 3 and lengths == expected_l
    np.testing.assert_allclose(returns, expected_r)


@pytest.mark.parametrize("wrap", OBSERVATION_WRAPPERS.values(), ids=OBSERVATION_WRAPPERS)
def test_gymnasiums_observation_wrappers_take_the_default_env(wrap):
    """The default env (NextStep, as Gymnasium's) goes through Gymnasium's vector observation
    wrappers and steps across auto-resets; from 1.1 they refuse SameStep, asked for explicitly."""
    envs = wrap(gym.make_vec(ID, num_envs=2, **KW))
    obs, _ = envs.reset(seed=0)
    assert obs.shape == envs.observation_space.shape and np.isfinite(obs).all()
    if not isinstance(envs, gym.wrappers.vector.NormalizeObservation):  # its space is the env's
        assert obs in envs.observation_space  # before gymnasium 1.4, though its values leave it
    ends = 0
    for _ in range(20):
        obs, _, terms, truncs, _ = envs.step(np.ones((2, KW["n_uavs"])))
        assert obs.shape == envs.observation_space.shape and np.isfinite(obs).all()
        ends += int((terms | truncs).sum())
    assert ends >= 2, "the rollout must go through auto-resets"
    if GYM_VERSION >= (1, 1):  # an AssertionError before gymnasium 1.3
        with pytest.raises((ValueError, AssertionError)):
            wrap(gym.make_vec(ID, num_envs=2, autoreset_mode="SameStep", **KW))


def test_call_get_attr_set_attr_behave_as_sync_vector_envs():
    """get_attr/call/set_attr give what SyncVectorEnv of the single envs gives, per slot."""
    native = gym.make_vec(ID, num_envs=3, render_mode="ansi", **KW)
    sync = gym.make_vec(ID, num_envs=3, vectorization_mode="sync", render_mode="ansi", **KW)
    for name in ("n_uavs", "max_cycles", "action_encoding", "render_mode", "action_space"):
        assert native.get_attr(name) == sync.get_attr(name), name
        assert native.call(name) == sync.call(name), name
    assert native.get_attr("observation_space") == sync.get_attr("observation_space")
    native.reset(seed=0)
    sync.reset(seed=0)
    # the frames, one per slot: the single env's, under a title naming the slot
    for j, (ours, theirs) in enumerate(
        zip(native.call("render"), sync.call("render"), strict=True)
    ):
        assert ours == f"slot {j}, mission 0\n" + theirs
    # one value for all slots, or one per slot; a caller's own attributes come back per slot
    for envs in (native, sync):
        envs.set_attr("tag", ["a", "b", "c"])
        envs.set_attr("scale", 2)
        envs.set_attr("double", [lambda x, k=k: k * x for k in range(3)])
        assert envs.call("double", 5) == (0, 5, 10)
        with pytest.raises(ValueError, match="Got `2` values for 3 environments"):
            envs.set_attr("tag", ["a", "b"])
        with pytest.raises(AttributeError):  # the single env's own are fixed
            envs.set_attr("render_mode", None)
        with pytest.raises(AttributeError, match="speed"):
            envs.get_attr("speed")
    for name in ("tag", "scale"):
        assert native.get_attr(name) == sync.get_attr(name), name
    assert native.get_attr("tag") == ("a", "b", "c") and native.get_attr("scale") == (2, 2, 2)
    with pytest.raises(AttributeError, match=r"'speed'.*'max_cycles'"):  # the known ones named
        native.get_attr("speed")
    with pytest.raises(AttributeError, match="render_mode is fixed when the env is built"):
        native.set_attr("render_mode", None)


@pytest.mark.parametrize(
    "action, match",
    [
        (
            np.array([[1.0, 1.0], [np.nan, 1.0]]),
            r"slot 1: invalid share weight for uav_0: .*nan.* is NaN",
        ),
        (np.array([[1.0, -1.0], [1.0, 1.0]]), r"slot 0: .*uav_1: .*-1.0.* is negative"),
        (np.array([[1.0, 1.0], [1.0, np.inf]]), r"slot 1: .*uav_1: .*inf.* is inf"),
        (np.ones((2, 3)), r"shape \(2, 3\); expected \(2, 2\)"),
        (np.ones(2), r"shape \(2,\); expected \(2, 2\)"),
        (np.ones((1, 2, 2)), "shape"),
        ([[1.0, 1.0], [1.0]], "expected"),  # ragged
    ],
)
def test_vector_env_bad_actions_name_the_slot_and_uav(action, match):
    envs = gym.make_vec(ID, num_envs=2, n_uavs=2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        envs.step(action)
    assert not envs.num_moves.any()  # nothing was flown


@pytest.mark.parametrize(
    "action",
    [[["a", "b"], ["c", "d"]], np.ones((2, 2), bool), np.ones((2, 2), complex), [[1, None]] * 2],
)
def test_vector_env_actions_that_are_not_real_numbers_raise_type_error(action):
    """As the single env: np.asarray(..., dtype=float) would read "1.0" or True as weights."""
    envs = gym.make_vec(ID, num_envs=2, n_uavs=2)
    envs.reset(seed=0)
    with pytest.raises(TypeError, match="real share weights"):
        envs.step(action)


def test_vector_env_accepts_any_real_dtype_like_the_single_env():
    envs = gym.make_vec(ID, num_envs=2, n_uavs=2)
    singles = [UAVFleetAllocationEnv(n_uavs=2) for _ in range(2)]
    envs.reset(seed=0)
    for j, env in enumerate(singles):
        env.reset(seed=j)
    for action in (np.ones((2, 2), np.int64), np.full((2, 2), 3, np.uint8), [[1, 2.5], [0, 1]]):
        obs, rewards, *_ = envs.step(action)
        for j, env in enumerate(singles):
            o, r, *_ = env.step(np.asarray(action)[j])
            np.testing.assert_array_equal(obs[j], o)
            assert rewards[j] == r


def test_vector_env_bad_construction_and_call_order():
    for bad in (0, -1, 2.5, float("nan")):
        with pytest.raises(ValueError, match="num_envs"):
            gym.make_vec(ID, num_envs=bad)
    for bad in ("3", True, None, [2]):
        with pytest.raises(TypeError, match="num_envs must be an integer"):
            gym.make_vec(ID, num_envs=bad)
    assert gym.make_vec(ID, num_envs=2.0).num_envs == 2  # integral floats count, as for n_uavs
    with pytest.raises(TypeError, match="did you mean 'n_uavs'"):
        gym.make_vec(ID, num_envs=2, n_uav=3)
    with pytest.raises(TypeError, match="did you mean 'max_cycles'"):
        make_allocation_vec_env(2, max_cycle=3)
    with pytest.raises(ValueError, match="n_uavs"):
        gym.make_vec(ID, num_envs=2, n_uavs=0)
    with pytest.raises(ValueError, match="max_cycles"):
        gym.make_vec(ID, num_envs=2, max_cycles=0)
    with pytest.raises(ValueError, match="autoreset_mode='Sometimes'"):
        gym.make_vec(ID, num_envs=2, autoreset_mode="Sometimes")
    with pytest.raises(ValueError, match="'human' is the single env's"):
        gym.make_vec(ID, num_envs=2, render_mode="human")
    envs = gym.make_vec(ID, num_envs=2, n_uavs=2)
    with pytest.raises(RuntimeError, match="before reset"):
        envs.step(np.ones((2, 2)))
    envs.reset(seed=0)
    envs.close()
    assert envs.closed
    envs.close()  # idempotent
    with pytest.raises(RuntimeError, match="after close"):
        envs.step(np.ones((2, 2)))
    with pytest.raises(RuntimeError, match="after close"):
        envs.reset()


def test_vector_env_render_modes():
    envs = gym.make_vec(ID, num_envs=2, n_uavs=2, render_mode="ansi")
    with pytest.raises(RuntimeError, match="before reset"):
        envs.render()
    envs.reset(seed=0)
    frames = envs.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    assert frames[1].startswith("slot 1, mission 0") and "uav" in frames[1]
    pictures = gym.make_vec(ID, num_envs=2, n_uavs=2, render_mode="rgb_array")
    pictures.reset(seed=0)
    images = pictures.render()
    assert len(images) == 2 and images[0].ndim == 3 and images[0].dtype == np.uint8
    quiet = gym.make_vec(ID, num_envs=2, n_uavs=2)
    quiet.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert quiet.render() is None


def test_autoreset_mode_accepts_enum_and_value():
    for mode in ("SameStep", AutoresetMode.SAME_STEP):
        assert UAVFleetAllocationVectorEnv(2, autoreset_mode=mode).autoreset_mode == (
            AutoresetMode.SAME_STEP
        )
    env = UAVFleetAllocationVectorEnv(2, autoreset_mode="NextStep")
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert UAVFleetAllocationVectorEnv.metadata.get("autoreset_mode") is None  # per instance


# -- the native multi-agent batch ------------------------------------------------------------
AGENT_KEYS = ("health", "share", "hover_distance", "cruise_distance", "failed_component")


def assert_agent_info(got: dict, expected: dict, where: str) -> None:
    for key, value in expected.items():
        np.testing.assert_array_equal(got[key], value, err_msg=f"{where} {key}")
        assert type(got[key]) is type(value), (where, key)


def parallel_envs_reference(b: int, seed: int, actions: np.ndarray, kw):
    """B ParallelEnvs stepped with the slots' actions; slot k = fleet k // N, agent k % N."""
    envs = [uav_fleet_v0.parallel_env(**kw) for _ in range(b)]
    n = envs[0].n_uavs
    first = [env.reset(seed=seed + j) for j, env in enumerate(envs)]
    steps = []
    for a in actions:
        rows = []
        for j, env in enumerate(envs):
            act = {f"uav_{i}": a[j * n + i] for i in range(n)}
            obs, rews, terms, truncs, infos = env.step(act)
            reset = env.reset() if not env.agents else None
            rows.append((obs, rews, terms, truncs, infos, reset))
        steps.append(rows)
    return first, steps


@pytest.mark.parametrize("observe_fleet", [False, True])
@pytest.mark.parametrize("b", [1, 3, 8])
def test_agent_batch_equals_parallel_envs_bit_for_bit(b, observe_fleet):
    kw = {**KW, "observe_fleet": observe_fleet}
    n, seed = kw["n_uavs"], 4
    actions = random_actions(b, n, STEPS, seed=b + 100).reshape(STEPS, b * n, 1)
    first, steps = parallel_envs_reference(b, seed, actions, kw)
    batch = UAVFleetAgentBatch(b, **kw)
    assert batch.num_envs == n * b and batch.num_fleets == b
    obs, infos = batch.reset(seed=seed)
    for k in range(n * b):
        j, agent = k // n, f"uav_{k % n}"
        np.testing.assert_array_equal(obs[k], first[j][0][agent])
        assert_agent_info(infos[k], first[j][1][agent], f"reset slot {k}")
        assert batch.observation_space.contains(obs[k])
    ends = 0
    for t, rows in enumerate(steps):
        obs, rewards, terms, truncs, infos = batch.step(actions[t])
        for k in range(n * b):
            j, agent = k // n, f"uav_{k % n}"
            p_obs, p_rews, p_terms, p_truncs, p_infos, reset = rows[j]
            where = f"step {t} slot {k}"
            assert rewards[k] == p_rews[agent] and terms[k] == p_terms[agent], where
            assert truncs[k] == p_truncs[agent], where
            info = infos[k]
            assert info["TimeLimit.truncated"] == (p_truncs[agent] and not p_terms[agent])
            assert_agent_info(
                {key: v for key, v in info.items() if key in p_infos[agent]}, p_infos[agent], where
            )
            if reset is None:
                np.testing.assert_array_equal(obs[k], p_obs[agent], err_msg=where)
                assert "terminal_observation" not in info and "final_info" not in info
            else:
                np.testing.assert_array_equal(info["terminal_observation"], p_obs[agent])
                assert_agent_info(info["final_info"], p_infos[agent], where)
                np.testing.assert_array_equal(obs[k], reset[0][agent], err_msg=where)
                assert_agent_info(batch.reset_infos[k], reset[1][agent], where)
                ends += 1
    assert ends >= 3 * n * b, "every fleet must go through several auto-resets"


def test_agent_batch_copies_a_parallel_envs_config():
    env = uav_fleet_v0.parallel_env(
        n_uavs=2, max_cycles=9, max_distance=120, observe_fleet=True, n_hover_motors=2
    )
    batch = UAVFleetAgentBatch.from_parallel_env(env, num_fleets=3)
    assert (batch.n_uavs, batch.max_cycles, batch.observe_fleet) == (2, 9, True)
    assert batch.sim.mission_params == env.sim.mission_params
    assert batch.sim.degradation == env.sim.degradation
    assert batch.observation_space == env.observation_space("uav_0")
    assert batch.action_space == env.action_space("uav_0")
    obs, _ = batch.reset(seed=0)
    p_obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs[3], p_obs["uav_1"])  # slot 3: fleet 1, uav_1
    from uav_fleet_env.wrappers import black_death_v0

    for wrapped in (black_death_v0(env), uav_fleet_v0.env(), "env"):
        with pytest.raises(TypeError, match=r"bare uav_fleet_v0\.parallel_env"):
            UAVFleetAgentBatch.from_parallel_env(wrapped)


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([1, 1, 1, np.nan]), r"slot 3 \(fleet 1, uav_1\): invalid share weight for uav_1"),
        (np.array([[1], [-2], [1], [1]]), r"slot 1 \(fleet 0, uav_1\): .*negative"),
        (np.array([1, 1, np.inf, 1]), r"slot 2 \(fleet 1, uav_0\): .*inf"),
        (np.ones((4, 2)), r"shape \(4, 2\); expected \(4, 1\) or \(4,\)"),
        (np.ones(3), r"shape \(3,\)"),
        ([[1.0], [1.0, 2.0], [1.0], [1.0]], "expected"),  # ragged
    ],
)
def test_agent_batch_bad_actions_name_slot_fleet_and_agent(action, match):
    batch = UAVFleetAgentBatch(2, n_uavs=2)
    batch.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        batch.step(action)
    assert not batch.num_moves.any()


@pytest.mark.parametrize("action", [["a"] * 4, np.ones(4, bool), np.ones((4, 1), complex)])
def test_agent_batch_actions_that_are_not_real_numbers_raise_type_error(action):
    batch = UAVFleetAgentBatch(2, n_uavs=2)
    batch.reset(seed=0)
    with pytest.raises(TypeError, match="real share weights"):
        batch.step(action)


def test_agent_batch_bad_construction_and_call_order():
    for bad in (0, -2, 1.5):
        with pytest.raises(ValueError, match="num_fleets"):
            UAVFleetAgentBatch(bad)
    for bad in ("2", False, None):
        with pytest.raises(TypeError, match="num_fleets"):
            UAVFleetAgentBatch(bad)
    with pytest.raises(ValueError, match="render_mode"):
        UAVFleetAgentBatch(2, render_mode="video")
    with pytest.raises(TypeError, match="observe_fleet must be a bool"):
        UAVFleetAgentBatch(2, observe_fleet="no")
    batch = UAVFleetAgentBatch(2, n_uavs=2, render_mode="ansi")
    with pytest.raises(RuntimeError, match="before reset"):
        batch.step(np.ones(4))
    with pytest.raises(RuntimeError, match="before reset"):
        batch.render()
    batch.reset(seed=0)
    frames = batch.render()
    assert len(frames) == 2 and frames[0].startswith("fleet 0, mission 0")
    batch.close()
    with pytest.raises(RuntimeError, match="after close"):
        batch.step(np.ones(4))


def test_native_sb3_module_imports_without_sb3():
    from uav_fleet_env import wrappers
    from uav_fleet_env.wrappers import make_native_sb3_vec_env

    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match=r"pip install -e '\.\[sb3\]'"):
            make_native_sb3_vec_env(num_envs=2)
        with pytest.raises(ImportError, match="stable-baselines3"):
            _ = wrappers.NativeSB3VecEnv
    else:
        assert wrappers.NativeSB3VecEnv.__name__ == "NativeSB3VecEnv"


# -- the SB3 VecEnv (needs stable-baselines3) ------------------------------------------------
def test_native_sb3_vec_env_equals_the_supersuit_route():
    """Drop-in: the same obs, rewards, dones, truncation flags and terminal observations as
    make_sb3_vec_env over B ParallelEnv copies, seeded the same way, across auto-resets."""
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from uav_fleet_env.wrappers import make_native_sb3_vec_env, make_sb3_vec_env

    b, n = 3, KW["n_uavs"]
    route = make_sb3_vec_env(uav_fleet_v0.parallel_env(**KW), num_vec_envs=b)
    native = make_native_sb3_vec_env(uav_fleet_v0.parallel_env(**KW), b)
    assert native.num_envs == route.num_envs == b * n
    assert native.observation_space == route.observation_space
    assert native.action_space == route.action_space
    for venv in (route, native):
        venv.seed(9)  # PPO(seed=9) does this
    np.testing.assert_array_equal(route.reset(), native.reset())
    dones_seen = 0
    for t, a in enumerate(random_actions(b, n, STEPS, seed=3).reshape(STEPS, b * n, 1)):
        r_obs, r_rew, r_dones, r_infos = route.step(a)
        n_obs, n_rew, n_dones, n_infos = native.step(a)
        np.testing.assert_array_equal(r_obs, n_obs, err_msg=f"step {t}")
        np.testing.assert_array_equal(r_rew, n_rew)
        assert n_rew.dtype == r_rew.dtype == np.float32 and n_dones.dtype == np.bool_
        np.testing.assert_array_equal(r_dones, n_dones)
        for k in range(b * n):
            ri, ni = r_infos[k], n_infos[k]
            if n_dones[k]:
                dones_seen += 1
                assert ri["TimeLimit.truncated"] == ni["TimeLimit.truncated"]
                np.testing.assert_array_equal(
                    ri["terminal_observation"], ni["terminal_observation"]
                )
                assert_agent_info(ni["final_info"], ri["final_info"], f"step {t} slot {k}")
            else:
                assert_agent_info({key: ni[key] for key in ri}, ri, f"step {t} slot {k}")
    assert dones_seen >= 3 * b * n
    # later resets continue each fleet's stream on both routes
    np.testing.assert_array_equal(route.reset(), native.reset())
    np.testing.assert_array_equal(route.reset(seed=2), native.reset(seed=2))
    route.close()
    native.close()


def test_native_sb3_vec_env_trains_ppo_reproducibly():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from uav_fleet_env.wrappers import NativeSB3VecEnv, make_native_sb3_vec_env

    torch.set_num_threads(1)
    params = []
    for _ in range(2):
        venv = VecMonitor(make_native_sb3_vec_env(num_envs=2, n_uavs=2, max_cycles=20))
        assert isinstance(venv.unwrapped, NativeSB3VecEnv) and venv.num_envs == 4
        model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
        model.learn(total_timesteps=128)
        assert len(model.ep_info_buffer) > 0
        params.append(torch.cat([p.detach().flatten() for p in model.policy.parameters()]))
    torch.testing.assert_close(params[0], params[1], rtol=0, atol=0)


def test_native_sb3_vec_env_bad_input():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from uav_fleet_env.wrappers import make_native_sb3_vec_env

    with pytest.raises(TypeError, match="did you mean 'n_uavs'"):
        make_native_sb3_vec_env(num_envs=2, n_uav=3)
    with pytest.raises(TypeError, match="pass num_envs=4"):
        make_native_sb3_vec_env(4)
    with pytest.raises(TypeError, match="configure the env"):
        make_native_sb3_vec_env(uav_fleet_v0.parallel_env(), 2, n_uavs=3)
    with pytest.raises(TypeError, match="num_envs or num_vec_envs"):
        make_native_sb3_vec_env(num_vec_envs=2, num_envs=2)
    for bad, err in ((0, ValueError), (1.5, ValueError), ("2", TypeError), (True, TypeError)):
        with pytest.raises(err, match="num_envs"):
            make_native_sb3_vec_env(num_envs=bad)
        with pytest.raises(err, match="num_vec_envs"):
            make_native_sb3_vec_env(uav_fleet_v0.parallel_env(), bad)
    venv = make_native_sb3_vec_env(num_envs=2, n_uavs=2, render_mode="ansi")
    assert venv.render_mode == "ansi" and venv.get_attr("n_uavs") == [2] * 4
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step(np.ones((4, 1), np.float32))
    venv.reset()
    assert "fleet 1" in venv.render()
    with pytest.raises(ValueError, match=r"slot 2 \(fleet 1, uav_0\)"):
        venv.step(np.array([[1], [1], [np.nan], [1]], np.float32))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.ones((2, 2), np.float32))


def test_reset_mask_of_all_false_is_refused_as_gymnasium_refuses_it():
    """Gymnasium's SyncVectorEnv and AsyncVectorEnv refuse a reset_mask without a True value (a
    reset that resets nothing); so does the native env, and the slots go on as they were."""
    envs, twin = (gym.make_vec(ID, num_envs=3, autoreset_mode="NextStep", **KW) for _ in range(2))
    w = np.full((3, KW["n_uavs"]), 0.5)
    for e in (envs, twin):
        e.reset(seed=0)
        e.step(w)
    with pytest.raises(ValueError, match=r"options\['reset_mask'\] has no True value"):
        envs.reset(options={"reset_mask": np.zeros(3, bool)})
    for a, b in zip(envs.step(w), twin.step(w), strict=True):
        if isinstance(a, dict):
            for key in INFO_KEYS:
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:
            np.testing.assert_array_equal(a, b)
    if GYM_VERSION >= (1, 1):  # the convention followed (SyncVectorEnv has reset_mask from 1.1)
        sync = gym.make_vec(ID, num_envs=3, vectorization_mode="sync", **KW)
        sync.reset(seed=0)
        # a ValueError from gymnasium 1.3, an AssertionError before
        with pytest.raises((ValueError, AssertionError), match=r"reset_mask"):
            sync.reset(options={"reset_mask": np.zeros(3, bool)})


def test_a_vector_env_beyond_the_batch_memory_is_refused_when_built():
    """10**12 slots used to die in numpy's MemoryError while building: refused, sized, named."""
    with pytest.raises(ValueError, match=r"a batch of 1000000000000 fleets .* MAX_BATCH_BYTES"):
        gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=10**12, n_uavs=4)
