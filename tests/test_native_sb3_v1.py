"""The native agent batch of ``uav_fleet_v1`` and its SB3 ``VecEnv`` (issue 26): each slot is a
UAV of the ParallelEnv with ``agent_death="mask"``, bit for bit (observations, rewards, flags,
infos), across auto-resets, also where fleets end at different missions (``attrition``); then
SB3's checks and a short PPO run (those need stable-baselines3)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.batched import FleetAgentBatch, MaintainedFleetAgentBatch, UAVFleetAgentBatch

# Long missions: failures within a few missions (repairs, queues, refused requests, renewals,
# the whole fleet down); attrition's fleets end at their last UAV's loss, each at its own mission.
# prescriptive: its lulls and surges scaled to max_distance 600, a noisy forecast within the
# horizon.
BUSY_DEMAND = {
    "lull_distance": (90.0, 210.0),
    "surge_distance": (570.0, 600.0),
    "fleet_range": 600.0,
    "forecast": 5,
    "forecast_noise": 0.2,
}
SCENARIO_KW = {
    "maintenance": {"n_uavs": 3, "max_distance": 600.0, "uav_range": 250.0, "max_cycles": 7},
    "attrition": {"n_uavs": 2, "max_distance": 600.0, "max_cycles": 9},
    "prescriptive": {"n_uavs": 3, "max_distance": 600.0, "max_cycles": 7, "demand": BUSY_DEMAND},
}
STEPS = 36


def slot_actions(b: int, n: int, steps: int, seed: int = 0, encoding: str = "weight"):
    """(steps, N B, 2) float32: [share weight (some fleets all zero) or logit, request]."""
    rng = np.random.default_rng(seed)
    if encoding == "logit":
        w = rng.uniform(-7.0, 7.0, (steps, b, n))
    else:
        w = rng.uniform(0.0, 1.5, (steps, b, n))
        w[rng.random((steps, b)) < 0.1] = 0.0
    m = (rng.random((steps, b, n)) < 0.25).astype(float)
    return np.stack([w, m], axis=3).reshape(steps, b * n, 2).astype(np.float32)


def parallel_envs_reference(b: int, seed: int, actions: np.ndarray, kw: dict):
    """B ParallelEnvs (``agent_death="mask"``) with the slots' actions, fleet j reset(seed=seed
    + j) then reset() at each end; slot k = fleet k // N, agent k % N."""
    envs = [uav_fleet_v1.parallel_env(**kw, agent_death="mask") for _ in range(b)]
    n = envs[0].n_uavs
    first = [env.reset(seed=seed + j) for j, env in enumerate(envs)]
    steps = []
    for a in actions:
        rows = []
        for j, env in enumerate(envs):
            out = env.step({f"uav_{i}": a[j * n + i] for i in range(n)})
            rows.append((*out, env.reset() if not env.agents else None))
        steps.append(rows)
    return first, steps


def assert_agent_info(got: dict, expected: dict, where: str) -> None:
    assert list(got) == list(expected), where
    for key, value in expected.items():
        np.testing.assert_array_equal(got[key], value, err_msg=f"{where} {key}")
        assert type(got[key]) is type(value), (where, key)


def check_batch_against_parallel_envs(batch, b, seed, actions, kw) -> tuple[int, set[int]]:
    """Step ``batch`` beside the reference; return (fleet ends, the missions they ended at)."""
    n = kw["n_uavs"]
    first, steps = parallel_envs_reference(b, seed, actions, kw)
    obs, infos = batch.reset(seed=seed)
    assert obs.shape == (n * b, *batch.observation_space.shape) and obs.dtype == np.float32
    for k in range(n * b):
        j, agent = k // n, f"uav_{k % n}"
        np.testing.assert_array_equal(obs[k], first[j][0][agent])
        assert_agent_info(infos[k], first[j][1][agent], f"reset slot {k}")
    ends, lengths = 0, set()
    for t, rows in enumerate(steps):
        obs, rewards, terms, truncs, infos = batch.step(actions[t])
        assert rewards.dtype == np.float64 and terms.dtype == truncs.dtype == np.bool_
        for k in range(n * b):
            j, agent = k // n, f"uav_{k % n}"
            p_obs, p_rews, p_terms, p_truncs, p_infos, reset = rows[j]
            where = f"step {t} slot {k}"
            assert rewards[k] == p_rews[agent] and terms[k] == p_terms[agent], where
            assert truncs[k] == p_truncs[agent], where
            info = dict(infos[k])
            assert info.pop("TimeLimit.truncated") == (p_truncs[agent] and not p_terms[agent])
            if reset is None:
                np.testing.assert_array_equal(obs[k], p_obs[agent], err_msg=where)
                assert_agent_info(info, p_infos[agent], where)
                continue
            np.testing.assert_array_equal(info.pop("terminal_observation"), p_obs[agent])
            assert_agent_info(info.pop("final_info"), p_infos[agent], where)
            assert_agent_info(info, p_infos[agent], where)  # the final step's, as DummyVecEnv
            np.testing.assert_array_equal(obs[k], reset[0][agent], err_msg=where)
            assert_agent_info(batch.reset_infos[k], reset[1][agent], where)
            if k % n == 0:
                ends += 1
                lengths.add(p_infos[agent]["missions_elapsed"])
    return ends, lengths


@pytest.mark.parametrize("scenario", list(SCENARIO_KW))
@pytest.mark.parametrize("b", [1, 4])
def test_agent_batch_equals_mask_parallel_envs_bit_for_bit(scenario, b):
    kw = {**SCENARIO_KW[scenario], "scenario": scenario}
    actions = slot_actions(b, kw["n_uavs"], STEPS, seed=b)
    batch = MaintainedFleetAgentBatch(b, **kw)
    assert batch.num_envs == kw["n_uavs"] * b and batch.num_fleets == b
    ends, lengths = check_batch_against_parallel_envs(batch, b, 3, actions, kw)
    assert ends >= 3 * b, "every fleet must go through several auto-resets"
    if scenario == "attrition" and b > 1:
        assert len(lengths) > 1, "fleets must end at missions of their own"


@pytest.mark.parametrize("encoding", ["logit", "weight"])
def test_agent_batch_with_fleet_observations_and_logits(encoding):
    kw = {**SCENARIO_KW["maintenance"], "observe_fleet": True, "action_encoding": encoding}
    batch = MaintainedFleetAgentBatch(3, **kw)
    env = uav_fleet_v1.parallel_env(**kw)
    assert batch.observation_space == env.observation_space("uav_0")
    assert batch.action_space == env.action_space("uav_0")
    actions = slot_actions(3, 3, 20, seed=7, encoding=encoding)
    ends, _ = check_batch_against_parallel_envs(batch, 3, 11, actions, kw)
    assert ends >= 3


def test_later_resets_continue_each_fleets_stream():
    kw = {**SCENARIO_KW["attrition"], "scenario": "attrition"}
    batch = MaintainedFleetAgentBatch(2, **kw)
    env = uav_fleet_v1.parallel_env(**kw)
    batch.reset(seed=[5, None])
    env.reset(seed=5)
    obs, _ = batch.reset(seed=[None, 9])  # fleet 0: its stream's next episode; fleet 1: seed 9
    np.testing.assert_array_equal(obs[:2], np.stack(list(env.reset()[0].values())))
    np.testing.assert_array_equal(obs[2:], np.stack(list(env.reset(seed=9)[0].values())))


def test_agent_batch_copies_a_parallel_envs_config():
    env = uav_fleet_v1.parallel_env(
        n_uavs=2, scenario="repair", max_cycles=9, repair_cost=3.0, hangar_slots=1,
        demand={"forecast": 4, "forecast_noise": 0.1}, observe_fleet=True, n_hover_motors=2,
        action_encoding="logit",
    )  # fmt: skip
    batch = MaintainedFleetAgentBatch.from_parallel_env(env, num_fleets=3)
    assert (batch.n_uavs, batch.max_cycles, batch.observe_fleet) == (2, 9, True)
    assert batch.params == env.params and batch.action_encoding == "logit"
    assert batch.params.demand is not None and batch.sim.forecast_length == 4
    assert batch.sim.mission_params == env.sim.mission_params
    assert batch.sim.degradation == env.sim.degradation
    assert batch.observation_space == env.observation_space("uav_0")
    assert batch.action_space == env.action_space("uav_0")
    obs, _ = batch.reset(seed=0)
    np.testing.assert_array_equal(obs[3], env.reset(seed=1)[0]["uav_1"])  # fleet 1, uav_1
    from uav_fleet_env.wrappers import black_death_v0

    for wrapped in (black_death_v0(env), uav_fleet_v1.env(), uav_fleet_v0.parallel_env(), "x"):
        with pytest.raises(TypeError, match=r"bare uav_fleet_v1\.parallel_env"):
            MaintainedFleetAgentBatch.from_parallel_env(wrapped)
    with pytest.raises(TypeError, match=r"bare uav_fleet_v0\.parallel_env"):
        UAVFleetAgentBatch.from_parallel_env(env)
    with pytest.raises(ValueError, match="agent_death='remove'"):
        MaintainedFleetAgentBatch.from_parallel_env(uav_fleet_v1.parallel_env(agent_death="remove"))


@pytest.mark.parametrize(
    "action, match",
    [
        ([[1, 0], [1, 0], [1, 0], [np.nan, 0]], r"slot 3 \(fleet 1, uav_1\): step\(\): invalid "
         r"share weight for uav_1: nan is NaN"),
        ([[1, 0], [-2, 0], [1, 0], [1, 0]], r"slot 1 \(fleet 0, uav_1\): .*-2.0 is negative"),
        ([[1, 0], [1, 0], [1, np.nan], [1, 0]], r"slot 2 \(fleet 1, uav_0\): .*request of uav_0"),
        (np.ones((4, 1)), r"shape \(4, 1\); expected \(4, 2\)"),
        (np.ones(8), r"shape \(8,\)"),
        ([[1.0, 0], [1.0], [1.0, 0], [1.0, 0]], "expected"),  # ragged
    ],
)  # fmt: skip
def test_agent_batch_bad_actions_name_slot_fleet_and_agent(action, match):
    batch = MaintainedFleetAgentBatch(2, n_uavs=2)
    batch.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        batch.step(action)
    assert not batch.num_moves.any()
    with pytest.raises(TypeError, match="real"):
        batch.step(np.ones((4, 2), bool))
    logits = MaintainedFleetAgentBatch(2, n_uavs=2, action_encoding="logit")
    logits.reset(seed=0)
    with pytest.raises(ValueError, match=r"slot 0 \(fleet 0, uav_0\): .*share logit .* inf"):
        logits.step([[np.inf, 0], [1, 0], [1, 0], [1, 0]])
    logits.step([[-9.0, 1], [9.0, 0], [0, 0], [0, 0]])  # beyond the bounds: clipped


def test_agent_batch_bad_construction_call_order_and_render():
    for bad, err in ((0, ValueError), (1.5, ValueError), ("2", TypeError), (None, TypeError)):
        with pytest.raises(err, match="num_fleets"):
            MaintainedFleetAgentBatch(bad)
    with pytest.raises(ValueError, match="did you mean 'attrition'"):
        MaintainedFleetAgentBatch(2, scenario="atrition")
    with pytest.raises(ValueError, match="render_mode"):
        MaintainedFleetAgentBatch(2, render_mode="video")
    with pytest.raises(TypeError, match="observe_fleet must be a bool"):
        MaintainedFleetAgentBatch(2, observe_fleet="no")
    with pytest.raises(ValueError, match="MAX_BATCH_BYTES"):
        MaintainedFleetAgentBatch(10**12)
    batch = MaintainedFleetAgentBatch(2, n_uavs=2, render_mode="ansi")
    assert isinstance(batch, FleetAgentBatch)
    with pytest.raises(RuntimeError, match="before reset"):
        batch.step(np.ones((4, 2)))
    with pytest.raises(RuntimeError, match="before reset"):
        batch.render()
    batch.reset(seed=0)
    env = uav_fleet_v1.parallel_env(n_uavs=2, render_mode="ansi")
    env.reset(seed=1)
    frames = batch.render()
    assert len(frames) == 2 and frames[1] == "fleet 1, " + env.render()
    pictures = MaintainedFleetAgentBatch(2, n_uavs=2, render_mode="rgb_array")
    pictures.reset(seed=0)
    pictures.step(np.ones((4, 2)))
    images = pictures.render()
    assert len(images) == 2 and images[0].ndim == 3 and images[0].dtype == np.uint8
    batch.close()
    with pytest.raises(RuntimeError, match="after close"):
        batch.step(np.ones((4, 2)))


# -- the SB3 VecEnv (needs stable-baselines3) ------------------------------------------------
def test_make_native_sb3_vec_env_takes_v1_and_refuses_unknown_arguments():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from uav_fleet_env.wrappers import NativeSB3VecEnv, make_native_sb3_vec_env

    kw = {**SCENARIO_KW["attrition"], "scenario": "attrition"}
    venvs = [
        make_native_sb3_vec_env(num_envs=2, env="uav_fleet_v1", **kw),
        make_native_sb3_vec_env(num_envs=2, env=uav_fleet_v1, **kw),
        make_native_sb3_vec_env(uav_fleet_v1.parallel_env(**kw), 2),
        make_native_sb3_vec_env(uav_fleet_v1.parallel_env(**kw), 2, env="uav_fleet_v1"),
    ]
    for venv in venvs:
        assert isinstance(venv, NativeSB3VecEnv) and venv.num_envs == 4
        assert isinstance(venv.batch, MaintainedFleetAgentBatch)
        assert venv.get_attr("scenario") == ["attrition"] * 4
    assert isinstance(make_native_sb3_vec_env(num_envs=2).batch, UAVFleetAgentBatch)
    assert isinstance(make_native_sb3_vec_env(num_envs=2, env="uav_fleet_v0").batch,
                      UAVFleetAgentBatch)  # fmt: skip
    with pytest.raises(TypeError, match="did you mean 'hangar_slots'"):
        make_native_sb3_vec_env(num_envs=2, env="uav_fleet_v1", hangar_slot=2)
    with pytest.raises(TypeError, match="unknown keyword argument 'scenario'"):
        make_native_sb3_vec_env(num_envs=2, scenario="attrition")  # v0 has no scenarios
    with pytest.raises(ValueError, match="did you mean 'uav_fleet_v1'"):
        make_native_sb3_vec_env(num_envs=2, env="uav_fleet_v2")
    with pytest.raises(ValueError, match="the ParallelEnv given is uav_fleet_v1's"):
        make_native_sb3_vec_env(uav_fleet_v1.parallel_env(), 2, env="uav_fleet_v0")
    with pytest.raises(ValueError, match="agent_death='remove'"):
        make_native_sb3_vec_env(num_envs=2, env="uav_fleet_v1", agent_death="remove")
    with pytest.raises(TypeError, match="configure the env"):
        make_native_sb3_vec_env(uav_fleet_v1.parallel_env(), 2, n_uavs=3)


@pytest.mark.parametrize("scenario", list(SCENARIO_KW))
def test_native_sb3_vec_env_equals_the_supersuit_route(scenario):
    """Drop-in for make_sb3_vec_env(uav_fleet_v1.parallel_env(..., agent_death="mask")): the same
    obs, rewards, dones, truncation flags and terminal observations, seeded the same way."""
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from uav_fleet_env.wrappers import make_native_sb3_vec_env, make_sb3_vec_env

    kw = {**SCENARIO_KW[scenario], "scenario": scenario}
    b, n = 3, kw["n_uavs"]
    route = make_sb3_vec_env(uav_fleet_v1.parallel_env(**kw, agent_death="mask"), num_vec_envs=b)
    native = make_native_sb3_vec_env(num_envs=b, env="uav_fleet_v1", **kw)
    assert native.num_envs == route.num_envs == b * n
    assert native.observation_space == route.observation_space
    assert native.action_space == route.action_space
    for venv in (route, native):
        venv.seed(9)  # PPO(seed=9) does this
    np.testing.assert_array_equal(route.reset(), native.reset())
    dones_seen = 0
    for t, a in enumerate(slot_actions(b, n, STEPS, seed=3)):
        r_obs, r_rew, r_dones, r_infos = route.step(a)
        n_obs, n_rew, n_dones, n_infos = native.step(a)
        np.testing.assert_array_equal(r_obs, n_obs, err_msg=f"step {t}")
        np.testing.assert_array_equal(r_rew, n_rew)
        assert n_rew.dtype == r_rew.dtype == np.float32 and n_dones.dtype == np.bool_
        np.testing.assert_array_equal(r_dones, n_dones)
        for k in np.flatnonzero(n_dones):
            dones_seen += 1
            ri, ni = r_infos[k], n_infos[k]
            assert ri["TimeLimit.truncated"] == ni["TimeLimit.truncated"]
            np.testing.assert_array_equal(ri["terminal_observation"], ni["terminal_observation"])
    assert dones_seen >= 3 * b * n
    np.testing.assert_array_equal(route.reset(), native.reset())
    np.testing.assert_array_equal(route.reset(seed=2), native.reset(seed=2))
    route.close()
    native.close()


def test_native_sb3_vec_env_passes_sb3s_checks_and_trains_ppo():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from uav_fleet_env.wrappers import make_native_sb3_vec_env

    kw = {"n_uavs": 2, "scenario": "attrition", "max_distance": 600.0, "max_cycles": 20}
    # SB3's single-env checker on a batch of one slot's worth (its spaces and the env's API) ...
    venv = make_native_sb3_vec_env(num_envs=2, env="uav_fleet_v1", **kw)
    obs = venv.reset()
    assert venv.observation_space.contains(obs[0]) and obs.shape == (
        4,
        *venv.observation_space.shape,
    )
    for _ in range(25):
        acts = np.stack([venv.action_space.sample() for _ in range(4)])
        obs, rewards, dones, infos = venv.step(acts)
        assert all(venv.observation_space.contains(o) for o in obs)
        assert rewards.shape == (4,) and dones.shape == (4,) and len(infos) == 4
        for k in np.flatnonzero(dones):
            assert "terminal_observation" in infos[k] and "TimeLimit.truncated" in infos[k]
    # ... and the single ParallelEnv's agent view SB3 would check (the slots' spaces)
    single = uav_fleet_v1.parallel_env(**kw)
    assert venv.observation_space == single.observation_space("uav_0")
    assert venv.action_space == single.action_space("uav_0")
    with warnings.catch_warnings():  # (its advice on the Box bounds is not an error)
        warnings.simplefilter("ignore")
        check_env(slot_env(kw), warn=True)  # slot 0 of one fleet as a gymnasium.Env
    torch.set_num_threads(1)
    params = []
    for _ in range(2):
        venv = VecNormalize(
            VecMonitor(make_native_sb3_vec_env(num_envs=4, env="uav_fleet_v1", **kw)),
            norm_obs=False,
        )
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
        model.learn(total_timesteps=512)
        assert model.num_timesteps >= 512 and len(model.ep_info_buffer) > 0
        params.append(torch.cat([p.detach().flatten() for p in model.policy.parameters()]))
    torch.testing.assert_close(params[0], params[1], rtol=0, atol=0)


def slot_env(kw: dict):
    """Slot 0 of a batch of one fleet as a ``gymnasium.Env`` (the other UAVs: weight 0), for
    SB3's ``check_env``."""
    import gymnasium

    class SlotEnv(gymnasium.Env):
        def __init__(self):
            self.batch = MaintainedFleetAgentBatch(1, **kw)
            self.observation_space = self.batch.observation_space
            self.action_space = self.batch.action_space
            self._others = np.zeros((kw["n_uavs"] - 1, 2), np.float32)

        def reset(self, seed=None, options=None):
            super().reset(seed=seed)
            obs, infos = self.batch.reset(seed=seed)
            return obs[0], infos[0]

        def step(self, action):
            acts = np.concatenate([np.asarray(action, np.float32)[None], self._others])
            obs, rewards, terms, truncs, infos = self.batch.step(acts)
            obs0 = infos[0]["terminal_observation"] if terms[0] or truncs[0] else obs[0]
            return obs0, float(rewards[0]), bool(terms[0]), bool(truncs[0]), infos[0]

    return SlotEnv()
