"""uav_fleet_env.wrappers: the agent-death wrapper, the checked SuperSuit vector env, the SB3
adapter (issue 6). Agents that drop out individually are exercised on a tiny test-only env, since
uav_fleet_v0 ends the whole team at once, and on uav_fleet_v1 with ``agent_death="remove"``, whose
UAVs leave when they go down and come back after repair or maintenance."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

# not `import supersuit`: its module __getattr__ raises ImportError on `__wrapped__`, which breaks
# pytest's doctest collection of any module holding it
from supersuit import black_death_v3, concat_vec_envs_v1, pettingzoo_env_to_vec_env_v1

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.wrappers import (
    AgentSetError,
    black_death_v0,
    make_vec_env,
    pettingzoo_env_to_vec_env,
)


class DropoutEnv(ParallelEnv):
    """Agent ``a_i`` leaves after ``ends[i]`` steps, terminated or (``truncs[i]``) truncated.

    Observation ``[0.5, t / 8]`` (never the placeholder zeros), reward ``1 + i`` per step.
    ``n_calls`` counts ``step`` calls, ``n_steps`` those that reached the dynamics.
    """

    metadata = {"name": "dropout_v0", "render_modes": []}

    def __init__(self, ends=(2, 4, 6), truncs=(False, True, False)):
        self.ends, self.truncs = tuple(ends), tuple(truncs)
        self.possible_agents = [f"a_{i}" for i in range(len(ends))]
        self.agents: list[str] = []
        self.render_mode = None
        self._obs_space = gymnasium.spaces.Box(0.0, 1.0, (2,), np.float32)
        self._act_space = gymnasium.spaces.Box(0.0, 1.0, (1,), np.float32)
        self.n_steps = self.n_calls = 0

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def _obs(self):
        return np.array([0.5, self.t / 8], np.float32)

    def reset(self, seed=None, options=None):
        self.t = 0
        self.agents = list(self.possible_agents)
        return {a: self._obs() for a in self.agents}, {a: {"t": 0} for a in self.agents}

    def step(self, actions):
        self.n_calls += 1
        if not self.agents:
            return {}, {}, {}, {}, {}
        assert set(actions) == set(self.agents), (sorted(actions), self.agents)
        self.n_steps += 1
        self.t += 1
        obs, rews, terms, truncs, infos = {}, {}, {}, {}, {}
        for a in self.agents:
            i = self.possible_agents.index(a)
            done = self.t >= self.ends[i]
            obs[a], rews[a], infos[a] = self._obs(), 1.0 + i, {"t": self.t}
            terms[a] = done and not self.truncs[i]
            truncs[a] = done and self.truncs[i]
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rews, terms, truncs, infos


def run_black_death(env, n):
    obs, infos = env.reset(seed=0)
    steps = [(obs, None, None, None, infos)]
    for _ in range(n):
        steps.append(env.step({a: np.ones(1, np.float32) for a in env.agents}))
    return steps


# -- the SuperSuit bug we work around -----------------------------------------------------------
def test_supersuit_black_death_v3_never_marks_a_single_agent_done():
    """Documents the trap (docs/integrations.md); fails once SuperSuit fixes it (then drop it)."""
    base = DropoutEnv(ends=(1, 3, 3), truncs=(False, False, False))
    env = black_death_v3(base)
    env.reset(seed=0)

    def step():
        return env.step({a: np.ones(1, np.float32) for a in env.agents})

    assert not step()[2]["a_0"]  # a_0 terminated in the env, the wrapper hides it
    step()
    _, _, terms, truncs, _ = step()  # the team ends in the env ...
    assert not any(terms.values()) and not any(truncs.values())  # ... but not in the wrapper
    assert env.agents and base.n_calls == 3
    _, _, terms, _, _ = step()  # only the next call, which steps the finished env, says done
    assert base.n_calls == 4 and all(terms.values())


# -- our wrapper ------------------------------------------------------------------------------
def test_black_death_slots_follow_vector_env_semantics():
    base = DropoutEnv()
    env = black_death_v0(base)
    steps = run_black_death(env, 6)
    placeholder = np.zeros(2, np.float32)
    infos0 = steps[0][4]
    assert env.possible_agents == ["a_0", "a_1", "a_2"] and not infos0["a_0"]["black_death"]
    # step 2: a_0 terminates while the others go on
    obs, rews, terms, truncs, infos = steps[2]
    assert terms["a_0"] and not truncs["a_0"] and rews["a_0"] == 1.0
    np.testing.assert_array_equal(obs["a_0"], placeholder)
    np.testing.assert_array_equal(infos["a_0"]["terminal_observation"], [0.5, 0.25])
    assert not infos["a_0"]["black_death"] and not terms["a_1"] and not terms["a_2"]
    # step 3: a_0 is a placeholder slot
    obs, rews, terms, truncs, infos = steps[3]
    np.testing.assert_array_equal(obs["a_0"], placeholder)
    assert rews["a_0"] == 0.0 and not terms["a_0"] and not truncs["a_0"]
    assert infos["a_0"] == {"black_death": True}
    # step 4: a_1 is *truncated* individually: the flag survives, terminal obs kept
    obs, rews, terms, truncs, infos = steps[4]
    assert truncs["a_1"] and not terms["a_1"]
    np.testing.assert_array_equal(infos["a_1"]["terminal_observation"], [0.5, 0.5])
    # step 6: the team ends: every slot done, live agent keeps its real final obs
    obs, rews, terms, truncs, infos = steps[6]
    assert all(terms[a] or truncs[a] for a in env.possible_agents)
    assert terms["a_2"] and rews["a_2"] == 3.0 and infos["a_2"]["final_info"] == {"t": 6}
    assert terms["a_0"] and infos["a_0"]["final_info"] == {"black_death": True}  # dead at the end
    np.testing.assert_array_equal(obs["a_2"], [0.5, 0.75])
    assert env.agents == []
    # after the end: never steps the env again
    assert env.step({}) == ({}, {}, {}, {}, {}) and base.n_calls == 6
    with pytest.raises(ValueError, match="reset"):
        env.step({"a_2": np.ones(1)})


def test_black_death_obs_always_in_space_and_actions_checked():
    env = black_death_v0(DropoutEnv())
    for obs, *_ in run_black_death(env, 6):
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), (a, o)
    env.reset()
    with pytest.raises(ValueError, match=r"missing action\(s\) for live agent\(s\) \['a_1'\]"):
        env.step({"a_0": [1.0], "a_2": [1.0]})
    with pytest.raises(ValueError, match="unknown agent"):
        env.step({"a_0": [1.0], "a_1": [1.0], "a_2": [1.0], "b": [1.0]})


def test_black_death_is_a_passthrough_on_uav_fleet():
    kw = dict(n_uavs=3, max_cycles=200)
    raw, wrapped = uav_fleet_v0.parallel_env(**kw), black_death_v0(uav_fleet_v0.parallel_env(**kw))
    o1, _ = raw.reset(seed=4)
    o2, i2 = wrapped.reset(seed=4)
    while raw.agents:
        act = {a: np.array([0.2 + 0.3 * k], np.float32) for k, a in enumerate(raw.agents)}
        o1, r1, t1, u1, i1 = raw.step(act)
        o2, r2, t2, u2, i2 = wrapped.step(act)
        assert (r1, t1, u1) == (r2, t2, u2)
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])
            assert i2[a]["share"] == i1[a]["share"]
    assert wrapped.agents == [] and i2["uav_0"]["final_info"]["share"] == i1["uav_0"]["share"]


# Short v1 episodes in which UAVs go down (maintenance requests, failures) and come back.
V1_BUSY = {"n_uavs": 3, "max_cycles": 30, "scenario": "maintenance"}


def _v1_actions(rng, agents, p_request=0.3):
    return {a: np.array([rng.random(), rng.random() < p_request], np.float32) for a in agents}


def test_black_death_on_v1_remove_uavs_leave_wait_and_rejoin():
    """Slot by slot against the bare env: a UAV that goes down is done (truncated: it comes back)
    with its real final obs, then a placeholder, then its first obs when it is back (reward 0:
    it did not act in that step, its slot held a placeholder)."""
    raw = uav_fleet_v1.parallel_env(**V1_BUSY, agent_death="remove")
    env = black_death_v0(uav_fleet_v1.parallel_env(**V1_BUSY, agent_death="remove"))
    placeholder = np.zeros(env.observation_space("uav_0").shape, np.float32)
    left = rejoined = placeholders = 0
    for seed in range(2):
        rng = np.random.default_rng(seed)
        raw.reset(seed=seed)
        obs, infos = env.reset(seed=seed)
        assert env.agents == env.possible_agents
        assert not any(i["black_death"] for i in infos.values())
        while raw.agents:
            acting = list(raw.agents)
            act = _v1_actions(rng, acting)
            r_obs, r_rew, r_terms, r_truncs, _ = raw.step(act)
            # the placeholder slots' actions may be given: ignored
            obs, rews, terms, truncs, infos = env.step(
                {**act, **{a: np.ones(2, np.float32) for a in env.agents if a not in act}}
            )
            assert set(obs) == set(env.possible_agents)
            over = not raw.agents
            for a in env.possible_agents:
                assert env.observation_space(a).contains(obs[a])
                if over:
                    assert terms[a] or truncs[a]
                    assert "final_info" in infos[a]
                elif a in acting and a not in raw.agents:  # went down in this step
                    left += 1
                    assert truncs[a] == r_truncs[a] and terms[a] == r_terms[a]
                    assert truncs[a] != terms[a] and not infos[a]["black_death"]
                    np.testing.assert_array_equal(obs[a], placeholder)
                    np.testing.assert_array_equal(infos[a]["terminal_observation"], r_obs[a])
                    assert rews[a] == r_rew[a]
                elif a in acting:  # flew on
                    np.testing.assert_array_equal(obs[a], r_obs[a])
                    assert (rews[a], terms[a], truncs[a]) == (r_rew[a], False, False)
                    assert not infos[a]["black_death"]
                elif a in raw.agents:  # back from the hangar
                    rejoined += 1
                    np.testing.assert_array_equal(obs[a], r_obs[a])
                    assert (rews[a], terms[a], truncs[a]) == (0.0, False, False)
                    assert infos[a]["black_death"] and infos[a]["returned"]
                else:  # down
                    placeholders += 1
                    np.testing.assert_array_equal(obs[a], placeholder)
                    assert (rews[a], terms[a], truncs[a]) == (0.0, False, False)
                    assert infos[a] == {"black_death": True}
        assert env.agents == [] and env.step({}) == ({}, {}, {}, {}, {})
    assert left > 5 and rejoined > 5 and placeholders > 5


def test_vec_env_on_v1_remove_needs_the_death_wrapper_and_mask_does_not():
    venv = make_vec_env(uav_fleet_v1.parallel_env(**V1_BUSY, agent_death="remove"))
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    with pytest.raises(AgentSetError, match=r"finished while .*black_death_v0\(env\)"):
        for _ in range(V1_BUSY["max_cycles"]):
            venv.step(np.stack([rng.random(3), np.ones(3)], 1).astype(np.float32))
    # "mask": a fixed agent set, every slot done together at the horizon only
    venv = make_vec_env(uav_fleet_v1.parallel_env(**V1_BUSY, agent_death="mask"), num_vec_envs=2)
    venv.reset(seed=0)
    down = 0
    for t in range(1, V1_BUSY["max_cycles"] + 1):
        _, _, terms, truncs, infos = venv.step(
            np.stack([rng.random(6), rng.random(6) < 0.3], 1).astype(np.float32)
        )
        assert not terms.any() and truncs.all() == truncs.any() == (t == V1_BUSY["max_cycles"])
        down += sum(not i["up"] for i in infos)
    assert down > 5
    assert all(i["final_info"]["missions_elapsed"] == V1_BUSY["max_cycles"] for i in infos)


def test_black_death_rejects_non_box_spaces():
    class Discrete(DropoutEnv):
        def observation_space(self, agent):
            return gymnasium.spaces.Discrete(3)

    with pytest.raises(TypeError, match="Box"):
        black_death_v0(Discrete())


# -- the checked SuperSuit vector env --------------------------------------------------------
def test_vec_env_without_death_wrapper_fails_with_the_fix():
    venv = make_vec_env(DropoutEnv(), num_vec_envs=1)
    venv.reset(seed=0)
    venv.step(np.ones((3, 1), np.float32))
    with pytest.raises(AgentSetError, match=r"\['a_0'\] finished.*black_death_v0\(env\)"):
        venv.step(np.ones((3, 1), np.float32))


def test_vec_env_with_death_wrapper_runs_and_auto_resets():
    venv = make_vec_env(black_death_v0(DropoutEnv()), num_vec_envs=2)
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (6, 2) and len(infos) == 6
    dones = []
    for _ in range(6):
        obs, _, terms, truncs, infos = venv.step(np.ones((6, 1), np.float32))
        assert terms.dtype == bool and truncs.dtype == bool
        dones.append(terms | truncs)
    dones = np.array(dones)
    # a_0 done at step 2, a_1 (truncated) at 4, everyone at the team end (step 6)
    np.testing.assert_array_equal(dones[:, 0], [0, 1, 0, 0, 0, 1])
    np.testing.assert_array_equal(dones[:, 1], [0, 0, 0, 1, 0, 1])
    np.testing.assert_array_equal(dones[:, 2], [0, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(obs[:, 0], 0.5)  # auto-reset: real observations again
    assert all("terminal_observation" in i for i in infos)


def test_vec_env_rejects_what_supersuit_cannot_handle():
    with pytest.raises(ValueError, match="black_death_v0"):
        make_vec_env(black_death_v3(DropoutEnv()))
    with pytest.raises(TypeError, match="aec_to_parallel"):
        pettingzoo_env_to_vec_env(parallel_to_aec(DropoutEnv()))

    class Padded(DropoutEnv):
        def observation_space(self, agent):
            n = 2 if agent == "a_0" else 3
            return gymnasium.spaces.Box(0.0, 1.0, (n,), np.float32)

    with pytest.raises(ValueError, match="pad_observations_v0"):
        make_vec_env(Padded())

    class NoRenderMode(DropoutEnv):
        def __init__(self):
            super().__init__()
            del self.render_mode

    with pytest.raises(AttributeError, match="render_mode"):
        make_vec_env(NoRenderMode())
    with pytest.raises(ValueError, match="num_vec_envs"):
        make_vec_env(DropoutEnv(), num_vec_envs=0)


def _rollout(venv, n):
    out = [venv.reset(seed=7)[0]]
    rng = np.random.default_rng(0)
    for _ in range(n):
        act = rng.uniform(0, 1, (venv.num_envs, 1)).astype(np.float32)
        obs, rews, terms, truncs, infos = venv.step(act)
        out += [obs, rews, terms, truncs]
    return out, infos


def test_uav_fleet_vec_env_in_process_equals_multiprocess_and_keeps_final_info():
    env = uav_fleet_v0.parallel_env(n_uavs=2, max_cycles=6, degradation={"wear_scale": 3e-3})
    # 3 copies on 2 workers: SuperSuit alone would seed copies 1 and 2 alike (s+1+0, s+0+1)
    a, _ = _rollout(make_vec_env(env, num_vec_envs=3, num_cpus=0), 15)
    venv = make_vec_env(env, num_vec_envs=3, num_cpus=2)
    try:
        b, _ = _rollout(venv, 15)
        obs, reset_infos = venv.reset(seed=1)
        assert len(reset_infos) == 6 and all("health" in i for i in reset_infos)
        assert len({o.tobytes() for o in obs}) == 6  # every copy its own episode
    finally:
        venv.close()
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    dones = np.array([a[i] | a[i + 1] for i in range(3, len(a), 4)])
    assert dones.any(), "the budget must include an episode end"


def test_uav_fleet_vec_env_final_info_survives_the_auto_reset():
    env = uav_fleet_v0.parallel_env(n_uavs=2, max_cycles=50, degradation={"wear_scale": 2e-2})
    venv = make_vec_env(env)
    venv.reset(seed=0)
    while True:
        _, _, terms, truncs, infos = venv.step(np.ones((2, 1), np.float32))
        if terms.any():
            break
    assert terms.all() and not truncs.any()
    finals = [i["final_info"]["failed_component"] for i in infos]
    assert max(finals) >= 0  # the failing mission's info, not the reset's (all -1)
    assert all(i["failed_component"] == -1 for i in infos)  # SuperSuit merged the reset infos


# -- SB3 adapter ------------------------------------------------------------------------------
def test_sb3_adapter_restores_truncation_and_seeds():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from uav_fleet_env.wrappers import SB3VecEnvAdapter, make_sb3_vec_env

    venv = make_sb3_vec_env(uav_fleet_v0.parallel_env(n_uavs=2, max_cycles=3), num_vec_envs=2)
    assert isinstance(venv, SB3VecEnvAdapter) and venv.num_envs == 4
    first = venv.reset(seed=3)
    venv.seed(3)  # PPO(seed=...) goes this way
    np.testing.assert_array_equal(venv.reset(), first)
    assert not np.array_equal(venv.reset(), first)  # later resets continue the stream
    venv.reset(seed=3)
    for _ in range(3):
        _, _, dones, infos = venv.step(np.ones((4, 1), np.float32))
    assert dones.all()
    assert all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == (12,) for i in infos)

    fail = make_sb3_vec_env(
        uav_fleet_v0.parallel_env(n_uavs=2, degradation={"wear_scale": 2e-2}), num_vec_envs=1
    )
    fail.reset(seed=0)
    dones = np.zeros(2, bool)
    while not dones.any():
        _, _, dones, infos = fail.step(np.ones((2, 1), np.float32))
    assert not any(i["TimeLimit.truncated"] for i in infos)


def test_sb3_adapter_with_death_wrapper_truncates_single_slot():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from uav_fleet_env.wrappers import make_sb3_vec_env

    venv = make_sb3_vec_env(black_death_v0(DropoutEnv()))
    venv.reset(seed=0)
    for _ in range(4):
        _, _, dones, infos = venv.step(np.ones((3, 1), np.float32))
    assert dones.tolist() == [False, True, False]
    assert infos[1]["TimeLimit.truncated"]
    np.testing.assert_array_equal(infos[1]["terminal_observation"], [0.5, 0.5])


def test_sb3_adapter_on_v1_remove_bootstraps_a_uav_that_comes_back_not_a_lost_one():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from uav_fleet_env.wrappers import make_sb3_vec_env

    rng = np.random.default_rng(0)
    for scenario, truncated in (("maintenance", True), ("attrition", False)):
        kw = {**V1_BUSY, "scenario": scenario, "max_cycles": 200, "max_distance": 600.0}
        venv = make_sb3_vec_env(
            black_death_v0(uav_fleet_v1.parallel_env(**kw, agent_death="remove"))
        )
        venv.reset(seed=0)
        dones = np.zeros(3, bool)
        while not dones.any():
            act = np.stack([rng.random(3), np.zeros(3)], 1).astype(np.float32)
            _, _, dones, infos = venv.step(act)  # no maintenance: the first UAV down failed
        assert not dones.all()  # one slot alone: the others fly on
        for i in np.flatnonzero(dones):
            assert infos[i]["TimeLimit.truncated"] == truncated
            assert infos[i]["terminal_observation"].shape == (17,)
            assert infos[i]["failed"] and infos[i]["lost"] != truncated


def test_sb3_adapter_rejects_supersuits_sb3_wrapper():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed")
    from uav_fleet_env.wrappers import SB3VecEnvAdapter

    ss_venv = concat_vec_envs_v1(
        pettingzoo_env_to_vec_env_v1(uav_fleet_v0.parallel_env(n_uavs=2)),
        1,
        base_class="stable_baselines3",
    )
    with pytest.raises(TypeError, match="base_class='gymnasium'"):
        SB3VecEnvAdapter(ss_venv)
