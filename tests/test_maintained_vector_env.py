"""The native vector env of ``uav_fleet/MaintainedFleetAllocation-v0`` (issue 26) and the partial
reset of its core, ``MaintainedFleets.reset_fleets``: each slot is the single env, bit for bit,
across auto-resets in every autoreset mode, also where slots end at different missions."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import env_checker
from test_maintained_allocation_env import OBSERVATION_WRAPPERS, assert_same_output

import uav_fleet_env  # noqa: F401  (registers the ids)
from uav_fleet_env import uav_fleet_v1
from uav_fleet_env.batched import (
    AutoresetMode,
    MaintainedFleetAllocationVectorEnv,
    make_maintained_allocation_vec_env,
)
from uav_fleet_env.batched.maintained_vector import INFO_KEYS
from uav_fleet_env.core import MaintainedFleets, scenario_params
from uav_fleet_env.observation import (
    AVAILABILITY_FEATURES,
    maintained_agent_observations,
    maintained_obs_dim,
    maintained_state,
    maintained_state_dim,
)

ID = "uav_fleet/MaintainedFleetAllocation-v0"
MODES = [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED]
GYM_VERSION = tuple(int(x) for x in gym.__version__.split(".")[:2])
# Long missions: failures within a few missions (queues, refused requests, renewals, the whole
# fleet down); attrition's episodes end at their last UAV's loss, each slot at its own mission.
# prescriptive: its lulls and surges scaled to max_distance 600, a noisy forecast within the
# horizon (the noise of each mission is drawn per slot: indexed by the slot's own mission count).
BUSY_DEMAND = {
    "lull_distance": (90.0, 210.0),
    "surge_distance": (570.0, 600.0),
    "fleet_range": 600.0,
    "forecast": 5,
    "forecast_noise": 0.2,
}
SCENARIO_KW = {
    "maintenance": {"n_uavs": 3, "max_distance": 600.0, "uav_range": 250.0, "max_cycles": 7},
    "repair": {"n_uavs": 3, "max_distance": 600.0, "max_cycles": 6},
    "attrition": {"n_uavs": 2, "max_distance": 600.0, "max_cycles": 9},
    "prescriptive": {"n_uavs": 3, "max_distance": 600.0, "max_cycles": 7, "demand": BUSY_DEMAND},
}
STEPS = 36


def random_actions(b: int, n: int, steps: int, seed: int = 0, encoding: str = "weight"):
    """(steps, B, 2N) float32: share weights (some rows all zero: the equal split), or logits,
    then maintenance requests (about one in four)."""
    rng = np.random.default_rng(seed)
    if encoding == "logit":
        w = rng.uniform(-7.0, 7.0, (steps, b, n))
    else:
        w = rng.uniform(0.0, 1.5, (steps, b, n))
        w[rng.random((steps, b)) < 0.1] = 0.0
    m = (rng.random((steps, b, n)) < 0.25).astype(float)
    return np.concatenate([w, m], axis=2).astype(np.float32)


def single_envs_reference(b, seed, actions, mode, kw):
    """What B single envs ``gym.make(ID, **kw)`` do under ``mode``: slot j is reset(seed=seed + j),
    later reset(). Per step and slot: ``obs``, ``reward``, ``term``, ``trunc``, ``info`` as the
    vector env must return them, ``final`` (obs, info) of an episode that ended (SameStep), and
    ``reset`` (obs, info) of the caller's reset of an ended slot (Disabled)."""
    envs = [gym.make(ID, **kw) for _ in range(b)]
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


def assert_info_row(vec_info: dict, j: int, single: dict, where: str = "") -> None:
    """Row ``j`` of the vector env's infos is the single env's info: keys, values, dtypes."""
    assert list(single) == list(INFO_KEYS)
    for key in INFO_KEYS:
        assert vec_info[f"_{key}"][j], f"{where} {key}: mask"
        np.testing.assert_array_equal(vec_info[key][j], single[key], err_msg=f"{where} {key}")
        assert vec_info[key][j].dtype == np.asarray(single[key]).dtype, f"{where} {key}"


def assert_obs_row(vec_obs, j, single, where=""):
    assert vec_obs[j].tobytes() == np.asarray(single).tobytes(), where


# -- the vector env equals B single envs ---------------------------------------------------------
@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("scenario", sorted(SCENARIO_KW))
def test_vector_env_equals_single_envs_bit_for_bit(scenario, mode):
    """Every slot's whole trajectory, several auto-resets deep, is the single env's: the
    observations (bytes), rewards, flags and infos, final ones in SameStep, the caller's
    partial resets in Disabled."""
    b, seed = 4, 3
    kw = {"scenario": scenario, **SCENARIO_KW[scenario]}
    actions = random_actions(b, kw["n_uavs"], STEPS, seed=len(scenario))
    first, steps = single_envs_reference(b, seed, actions, mode, kw)
    envs = gym.make_vec(ID, num_envs=b, autoreset_mode=mode.value, **kw)
    assert isinstance(envs, MaintainedFleetAllocationVectorEnv)
    obs, infos = envs.reset(seed=seed)
    for j, (o, i) in enumerate(first):
        assert_obs_row(obs, j, o)
        assert_info_row(infos, j, i)
    ends = np.zeros(b, int)
    end_steps, kinds = set(), set()
    for t, rows in enumerate(steps):
        obs, rewards, terms, truncs, infos = envs.step(actions[t])
        assert obs.dtype == np.float32 and rewards.dtype == np.float64
        assert terms.dtype == truncs.dtype == np.bool_
        assert ("final_obs" in infos) == any(row["final"] is not None for row in rows)
        for j, row in enumerate(rows):
            where = f"step {t} slot {j}"
            assert_obs_row(obs, j, row["obs"], where)
            assert rewards[j] == row["reward"], where
            assert terms[j] == row["term"] and truncs[j] == row["trunc"], where
            assert_info_row(infos, j, row["info"], where)
            if "final_obs" in infos:
                ended = row["final"] is not None
                assert infos["_final_obs"][j] == infos["_final_info"][j] == ended, where
                if ended:
                    assert_obs_row(infos["final_obs"], j, row["final"][0], where)
                    assert_info_row(infos["final_info"], j, row["final"][1], where)
            if row["term"] or row["trunc"]:
                ends[j] += 1
                end_steps.add((j, t))
                kinds.add("term" if row["term"] else "trunc")
        if mode == AutoresetMode.DISABLED and (terms | truncs).any():
            before = obs
            obs, infos = envs.reset(options={"reset_mask": terms | truncs})
            for j, row in enumerate(rows):
                if row["reset"] is None:
                    assert_obs_row(obs, j, before[j])
                    assert not infos["_health"][j]
                else:
                    assert_obs_row(obs, j, row["reset"][0])
                    assert_info_row(infos, j, row["reset"][1])
    assert ends.min() >= 2, "every slot must go through auto-resets"
    if scenario == "attrition":
        assert "term" in kinds, "attrition episodes end when the last UAV is lost"
        by_step = {}
        for j, t in end_steps:
            by_step.setdefault(t, set()).add(j)
        assert any(len(s) < b for s in by_step.values()), "slots must end at different steps"
    envs.close()


@pytest.mark.parametrize(
    "mode", [None, *MODES[:2]], ids=lambda m: "default" if m is None else m.value
)
@pytest.mark.parametrize("scenario", ["maintenance", "attrition"])
def test_vector_env_equals_gymnasiums_sync_vector_env(scenario, mode):
    """The same outputs as Gymnasium's SyncVectorEnv of the single envs, bit for bit, across
    auto-resets: the infos' keys, masks, dtypes and values, final_obs and final_info included."""
    if mode is not None and GYM_VERSION < (1, 1):
        pytest.skip("SyncVectorEnv has autoreset modes from gymnasium 1.1")
    b = 3
    kw = {"scenario": scenario, **SCENARIO_KW[scenario]}
    vkw = {} if mode is None else {"autoreset_mode": mode}
    sync = gym.make_vec(ID, num_envs=b, vectorization_mode="sync", vector_kwargs=vkw, **kw)
    native = gym.make_vec(ID, num_envs=b, **vkw, **kw)
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space
    assert native.observation_space == sync.observation_space
    assert native.action_space == sync.action_space
    assert_same_output(native.reset(seed=5), sync.reset(seed=5))
    keys = set()
    for a in random_actions(b, kw["n_uavs"], 24, seed=2):
        out = native.step(a)
        assert_same_output(out, sync.step(a))
        keys.add(frozenset(out[4]))
    if native.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
        assert len(keys) == 2, "steps with and without final_obs"
    sync.close()
    native.close()


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
def test_logits_and_seed_lists_and_later_resets_are_the_single_envs():
    """action_encoding="logit", reset(seed=[...]) (ints and None), then reset() without a seed:
    each slot's next episode of its own root, as the single env's next reset()."""
    b, kw = 3, {"scenario": "maintenance", "action_encoding": "logit", **SCENARIO_KW["repair"]}
    envs = gym.make_vec(ID, num_envs=b, **kw)
    singles = [gym.make(ID, **kw) for _ in range(b)]
    actions = random_actions(b, kw["n_uavs"], 8, seed=9, encoding="logit")
    for seeds in ([4, 0, 8], None):
        obs, infos = envs.reset(seed=seeds)
        for j, env in enumerate(singles):
            o, i = env.reset(seed=None if seeds is None else seeds[j])
            assert_obs_row(obs, j, o)
            assert_info_row(infos, j, i)
        for a in actions[: 5 if seeds is None else 4]:  # no episode ends (max_cycles 6)
            obs, rewards, *_, infos = envs.step(a)
            for j, env in enumerate(singles):
                o, r, _, _, i = env.step(a[j])
                assert_obs_row(obs, j, o)
                assert rewards[j] == r
                assert_info_row(infos, j, i)


@pytest.mark.parametrize("wrap", OBSERVATION_WRAPPERS.values(), ids=OBSERVATION_WRAPPERS)
def test_default_mode_goes_through_gymnasiums_observation_wrappers(wrap):
    kw = {"scenario": "attrition", **SCENARIO_KW["attrition"]}
    wrapped = wrap(gym.make_vec(ID, num_envs=2, **kw))
    obs, _ = wrapped.reset(seed=0)
    assert obs.shape == wrapped.observation_space.shape
    ends = 0
    for a in random_actions(2, 2, 20, seed=1):
        obs, _, terms, truncs, _ = wrapped.step(a)
        assert obs.shape == wrapped.observation_space.shape and np.isfinite(obs).all()
        ends += int((terms | truncs).sum())
    assert ends >= 2


# -- Gymnasium's checks, where they apply to a vector env ----------------------------------------
def test_gymnasiums_env_checks_pass():
    envs = gym.make_vec(ID, num_envs=1, **SCENARIO_KW["maintenance"])
    for space, kind in ((envs.single_observation_space, "observation"),
                        (envs.single_action_space, "action")):  # fmt: skip
        getattr(env_checker, f"check_{kind}_space")(space)
    env_checker.check_reset_return_type(envs)
    env_checker.check_reset_options(envs)
    env_checker.check_reset_seed_determinism(envs)
    env_checker.check_returned_data_not_reused(envs)
    # The same, batched: reset(seed) is deterministic, observations lie in the space and no
    # two calls share an object (their observations, infos, final_obs and final_info).
    for mode in ("NextStep", "SameStep"):
        envs = gym.make_vec(ID, num_envs=3, autoreset_mode=mode, **SCENARIO_KW["maintenance"])
        envs.action_space.seed(0)
        calls = [envs.reset(seed=1)]
        assert calls[0][0] in envs.observation_space
        for _ in range(12):
            obs, rewards, _, _, infos = envs.step(envs.action_space.sample())
            assert obs in envs.observation_space and np.isfinite(rewards).all()
            calls.append((obs, infos))
        for (o1, i1), (o2, i2) in itertools.pairwise(calls):
            assert not env_checker.data_shares_objects(o1, o2)
            assert not env_checker.data_shares_objects(i1, i2)
        again = envs.reset(seed=1)
        assert env_checker.data_equivalence(again, calls[0], exact=True)
        assert not env_checker.data_shares_objects(again, calls[0])


def test_spaces_attributes_and_render_are_the_single_envs():
    kw = {"scenario": "repair", "render_mode": "ansi", **SCENARIO_KW["repair"]}
    native = gym.make_vec(ID, num_envs=3, **kw)
    sync = gym.make_vec(ID, num_envs=3, vectorization_mode="sync", **kw)
    names = ("n_uavs", "max_cycles", "scenario", "params", "action_encoding", "render_mode")
    for name in (*names, "observation_space", "action_space"):
        assert native.get_attr(name) == sync.get_attr(name), name
    assert native.call("max_cycles") == sync.call("max_cycles")
    assert native.call("check_action", [1, 1, 1, 0, 0, 1]) == (None, None, None)
    with pytest.raises(ValueError, match="invalid share weight for uav_1"):
        native.call("check_action", [1, -1, 1, 0, 0, 1])
    native.reset(seed=0)
    sync.reset(seed=0)
    for a in random_actions(3, 3, 4, seed=3):
        native.step(a)
        sync.step(a)
    assert native.get_attr("num_moves") == sync.get_attr("num_moves") == (4, 4, 4)
    for j, (ours, theirs) in enumerate(
        zip(native.call("render"), sync.call("render"), strict=True)
    ):
        assert ours == f"slot {j}, " + theirs  # the single env's frame, the slot named
    pictures = gym.make_vec(ID, num_envs=2, render_mode="rgb_array", n_uavs=2)
    pictures.reset(seed=0)
    frames = pictures.render()
    assert len(frames) == 2 and frames[0].ndim == 3 and frames[0].dtype == np.uint8
    for envs in (native, sync):
        envs.set_attr("tag", ["a", "b", "c"])
        assert envs.get_attr("tag") == ("a", "b", "c")
        with pytest.raises(ValueError, match="Got `2` values for 3 environments"):
            envs.set_attr("tag", ["a", "b"])
    with pytest.raises(AttributeError, match="scenario is fixed when the env is built"):
        native.set_attr("scenario", "attrition")
    with pytest.raises(AttributeError, match=r"'speed'.*'max_cycles'"):
        native.get_attr("speed")


# -- bad input -------------------------------------------------------------------------------------
def test_bad_arguments_are_refused_as_the_single_env_refuses_them():
    with pytest.raises(TypeError, match="did you mean 'n_uavs'"):
        gym.make_vec(ID, num_envs=2, n_uav=3)
    with pytest.raises(TypeError, match="did you mean 'hangar_slots'"):
        make_maintained_allocation_vec_env(2, hangar_slot=3)
    with pytest.raises(TypeError, match="did you mean 'max_cycles'"):
        gym.make_vec(ID, num_envs=2, max_cycle=3)
    with pytest.raises(ValueError, match="unknown scenario 'maintenace'; did you mean"):
        gym.make_vec(ID, num_envs=2, scenario="maintenace")
    with pytest.raises(ValueError, match="max_cycles"):
        gym.make_vec(ID, num_envs=2, max_cycles=0)
    with pytest.raises(ValueError, match="maintenance_time=10 must be < repair_time=10"):
        gym.make_vec(ID, num_envs=2, maintenance_time=10)
    with pytest.raises(ValueError, match="autoreset_mode='Sometimes'"):
        gym.make_vec(ID, num_envs=2, autoreset_mode="Sometimes")
    with pytest.raises(ValueError, match="'human' is the single env's"):
        gym.make_vec(ID, num_envs=2, render_mode="human")
    with pytest.raises(ValueError, match="action_encoding='logits' is unknown"):
        gym.make_vec(ID, num_envs=2, action_encoding="logits")
    for bad in (0, -1, 2.5, float("nan")):
        with pytest.raises(ValueError, match="num_envs"):
            gym.make_vec(ID, num_envs=bad)
    for bad in ("3", True, None):
        with pytest.raises(TypeError, match="num_envs must be an integer"):
            gym.make_vec(ID, num_envs=bad)
    with pytest.raises(
        ValueError, match=r"num_envs=10000000 is more than the \d+ fleets of 4 UAVs"
    ):
        gym.make_vec(ID, num_envs=10**7)
    with pytest.raises(ValueError, match=r"num_envs=2\*\*1328 is more than"):
        gym.make_vec(ID, num_envs=10**400)
    assert gym.make_vec(ID, num_envs=2.0, n_uavs=2).num_envs == 2


@pytest.mark.parametrize(
    "slot, index, value, match",
    [
        (1, 1, np.nan, r"slot 1: step\(\): invalid share weight for uav_1: nan is NaN"),
        (0, 2, -1.0, r"slot 0: .*share weight for uav_2: -1.0 is negative"),
        (2, 0, np.inf, r"slot 2: .*share weight for uav_0: inf is inf"),
        (2, 4, np.nan, r"slot 2: step\(\): maintenance request of uav_1 is NaN"),
    ],
)
def test_bad_actions_name_the_slot_and_the_uav_and_move_no_slot(slot, index, value, match):
    envs, twin = (gym.make_vec(ID, num_envs=3, n_uavs=3) for _ in range(2))
    for e in (envs, twin):
        e.reset(seed=0)
    good = np.ones((3, 6)) * [1, 1, 1, 0, 0, 0]
    bad = good.copy()
    bad[slot, index] = value
    if slot < 2:
        bad[slot + 1, 0] = np.nan  # (a later slot's error: not the one named)
    with pytest.raises(ValueError, match=match):
        envs.step(bad)
    assert not envs.num_moves.any()
    assert_same_output(envs.step(good), twin.step(good))


@pytest.mark.parametrize("encoding", ["weight", "logit"])
def test_action_errors_are_the_single_envs_word_for_word(encoding):
    """The vector env words its action errors itself (the engine imports no view): they are
    the single env's, with the slot in front, and check_action is the single env's."""
    envs = gym.make_vec(ID, num_envs=2, n_uavs=3, action_encoding=encoding)
    single = gym.make(ID, n_uavs=3, action_encoding=encoding).unwrapped
    envs.reset(seed=0)
    single.reset(seed=0)
    good = np.array([0.5, 1.0, 0.0, 0.0, 1.0, 0.6])
    bad_values = [np.nan, np.inf, -np.inf, -1.0, -0.0, 7.0, 0.5]
    cases = [(i, v) for i in range(6) for v in bad_values]
    cases += [((0, 4), (np.nan, np.nan)), ((5, 1), (np.nan, -2.0)), ((2, 3), (np.inf, np.nan))]
    for index, value in cases:
        row = good.copy()
        row[np.atleast_1d(index)] = value
        try:
            single.check_action(row)
            expected = None
        except ValueError as err:
            expected = str(err)
        for check in (envs.unwrapped.check_action, lambda r: envs.call("check_action", r)):
            try:
                check(row)
                got = None
            except ValueError as err:
                got = str(err)
            assert got == expected, (index, value)
        batch = np.stack([good, row])
        if expected is None:
            envs.step(batch)  # taken
        else:
            with pytest.raises(ValueError) as info:
                envs.step(batch)
            assert str(info.value) == f"slot 1: {expected}"
    for bad in (np.ones(5), np.ones((2, 3)), np.ones(6, bool), [1, 2, "3", 4, 5, 6]):
        with pytest.raises((TypeError, ValueError)) as theirs:
            single.check_action(bad)
        with pytest.raises(theirs.type) as ours:
            envs.unwrapped.check_action(bad)
        assert str(ours.value) == str(theirs.value)


def test_bad_action_shapes_types_and_call_order():
    envs = gym.make_vec(ID, num_envs=2, n_uavs=2, action_encoding="logit")
    with pytest.raises(RuntimeError, match="before reset"):
        envs.step(np.zeros((2, 4)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"slot 1: .*share logit for uav_0: inf is inf"):
        envs.step(np.array([[1, -9, 0, 1], [np.inf, 0, 0, 0]]))
    with pytest.raises(ValueError, match=r"actions have shape \(2, 3\); expected \(2, 4\)"):
        envs.step(np.ones((2, 3)))
    with pytest.raises(TypeError, match="actions have dtype bool"):
        envs.step(np.ones((2, 4), bool))
    with pytest.raises(ValueError, match=r"actions are .*; expected \(2, 4\)"):
        envs.step([[1, 1, 0, 0], [1, 1, 0]])
    assert not envs.num_moves.any()
    with pytest.raises(ValueError, match=r"reset_mask'\] has no True value"):
        envs.reset(options={"reset_mask": np.zeros(2, bool)})
    with pytest.raises(TypeError, match="reset_mask"):
        envs.reset(options={"reset_mask": [True, False]})
    disabled = gym.make_vec(ID, num_envs=2, n_uavs=2, max_cycles=1, autoreset_mode="Disabled")
    disabled.reset(seed=0)
    disabled.step(np.ones((2, 4)))
    with pytest.raises(RuntimeError, match=r"slot\(s\) \[0, 1\] ended their episode"):
        disabled.step(np.ones((2, 4)))
    envs.close()
    with pytest.raises(RuntimeError, match="after close"):
        envs.step(np.zeros((2, 4)))


# -- the core's partial reset --------------------------------------------------------------------
CORE_KW = {
    "maintenance": dict(mission={"max_distance": 600.0}),
    "repair": dict(mission={"max_distance": 600.0}),
    "attrition": dict(mission={"max_distance": 300.0}),
    "prescriptive": dict(mission={"max_distance": 600.0}),
}


def _fleets(scenario: str, n: int = 3) -> MaintainedFleets:
    demand = {"demand": BUSY_DEMAND} if scenario == "prescriptive" else {}
    params = scenario_params(scenario, max_cycles=40, uav_range=250.0, **demand)
    return MaintainedFleets(n, params, **CORE_KW[scenario])


def _moves(steps: int, b: int, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.random((b, n)), rng.random((b, n)) < 0.15) for _ in range(steps)]


def _fleet_state(sim: MaintainedFleets, j: int, streams: bool = True) -> dict:
    """Everything of fleet ``j`` of ``sim`` (arrays, renewal streams; with ``streams``, the
    mission and noise generators and their buffered draws, which depend on the position in
    the batch's chunk: a fresh batch's are compared by flying the missions instead)."""
    s = {name: np.array(getattr(sim, name)[j]) for name in MaintainedFleets._STATE_ARRAYS}
    for name in ("_demand", "_demand_noise"):  # (the episode's whole demand: drawn at reset)
        if getattr(sim, name) is not None:
            s[name] = getattr(sim, name)[j].copy()
    s["forecast"] = sim.forecast()[j]
    s["log_severity"] = sim._log_severity[j].copy()
    s["legs"] = [x[j] for x in sim.upcoming_legs()]
    root = sim._renewal_roots[j]
    s["root"] = (root.entropy, tuple(root.spawn_key), root.pool_size, root.n_children_spawned)
    s["gens"] = {i: g.bit_generator.state for i, g in sim._renewal_gens[j].items()}
    st = sim._streams
    assert st is not None
    if streams:
        s["stream"] = [g.bit_generator.state for g in st._gens[j]]
        s["chunk"] = [st._uniform[j, st._pos :], st._noise[j, st._pos :]]
    return s


def _assert_same(a, b, where=""):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{k}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), where
    else:
        assert a == b, where


def _assert_same_outcome(out_a, ja, out_b, jb, where=""):
    for field in out_a.__dataclass_fields__:
        x, y = getattr(out_a, field)[ja], getattr(out_b, field)[jb]
        assert np.asarray(x).tobytes() == np.asarray(y).tobytes(), f"{where} {field}"


@pytest.mark.parametrize("scenario", ["maintenance", "repair", "attrition", "prescriptive"])
@pytest.mark.parametrize("steps_before", [0, 5, 15, 16, 23])
def test_reset_fleets_is_a_fresh_reset_and_leaves_the_others_alone(scenario, steps_before):
    """Slots reset mid-batch (anywhere in the noise buffer's chunk, with queues, renewals and
    done fleets about) run exactly the episode of a fresh ``reset([seed])``; the other slots
    are untouched bit for bit and go on as a twin batch without the reset."""
    b, n = 5, 3
    sim, twin = _fleets(scenario), _fleets(scenario)
    for s in (sim, twin):
        s.reset([10, 11, 12, 13, 14])
    for w, m in _moves(steps_before, b, n, seed=1):
        sim.step(w, m)
        twin.step(w, m)
    reset, kept = [3, 1], [0, 2, 4]
    seeds = [77, np.random.SeedSequence(78)]
    fresh = [_fleets(scenario) for _ in reset]
    for f, seed in zip(fresh, [77, np.random.SeedSequence(78)], strict=True):
        f.reset([seed])
    sim.reset_fleets(reset, seeds)
    for j in kept:
        _assert_same(_fleet_state(sim, j), _fleet_state(twin, j), f"kept slot {j}")
    for j, f in zip(reset, fresh, strict=True):
        _assert_same(_fleet_state(sim, j, False), _fleet_state(f, 0, False), f"reset slot {j}")
    renewed = 0
    for t, (w, m) in enumerate(_moves(30, b, n, seed=2)):
        out, out_twin = sim.step(w, m), twin.step(w, m)
        for j in kept:
            _assert_same_outcome(out, j, out_twin, j, f"mission {t} kept slot {j}")
        for j, f in zip(reset, fresh, strict=True):
            _assert_same_outcome(out, j, f.step(w[j : j + 1], m[j : j + 1]), 0, f"mission {t}")
        renewed += int(np.count_nonzero(out.returned[reset]))
    for j, f in zip(reset, fresh, strict=True):
        _assert_same(_fleet_state(sim, j, False), _fleet_state(f, 0, False), f"slot {j} at the end")
    if scenario != "attrition":
        assert renewed, "the reset slots' renewal streams must be used"


def test_reset_fleets_repeated_and_negative_slots_are_reset_in_order():
    """A slot given twice is reset twice (the last seed stays; a SeedSequence given twice is
    spawned from twice); a negative index counts from the end."""
    sim, ref = _fleets("repair"), _fleets("repair")
    for s in (sim, ref):
        s.reset([1, 2, 3, 4])
        for w, m in _moves(6, 4, 3, seed=0):
            s.step(w, m)
    seq, seq_ref = np.random.SeedSequence(5), np.random.SeedSequence(5)
    sim.reset_fleets([1, -1, 1], [seq, 6, seq])
    for i, seed in ((1, seq_ref), (3, 6), (1, seq_ref)):
        ref.reset_fleets([i], [seed])
    assert seq.n_children_spawned == seq_ref.n_children_spawned == 8  # (4 streams per reset)
    for j in range(4):
        _assert_same(_fleet_state(sim, j), _fleet_state(ref, j), f"slot {j}")
    sim.reset_fleets([], [])
    sim.reset_fleets(np.array([], dtype=np.int64), [])
    for j in range(4):
        _assert_same(_fleet_state(sim, j), _fleet_state(ref, j), f"slot {j}")


def test_reset_fleets_bad_indices_and_seeds_are_clear_errors_and_change_nothing():
    sim = _fleets("maintenance")
    with pytest.raises(RuntimeError, match=r"reset_fleets\(\) called before reset\(\)"):
        sim.reset_fleets([0], [1])
    sim.reset([1, 2, 3])
    sim.step(np.ones((3, 3)), np.eye(3, dtype=bool))
    before = [_fleet_state(sim, j) for j in range(3)]
    cases = [
        (([0, 1], [1]), ValueError, "2 indices but 1 seeds"),
        (([5], [1]), IndexError, "index 5 is out of bounds for axis 0 with size 3"),
        (([0, -4], [1, 2]), IndexError, "index -4 is out of bounds for axis 0 with size 3"),
        (([1.0], [1]), TypeError, "indices must be integers"),
        (([True], [1]), TypeError, "indices must be integers"),
        ((np.array([True]), [1]), TypeError, "indices must be integers, got dtype bool"),
        ((np.array([[0]]), [1]), ValueError, "one-dimensional"),
        ((0, [1]), TypeError, "indices must be a sequence of slot numbers"),
        (([0, 1], [1, -2]), ValueError, "non-negative"),
        (([0, 1], [1, "x"]), TypeError, "SeedSequence"),
    ]
    for args, exc, match in cases:
        with pytest.raises(exc, match=match):
            sim.reset_fleets(*args)
        for j in range(3):
            _assert_same(_fleet_state(sim, j), before[j], f"{args}: slot {j}")


def test_reset_is_unchanged_by_the_shared_initialiser():
    """reset() draws what it drew before reset_fleets shared its code: reset([s]) of a batch
    of one is slot s of a batch (the streams are per episode)."""
    many, one = _fleets("maintenance"), _fleets("maintenance")
    many.reset([7, 8, 9])
    one.reset([8])
    _assert_same(_fleet_state(many, 1), _fleet_state(one, 0))


# -- the observation layouts -----------------------------------------------------------------------
@pytest.mark.parametrize("observe_fleet", [False, True])
@pytest.mark.parametrize("scenario", ["maintenance", "attrition", "prescriptive"])
def test_batched_layouts_are_the_parallel_envs_bit_for_bit(scenario, observe_fleet):
    """maintained_agent_observations / maintained_state of a batch are, row by row, the v1
    ParallelEnv's observations and state() (its own fleet in a batch of one)."""
    kw = {"scenario": scenario, **SCENARIO_KW[scenario], "max_cycles": 30}
    envs = [uav_fleet_v1.parallel_env(**kw, observe_fleet=observe_fleet) for _ in range(3)]
    batch = MaintainedFleets(envs[0].n_uavs, envs[0].params, mission=envs[0].sim.mission_params)
    obs = [e.reset(seed=j) for j, e in enumerate(envs)]
    batch.reset([0, 1, 2])
    n, c, h = envs[0].n_uavs, batch.n_components, batch.forecast_length
    assert h == (5 if scenario == "prescriptive" else 0)
    dim = maintained_obs_dim(n, c, observe_fleet, h)
    assert dim == envs[0].observation_spaces["uav_0"].shape[0]
    assert maintained_state_dim(n, c, h) == envs[0].state_space.shape[0]
    assert AVAILABILITY_FEATURES == ("up", "missions_until_back", "hangar_occupancy",
                                     "queued_repairs", "missions_elapsed")  # fmt: skip
    rng = np.random.default_rng(0)
    for t in range(30):
        mine = maintained_agent_observations(batch, observe_fleet)
        state = maintained_state(batch)
        assert mine.dtype == state.dtype == np.float32
        for j, e in enumerate(envs):
            ref = np.stack([obs[j][0][a] for a in e.possible_agents])
            assert mine[j].tobytes() == ref.tobytes(), f"mission {t} fleet {j}"
            assert state[j].tobytes() == e.state().tobytes(), f"mission {t} fleet {j}"
        if not all(e.agents for e in envs):
            break
        w, m = rng.random((3, n)), rng.random((3, n)) < 0.2
        batch.step(w, m)
        obs = [
            e.step({a: np.array([w[j, i], float(m[j, i])]) for i, a in enumerate(e.agents)})
            for j, e in enumerate(envs)
        ]


def test_vector_env_copies_nothing_it_keeps():
    """Mutating what a step returned changes nothing the env goes on with."""
    kw = SCENARIO_KW["maintenance"]
    envs, twin = (gym.make_vec(ID, num_envs=2, autoreset_mode="SameStep", **kw) for _ in range(2))
    actions = random_actions(2, 3, 12, seed=4)
    for e in (envs, twin):
        e.reset(seed=0)
    for a in actions:
        out = envs.step(a)
        ref = twin.step(a)
        assert_same_output(out, ref)
        for value in out[4].values():
            if isinstance(value, np.ndarray) and value.dtype != object:
                value[...] = 0
        out[0][...] = 0
