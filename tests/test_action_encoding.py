"""``action_encoding``: the default (``"weight"``) is today's task bit for bit; ``"logit"`` makes
every share action a softmax logit in ``Box(-LOGIT_BOUND, LOGIT_BOUND)`` in every API (v0
ParallelEnv and AEC, v1, the centralized view and its vector env, the native agent batch), the
v1 softmax runs over the UAVs that fly only, and bad input names the option."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import uav_fleet_env  # noqa: F401  (registers the Gymnasium ids)
from uav_fleet_env import UAVFleetAllocationEnv, uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.allocation import (
    ACTION_ENCODINGS,
    LOGIT_BOUND,
    check_action_encoding,
    logits_to_weights,
    share_bounds,
    weights_to_allocation,
)
from uav_fleet_env.batched import UAVFleetAgentBatch, UAVFleetAllocationVectorEnv
from uav_fleet_env.checks import build_simulator
from uav_fleet_env.core.maintenance import MaintainedFleets
from uav_fleet_env.observation import agent_observations

L = LOGIT_BOUND


def softmax(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    e = np.exp(x - x.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def _shares(infos: dict, agents: list[str]) -> np.ndarray:
    return np.array([infos[a]["share"] for a in agents])


# -- the default is today's behaviour, bit for bit ---------------------------------------------
def test_default_v0_episode_is_the_core_driven_by_weights_to_allocation():
    """A seeded episode of the default ParallelEnv is exactly the simulator stepped with
    ``weights_to_allocation(w)``: the allocation the env made before the option existed."""
    env = uav_fleet_v0.parallel_env(n_uavs=4, max_distance=200)
    sim = build_simulator(4, max_distance=200, n_hover_motors=4, degradation=None, mission=None)
    obs, _ = env.reset(seed=11)
    sim.reset([np.random.SeedSequence(11)])
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        w = rng.random(4).astype(np.float32)
        w[rng.random(4) < 0.2] = 0.0  # some zero weights, and now and then all of them
        if steps % 7 == 0:
            w[:] = 0.0
        obs, rewards, terms, _, infos = env.step(
            {a: w[i : i + 1] for i, a in enumerate(env.possible_agents)}
        )
        alloc = weights_to_allocation(w.astype(float))
        out = sim.step(alloc[None])
        assert _shares(infos, env.possible_agents).tolist() == alloc.tolist()
        assert rewards["uav_0"] == float(out.reward[0])
        assert terms["uav_0"] == bool(out.terminated[0])
        np.testing.assert_array_equal(infos["uav_0"]["health"], sim.health[0][0])
        mine = agent_observations(sim.health, *sim.upcoming_legs(), 200.0, False)[0]
        np.testing.assert_array_equal(np.stack(list(obs.values())), mine)
        steps += 1
    assert steps > 10 and terms["uav_0"]


def test_default_spaces_are_the_weight_boxes():
    for env in (
        uav_fleet_v0.parallel_env(n_uavs=3),
        uav_fleet_v0.parallel_env(n_uavs=3, action_encoding="weight"),
    ):
        assert env.action_encoding == "weight"
        assert env.action_space("uav_0") == gym.spaces.Box(0.0, 1.0, (1,), np.float32)
    assert uav_fleet_v1.parallel_env(n_uavs=3).action_space("uav_2") == gym.spaces.Box(
        0.0, 1.0, (2,), np.float32
    )
    assert UAVFleetAllocationEnv(n_uavs=3).action_space == gym.spaces.Box(
        0.0, 1.0, (3,), np.float32
    )
    assert UAVFleetAgentBatch(2, n_uavs=3).action_space == gym.spaces.Box(
        0.0, 1.0, (1,), np.float32
    )
    assert share_bounds("weight") == (0.0, 1.0) and ACTION_ENCODINGS[0] == "weight"


def test_explicit_weight_is_the_default_bit_for_bit_v1():
    """v1 default and ``action_encoding="weight"``: the same episode, and the same as the core
    stepped with the weights themselves (its masked normalisation)."""
    kw = {"n_uavs": 4, "max_cycles": 80, "agent_death": "mask"}
    a, b = (
        uav_fleet_v1.parallel_env(**kw),
        uav_fleet_v1.parallel_env(**kw, action_encoding="weight"),
    )
    a.reset(seed=4)
    b.reset(seed=4)
    core = MaintainedFleets(4, a.params)
    core.reset([np.random.SeedSequence(4)])
    rng = np.random.default_rng(2)
    while a.agents:
        w = rng.random(4)
        m = rng.random(4) < 0.05
        acts = {x: np.array([w[i], float(m[i])]) for i, x in enumerate(a.possible_agents)}
        ra, rb = a.step(acts), b.step(acts)
        out = core.step(w[None], m[None])
        for x in a.possible_agents:
            assert ra[4][x]["share"] == rb[4][x]["share"] == float(out.share[0][a._index[x]])
        assert ra[1] == rb[1]
    np.testing.assert_array_equal(a.sim.health, core.health)


def test_default_centralized_and_vector_views_unchanged():
    single = UAVFleetAllocationEnv(n_uavs=3)
    single.reset(seed=2)
    vec = UAVFleetAllocationVectorEnv(2, n_uavs=3)
    vec.reset(seed=2)
    w = np.array([0.0, 0.3, 0.9])
    *_, info = single.step(w)
    *_, vinfo = vec.step(np.stack([w, np.zeros(3)]))
    assert info["allocation"].tolist() == weights_to_allocation(w).tolist()
    assert vinfo["allocation"][0].tolist() == info["allocation"].tolist()
    assert vinfo["allocation"][1].tolist() == [1 / 3] * 3  # all zero: the equal split


# -- logits ------------------------------------------------------------------------------------
def test_logits_give_the_softmax_allocation_v0():
    env = uav_fleet_v0.parallel_env(n_uavs=5, action_encoding="logit")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        x = rng.uniform(-L, L, 5).astype(np.float32)
        *_, infos = env.step({a: x[i : i + 1] for i, a in enumerate(env.possible_agents)})
        share = _shares(infos, env.possible_agents)
        np.testing.assert_allclose(share, softmax(x.astype(float)), rtol=1e-12, atol=0)
        assert share.sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("value", [-L, -2.5, 0.0, 1.0, L, 9.0, -1e6])
def test_equal_logits_are_the_equal_split(value):
    env = uav_fleet_v0.parallel_env(n_uavs=4, action_encoding="logit")
    env.reset(seed=1)
    *_, infos = env.step({a: [value] for a in env.possible_agents})
    assert _shares(infos, env.possible_agents).tolist() == [0.25] * 4


def test_every_logit_moves_its_share_monotonically():
    """No flat region: raising one UAV's logit strictly raises its share and lowers every other
    one's, across the whole Box; beyond the bounds the logit is clipped."""
    others = np.array([0.7, -1.3, 2.0])
    grid = np.linspace(-L, L, 41)
    rows = np.array([np.r_[g, others] for g in grid])
    alloc = weights_to_allocation(logits_to_weights(rows))
    np.testing.assert_allclose(alloc, softmax(rows), rtol=1e-12)
    assert (np.diff(alloc[:, 0]) > 0).all()
    assert (np.diff(alloc[:, 1:], axis=0) < 0).all()
    # distinct allocations for distinct actions (no two of the grid coincide)
    assert len({tuple(r) for r in alloc.round(12)}) == len(grid)
    # the only degeneracy: a common shift of every logit
    np.testing.assert_allclose(
        weights_to_allocation(logits_to_weights(rows[:5] + 1.0)),  # still inside the Box
        weights_to_allocation(logits_to_weights(rows[:5])),
        rtol=1e-12,
    )
    clipped = weights_to_allocation(logits_to_weights(np.array([[7.0, 0.0], [L, 0.0]])))
    assert clipped[0].tolist() == clipped[1].tolist()
    assert clipped[0][1] == pytest.approx(1 / (1 + np.exp(L)), rel=1e-12)


def test_logit_weights_are_in_range_and_the_smallest_share():
    w = logits_to_weights(np.array([-L, L]))
    assert w.tolist() == [np.exp(-2 * L), 1.0]
    n = 8
    worst = weights_to_allocation(logits_to_weights(np.r_[-L, np.full(n - 1, L)]))
    assert worst[0] == pytest.approx(1 / (1 + (n - 1) * np.exp(2 * L)), rel=1e-12)


def test_aec_view_takes_logits():
    env = uav_fleet_v0.env(n_uavs=3, action_encoding="logit")
    env.reset(seed=0)
    assert env.action_space("uav_1") == gym.spaces.Box(-L, L, (1,), np.float32)
    x = {"uav_0": 2.0, "uav_1": 0.0, "uav_2": -2.0}
    for agent in env.agent_iter(3):
        env.step(np.array([x[agent]], np.float32))
    shares = [env.infos[a]["share"] for a in env.possible_agents]
    np.testing.assert_allclose(shares, softmax(np.array([2.0, 0.0, -2.0])), rtol=1e-6)


def test_centralized_view_and_vector_env_take_logits():
    single = UAVFleetAllocationEnv(n_uavs=4, action_encoding="logit")
    envs = gym.make_vec(
        "uav_fleet/UAVFleetAllocation-v0", num_envs=3, n_uavs=4, action_encoding="logit"
    )
    assert single.action_space == gym.spaces.Box(-L, L, (4,), np.float32)
    assert envs.single_action_space == single.action_space
    assert envs.action_space == gym.spaces.Box(-L, L, (3, 4), np.float32)
    single.reset(seed=0)
    envs.reset(seed=0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.uniform(-L, L, (3, 4)).astype(np.float32)
        obs, reward, term, trunc, info = single.step(x[0])
        vobs, vrew, *_, vinfo = envs.step(x)
        np.testing.assert_allclose(info["allocation"], softmax(x[0].astype(float)), rtol=1e-12)
        assert vinfo["allocation"][0].tolist() == info["allocation"].tolist()
        assert vrew[0] == reward
        if term or trunc:
            break
        np.testing.assert_array_equal(vobs[0], obs)
    envs.close()


def test_native_batch_is_the_parallel_env_with_logits():
    """Slot k of the agent batch with logits is ``uav_{k % N}`` of the logit ParallelEnv with
    seed s + k // N, bit for bit (allocations, observations, rewards)."""
    n, b = 3, 2
    batch = UAVFleetAgentBatch(b, n_uavs=n, action_encoding="logit")
    assert batch.action_space == gym.spaces.Box(-L, L, (1,), np.float32)
    envs = [uav_fleet_v0.parallel_env(n_uavs=n, action_encoding="logit") for _ in range(b)]
    obs, _ = batch.reset(seed=5)
    for j, e in enumerate(envs):
        e.reset(seed=5 + j)
    rng = np.random.default_rng(4)
    for _ in range(15):
        x = rng.uniform(-L, L, (b * n, 1)).astype(np.float32)
        obs, rewards, _, _, infos = batch.step(x)
        for j, e in enumerate(envs):
            o, r, t, _, inf = e.step({a: x[j * n + i] for i, a in enumerate(e.possible_agents)})
            for i, a in enumerate(e.possible_agents):
                assert infos[j * n + i]["share"] == inf[a]["share"]
                assert rewards[j * n + i] == r[a]
                if not t[a]:
                    np.testing.assert_array_equal(obs[j * n + i], o[a])
            if t["uav_0"]:
                e.reset()
    copied = UAVFleetAgentBatch.from_parallel_env(envs[0], 2)
    assert copied.action_encoding == "logit" and copied.action_space == batch.action_space


def test_native_sb3_vec_env_takes_the_option():
    pytest.importorskip("stable_baselines3")
    from uav_fleet_env.wrappers import make_native_sb3_vec_env

    venv = make_native_sb3_vec_env(num_envs=2, n_uavs=3, action_encoding="logit")
    assert venv.action_space == gym.spaces.Box(-L, L, (1,), np.float32)
    same = make_native_sb3_vec_env(uav_fleet_v0.parallel_env(n_uavs=3, action_encoding="logit"), 2)
    assert same.action_space == venv.action_space
    venv.reset()
    _, _, _, infos = venv.step(np.array([[1.0], [0.0], [0.0], [0.0], [0.0], [0.0]], np.float32))
    np.testing.assert_allclose(
        [i["share"] for i in infos[:3]], softmax(np.array([1.0, 0.0, 0.0])), rtol=1e-12
    )
    with pytest.raises(ValueError, match="action_encoding"):
        make_native_sb3_vec_env(num_envs=2, n_uavs=3, action_encoding="softmax")


# -- v1: softmax over the UAVs that fly --------------------------------------------------------
@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_v1_softmax_over_flying_uavs_only(agent_death):
    env = uav_fleet_v1.parallel_env(n_uavs=4, agent_death=agent_death, action_encoding="logit")
    space = env.action_space("uav_0")
    assert space == gym.spaces.Box(
        np.array([-L, 0.0], np.float32), np.array([L, 1.0], np.float32), (2,), np.float32
    )
    env.reset(seed=0)
    x = np.array([1.5, 4.0, -0.5, 0.0])
    # uav_1 (the largest logit) starts maintenance: it does not fly, the others share softmax
    acts = {a: [x[i], 1.0 if a == "uav_1" else 0.0] for i, a in enumerate(env.possible_agents)}
    *_, infos = env.step(acts)
    assert infos["uav_1"]["maintenance_started"]
    share = _shares(infos, env.possible_agents)
    assert share[1] == 0.0
    np.testing.assert_allclose(share[[0, 2, 3]], softmax(x[[0, 2, 3]]), rtol=1e-12)
    # next mission: uav_1 is down (in maintenance); in "mask" its logit is read and ignored
    assert ("uav_1" in env.agents) == (agent_death == "mask")
    acts = {a: [x[int(a[-1])], 0.0] for a in env.agents}
    if agent_death == "mask":
        acts["uav_1"] = [L, 0.0]
    *_, infos = env.step(acts)
    if agent_death == "mask":
        assert infos["uav_1"]["share"] == 0.0 and not infos["uav_1"]["flew"]
    else:
        assert "uav_1" not in infos  # it did not act
    share = _shares(infos, ["uav_0", "uav_2", "uav_3"])
    np.testing.assert_allclose(share, softmax(x[[0, 2, 3]]), rtol=1e-12)


def test_v1_equal_logits_equal_split_among_flyers_and_aec_bounds():
    env = uav_fleet_v1.parallel_env(n_uavs=3, action_encoding="logit")
    env.reset(seed=1)
    *_, infos = env.step({"uav_0": [2.0, 0.0], "uav_1": [2.0, 0.0], "uav_2": [-3.0, 1.0]})
    share = _shares(infos, env.possible_agents)
    assert share[2] == 0.0 and share[0] == share[1] == 0.5
    aec = uav_fleet_v1.env(n_uavs=3, action_encoding="logit")
    assert aec.action_space("uav_0") == env.action_space("uav_0")


# -- errors ------------------------------------------------------------------------------------
MAKERS = {
    "v0": lambda enc: uav_fleet_v0.parallel_env(n_uavs=2, action_encoding=enc),
    "v0-aec": lambda enc: uav_fleet_v0.env(n_uavs=2, action_encoding=enc),
    "v1": lambda enc: uav_fleet_v1.parallel_env(n_uavs=2, action_encoding=enc),
    "central": lambda enc: gym.make("uav_fleet/UAVFleetAllocation-v0", action_encoding=enc),
    "vector": lambda enc: gym.make_vec(
        "uav_fleet/UAVFleetAllocation-v0", num_envs=2, action_encoding=enc
    ),
    "batch": lambda enc: UAVFleetAgentBatch(2, action_encoding=enc),
}


@pytest.mark.parametrize("api", sorted(MAKERS))
def test_unknown_encoding_is_refused_naming_the_option(api):
    with pytest.raises(
        ValueError, match=r"action_encoding='logits' is unknown.*did you mean 'logit'"
    ):
        MAKERS[api]("logits")
    with pytest.raises(ValueError, match=r"action_encoding='softmax' is unknown; choose one of"):
        MAKERS[api]("softmax")
    with pytest.raises(TypeError, match="action_encoding must be one of"):
        MAKERS[api](None)


def test_check_action_encoding():
    assert [check_action_encoding(e) for e in ACTION_ENCODINGS] == ["weight", "logit"]
    assert share_bounds("logit") == (-L, L)
    with pytest.raises(ValueError, match="action_encoding='Logit' is unknown"):
        share_bounds("Logit")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_logits_are_refused_naming_the_agent_and_the_option(bad):
    what = "NaN" if np.isnan(bad) else "inf"
    env = uav_fleet_v0.parallel_env(n_uavs=3, action_encoding="logit")
    env.reset(seed=0)
    with pytest.raises(
        ValueError,
        match=rf"invalid share logit for uav_1: .* is {what}; with action_encoding='logit'",
    ):
        env.step({"uav_0": [0.0], "uav_1": [bad], "uav_2": [1.0]})
    v1 = uav_fleet_v1.parallel_env(n_uavs=3, action_encoding="logit")
    v1.reset(seed=0)
    with pytest.raises(ValueError, match=rf"step\(\): invalid share logit for uav_2: .* is {what}"):
        v1.step({"uav_0": [0.0, 0.0], "uav_1": [0.0, 0.0], "uav_2": [bad, 0.0]})
    central = UAVFleetAllocationEnv(n_uavs=3, action_encoding="logit")
    central.reset(seed=0)
    with pytest.raises(
        ValueError, match=rf"share logit for entry 0: .* is {what}.*action_encoding"
    ):
        central.step(np.array([bad, 0.0, 0.0]))
    vec = UAVFleetAllocationVectorEnv(2, n_uavs=3, action_encoding="logit")
    vec.reset(seed=0)
    x = np.zeros((2, 3))
    x[1, 2] = bad
    with pytest.raises(ValueError, match=rf"slot 1: invalid share logit for uav_2: .* is {what}"):
        vec.step(x)
    batch = UAVFleetAgentBatch(2, n_uavs=3, action_encoding="logit")
    batch.reset(seed=0)
    y = np.zeros((6, 1))
    y[4] = bad
    with pytest.raises(ValueError, match=r"slot 4 \(fleet 1, uav_1\): invalid share logit"):
        batch.step(y)


def test_negative_logits_are_fine_but_negative_weights_are_not():
    env = uav_fleet_v0.parallel_env(n_uavs=2, action_encoding="logit")
    env.reset(seed=0)
    env.step({"uav_0": [-3.0], "uav_1": [-4.0]})
    w = uav_fleet_v0.parallel_env(n_uavs=2)
    w.reset(seed=0)
    with pytest.raises(ValueError, match="negative"):
        w.step({"uav_0": [-3.0], "uav_1": [-4.0]})
    with pytest.raises(TypeError, match="share logits must be real numbers"):
        logits_to_weights(np.array([True, False]))
