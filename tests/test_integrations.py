"""The env in other libraries (issue 6): every example in ``examples/`` runs for real with a tiny
budget, and the env passes PettingZoo's conformance tests on whatever versions are installed.
``uav_fleet_v1`` (UAVs go down and come back) runs through every library too, with the
``agent_death`` mode each supports; where a library cannot drive a mode, a strict xfail names the
failure (docs/integrations.md, "uav_fleet_v1").

Each library's test is skipped, with the reason, where the library is missing.
``.ci/integrations.sh`` builds the environments where they run, under ``.venvs/`` of the clone
(or ``$UAV_VENVS``): ``integ`` (SB3, TorchRL, Tianshou on the newest releases), ``compat``
(pettingzoo 1.26 + gymnasium 1.2) and ``rllib`` (RLlib, which pins gymnasium 1.2.2).
``UAV_EXPECT_PETTINGZOO`` / ``UAV_EXPECT_GYMNASIUM`` (set by that script where it pins a version)
make the version test fail if an environment drifted from what it claims to test; where one is
unset its version test is skipped, with the reason, rather than passed.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pettingzoo
import pytest
import torch
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1

torch.set_num_threads(1)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
RLLIB_SKIP = (
    "RLlib is not installed here (it pins gymnasium 1.2.2, so it has its own environment): run "
    "`bash .ci/integrations.sh --rllib`, or pip install -e '.[rllib]' in a separate venv"
)


def example(name: str):
    """Import ``examples/<name>.py`` as a module (examples are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class KnownFailure(Exception):
    """A library's documented failure on v1, seen with its exact type and message."""


@contextlib.contextmanager
def documented_failure(exc_type: type[BaseException], match: str):
    """Turns ``exc_type`` whose message matches into :class:`KnownFailure`, for
    ``xfail(raises=KnownFailure, strict=True)``: any other error fails the test, and so does
    success (the library changed: update docs/integrations.md and the example)."""
    try:
        yield
    except exc_type as e:
        if re.search(match, str(e)):
            raise KnownFailure(f"{type(e).__name__}: {e}"[:300]) from e
        raise


def v1_xfail(reason: str):
    return pytest.mark.xfail(raises=KnownFailure, strict=True, reason=reason)


# v1 with short missions of the default scenario ("maintenance"): in a 20-mission episode UAVs
# go to maintenance (random or threshold requests) and come back, so every mode is exercised.
V1_ARGS = ["--env", "v1", "--n-uavs", "3", "--max-cycles", "20"]


# -- conformance on the installed pettingzoo/gymnasium (newest, or 1.26 + 1.2 in the compat venv)
@pytest.mark.parametrize(
    ("lib", "var"),
    [("pettingzoo", "UAV_EXPECT_PETTINGZOO"), ("gymnasium", "UAV_EXPECT_GYMNASIUM")],
)
def test_versions_are_what_this_environment_claims(lib, var):
    version = {"pettingzoo": pettingzoo.__version__, "gymnasium": gymnasium.__version__}[lib]
    print(json.dumps({lib: version}))
    expected = os.environ.get(var)
    if not expected:
        pytest.skip(
            f"{var} is unset: nothing to compare {lib} {version} with (.ci/integrations.sh sets "
            "it in the venvs that pin a version)"
        )
    assert version.startswith(expected), (lib, version, expected)


@pytest.mark.parametrize("kwargs", [{"n_uavs": 1}, {"n_uavs": 3, "observe_fleet": True}])
def test_parallel_api_test(kwargs):
    parallel_api_test(uav_fleet_v0.parallel_env(max_cycles=60, **kwargs), num_cycles=100)


def test_aec_api_test_and_max_cycles_test():
    api_test(uav_fleet_v0.env(n_uavs=3, max_cycles=40), num_cycles=100)
    max_cycles_test(uav_fleet_v0)


def test_observations_in_space_and_flags_python_bool():
    """What parallel_api_test does not check, on this environment's versions: every observation
    in its space at every step, and termination/truncation flags that are Python bools."""
    env = uav_fleet_v0.parallel_env(n_uavs=3, max_cycles=300)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        for a, o in obs.items():
            space = env.observation_space(a)
            assert o.dtype == space.dtype and space.contains(o), (a, o)
        obs, _, terms, truncs, _ = env.step({a: rng.uniform(0, 1, 1) for a in env.agents})
        assert all(type(v) is bool for v in [*terms.values(), *truncs.values()])


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_pettingzoo_registry_where_available(version):
    if not hasattr(pettingzoo, "make"):
        pytest.skip(f"pettingzoo {pettingzoo.__version__} has no register/make (added in 1.27)")
    env_id = {"v0": "uav_fleet/UAVFleet-v0", "v1": "uav_fleet/UAVFleet-v1"}[version]
    par = pettingzoo.make("parallel", env_id, n_uavs=2)
    aec = pettingzoo.make("aec", env_id, n_uavs=2)
    assert par.possible_agents == aec.possible_agents == ["uav_0", "uav_1"]


# v1 on this environment's versions. "remove": parallel_api_test refuses an agent that comes back
# ("agent cannot be revived once dead"), so UAVs leave (maintenance, failures) but are not back
# within this horizon; tests/test_uav_fleet_v1.py checks the return path.
V1_NO_RETURN = {"max_cycles": 12, "repair_time": 40, "maintenance_time": 30, "max_distance": 800.0}


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_v1_parallel_api_test(agent_death):
    kwargs = {**V1_NO_RETURN, "n_uavs": 3, "agent_death": agent_death}
    env = uav_fleet_v1.parallel_env(**kwargs)
    step, down = env.step, []

    def counting_step(actions):  # an instance attribute: env itself is still what is tested
        out = step(actions)
        down.extend(a for a, i in out[4].items() if not i["up"] and env.agents)
        return out

    env.step = counting_step
    parallel_api_test(env, num_cycles=100)
    assert down, "no UAV went down: the test would not test availability"
    if agent_death == "mask":
        api_test(uav_fleet_v1.env(**kwargs), num_cycles=50)


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_v1_observations_in_space_and_flags_python_bool(agent_death):
    env = uav_fleet_v1.parallel_env(n_uavs=3, max_cycles=60, agent_death=agent_death)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    down = 0
    while env.agents:
        for a, o in obs.items():
            space = env.observation_space(a)
            assert o.dtype == space.dtype and space.contains(o), (a, o)
        acts = {a: rng.uniform(0, 1, 2).astype(np.float32) for a in env.agents}
        obs, _, terms, truncs, infos = env.step(acts)
        assert all(type(v) is bool for v in [*terms.values(), *truncs.values()])
        down += sum(not i["up"] for i in infos.values())
    assert down > 0


# -- SuperSuit (a core dependency) -----------------------------------------------------------
def test_supersuit_example_in_process_equals_multiprocess():
    out = example("supersuit_vec_env").main(
        ["--steps", "40", "--n-uavs", "3", "--max-cycles", "15", "--num-vec-envs", "3"]
    )
    a, b = out["in_process"], out["multiprocess"]
    assert a["num_slots"] == 9 and a["obs_shape"] == [9, 2 * (12 + 3)]
    assert a["slot_episode_ends"] >= 9  # every copy ended at least once (max_cycles 15 < 40)
    for key in ("slot_episode_ends", "failure_reports", "mean_reward_per_slot_step"):
        assert a[key] == b[key], key
    assert a["first_obs_checksum"] == b["first_obs_checksum"]


def test_supersuit_example_cli():
    cmd = [
        sys.executable,
        str(EXAMPLES / "supersuit_vec_env.py"),
        "--steps",
        "5",
        "--num-cpus",
        "0",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True)
    out = json.loads(res.stdout)
    assert set(out) == {"in_process"} and out["in_process"]["num_slots"] == 16


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_supersuit_example_v1(agent_death):
    """v1 in SuperSuit's vector env: "remove" through black_death_v0 (a slot is done when its UAV
    goes down, a placeholder while it is down), "mask" as is (done together at the horizon)."""
    out = example("supersuit_vec_env").main(
        ["--steps", "40", "--n-uavs", "3", "--max-cycles", "15", "--num-vec-envs", "3",
         "--env", "v1", "--agent-death", agent_death]
    )  # fmt: skip
    a, b = out["in_process"], out["multiprocess"]
    assert a == {**b, "seconds": a["seconds"]}  # the same episodes in worker processes
    assert a["num_slots"] == 9 and a["obs_shape"] == [9, 2 * (17 + 3)]
    assert a["down_slot_steps"] > 0 and a["returns"] > 0
    together = 9 * (40 // 15)  # every slot done at each horizon
    if agent_death == "mask":
        assert a["slot_episode_ends"] == together
    else:
        assert a["slot_episode_ends"] > together  # and a slot alone when its UAV goes down


# -- Gymnasium's vector API (a core dependency) -----------------------------------------------
def test_gymnasium_vector_example():
    """The native vector env, driven from its batched observation: the proportional split beats
    the equal one on the same episodes (as in the paired harness, by ~2 missions at 4 UAVs)."""
    out = example("gymnasium_vector_env").main(["--num-envs", "64", "--steps", "300"])
    equal, weakest = out["equal"], out["weakest_health"]
    assert equal["episodes"] > 300 and weakest["episodes"] > 300
    assert 40 < equal["missions_mean"] < weakest["missions_mean"] < 60


# -- Stable-Baselines3 -----------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["native", "supersuit"])
def test_sb3_ppo_parameter_sharing_example(backend):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed ([sb3])")
    out = example("sb3_ppo_shared").main(
        ["--steps", "512", "--n-uavs", "3", "--max-cycles", "20", "--n-steps", "32",
         "--backend", backend]
    )  # fmt: skip
    assert out["num_slots"] == 6 and out["timesteps"] >= 512
    assert out["ep_info_buffer"] > 0 and out["ep_len_mean"] <= 20
    assert math.isfinite(out["value_loss"]) and 1 <= out["eval_missions_mean"] <= 20


def test_sb3_ppo_two_seeded_runs_are_identical():
    """Seeds reach the env through the adapter (SuperSuit's own SB3 path rejects them)."""
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed ([sb3])")
    ppo = example("sb3_ppo_shared")
    argv = ["--steps", "128", "--n-uavs", "2", "--max-cycles", "10", "--n-steps", "16",
            "--backend", "supersuit"]  # fmt: skip
    first, second = ppo.main([*argv, "--seed", "3"]), ppo.main([*argv, "--seed", "3"])
    assert first == second
    assert ppo.main([*argv, "--seed", "4"])["value_loss"] != first["value_loss"]


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_sb3_ppo_v1_example(agent_death):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed ([sb3])")
    ppo = example("sb3_ppo_shared")
    out = ppo.main(
        ["--steps", "512", "--n-steps", "32", "--agent-death", agent_death, *V1_ARGS]
    )  # fmt: skip
    assert out["num_slots"] == 6 and out["timesteps"] >= 512
    assert math.isfinite(out["value_loss"]) and 1 <= out["eval_missions_mean"] <= 20
    assert out["maintenance_started"] > 0 and out["down_slot_steps"] > 0 and out["returns"] > 0
    if agent_death == "mask":
        assert out["ep_len_mean"] == 20  # a slot's episode is the team's: horizon missions
    else:
        assert out["ep_len_mean"] < 20  # a slot's episode ends when its UAV goes down
    if agent_death == "remove":  # the native batch keeps every UAV's slot: "mask" only
        with pytest.raises(SystemExit):
            ppo.main(["--backend", "native", "--agent-death", "remove", *V1_ARGS])
    else:
        native = ppo.main(["--backend", "native", "--steps", "512", "--n-steps", "32",
                           "--agent-death", "mask", *V1_ARGS])  # fmt: skip
        assert native["num_slots"] == 6 and native["ep_len_mean"] == 20


def test_sb3_sac_allocation_example():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed ([sb3])")
    out = example("sb3_sac_allocation").main(
        ["--steps", "200", "--max-cycles", "60", "--learning-starts", "50", "--eval-episodes", "1"]
    )
    assert out["timesteps"] == 200 and out["episodes_trained"] >= 1
    assert 1 <= out["eval_missions_mean"] <= 60 and out["eval_distance_mean"] > 0
    assert out["ent_coef"] != 1.0  # the temperature was updated: SAC trained


# -- TorchRL ---------------------------------------------------------------------------------
def test_torchrl_example():
    pytest.importorskip("torchrl", reason="torchrl not installed ([torchrl])")
    out = example("torchrl_pettingzoo").main(
        ["--steps", "48", "--n-uavs", "3", "--max-cycles", "10"]
    )
    assert out["groups"] == {"uav": ["uav_0", "uav_1", "uav_2"]}
    assert out["state_shape"] == [out["rollout_steps"], 3 * 10 + 2]
    assert out["rollout_share_sums"] == pytest.approx(1.0)  # info keys survived the spec
    assert out["batch_frames"] == 48 and out["batch_episodes_done"] >= 1


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_torchrl_v1_example(agent_death):
    """ "mask": the defaults; "remove": use_mask=True, done_on_any=False and ActingAgentsOnly."""
    pytest.importorskip("torchrl", reason="torchrl not installed ([torchrl])")
    out = example("torchrl_pettingzoo").main(
        ["--steps", "100", "--agent-death", agent_death, *V1_ARGS]
    )
    assert out["groups"] == {"uav": ["uav_0", "uav_1", "uav_2"]}
    assert out["rollout_steps"] == 20 and out["state_shape"] == [20, 3 * (10 + 2) + 5]
    assert out["batch_frames"] == 100 and out["batch_episodes_done"] == 100 // 20
    assert out["batch_down_agent_steps"] > 0 and out["batch_returns"] > 0
    if agent_death == "remove":
        assert out["batch_masked_agent_steps"] == out["batch_agent_dones"] > 0


@v1_xfail(
    "TorchRL's PettingZooWrapper (use_mask=True) sends an action for every agent of the group, "
    "and uav_fleet_v1 with agent_death='remove' refuses actions of UAVs not in env.agents: wrap "
    "the env in examples/torchrl_pettingzoo.py's ActingAgentsOnly"
)
def test_torchrl_v1_remove_without_dropping_actions_of_down_uavs():
    pytest.importorskip("torchrl", reason="torchrl not installed ([torchrl])")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = PettingZooWrapper(
        env=uav_fleet_v1.parallel_env(n_uavs=3, max_cycles=20, agent_death="remove"),
        categorical_actions=False,
        use_mask=True,
        done_on_any=False,
        seed=0,
    )
    with documented_failure(ValueError, r"action\(s\) for agent\(s\) not in env\.agents"):
        env.rollout(max_steps=20)


# -- Tianshou --------------------------------------------------------------------------------
def test_tianshou_example():
    pytest.importorskip("tianshou", reason="tianshou not installed ([tianshou])")
    out = example("tianshou_pettingzoo").main(
        ["--steps", "60", "--n-uavs", "3", "--max-cycles", "4", "--num-envs", "2"]
    )
    assert out["n_collected_steps"] >= 60 and out["n_collected_episodes"] >= 2
    assert out["agent_ids_seen"] == ["uav_0", "uav_1", "uav_2"]
    assert out["reward_shape"][1] == 3 and 0 < out["action_range"][0] <= out["action_range"][1]


def test_tianshou_v1_example():
    """v1 in mask mode: every UAV acts in turn all episode long, down ones too (ignored)."""
    pytest.importorskip("tianshou", reason="tianshou not installed ([tianshou])")
    out = example("tianshou_pettingzoo").main(
        ["--steps", "180", "--num-envs", "2", "--maintain-below", "0.8", *V1_ARGS]
    )
    assert out["n_collected_steps"] >= 180 and out["n_collected_episodes"] >= 2
    assert out["agent_ids_seen"] == ["uav_0", "uav_1", "uav_2"] and out["reward_shape"][1] == 3
    assert out["maintenance_requests"] > 0 and out["down_agent_steps"] > 0
    assert 0 < out["share_weight_range"][0] <= out["share_weight_range"][1] <= 1


@v1_xfail(
    "Tianshou's PettingZooEnv reports the flags of the next agent to act; after a UAV goes down "
    "(agent_death='remove') the AEC view selects it first, so Tianshou sees truncated=True and "
    "ends the whole episode: use agent_death='mask'"
)
def test_tianshou_v1_remove_episode_goes_on_when_a_uav_goes_down():
    pytest.importorskip("tianshou", reason="tianshou not installed ([tianshou])")
    from tianshou.env import PettingZooEnv

    env = PettingZooEnv(uav_fleet_v1.env(n_uavs=3, max_cycles=20, agent_death="remove"))
    env.reset(seed=0)
    request = np.array([1.0, 1.0], np.float32)  # everyone asks for maintenance: one goes
    with documented_failure(AssertionError, "Tianshou ended the episode"):
        for _ in range(3 * 20):
            _, _, term, trunc, info = env.step(request)
            if term or trunc:
                break
        elapsed = info["missions_elapsed"]
        assert elapsed == 20, f"Tianshou ended the episode after {elapsed} of 20 missions"


# -- RLlib (own environment) -----------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_local():
    """One local Ray instance for the RLlib tests (the examples start one only if none is up)."""
    pytest.importorskip("ray.rllib", reason=RLLIB_SKIP)
    import ray

    if ray.is_initialized():  # someone else's instance: use it, leave it up
        yield
        return
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_rllib_ppo_example(ray_local):
    out = example("rllib_ppo").main(["--steps", "256", "--iterations", "2", "--max-cycles", "20"])
    assert out["iterations"] == 2 and out["env_steps_sampled"] >= 256
    assert out["agent_steps_sampled"] == 4 * out["env_steps_sampled"]
    assert out["render_is_text"] and out["learner_modules"] == ["shared"]


RLLIB_V1 = ["--steps", "256", "--iterations", "2", *V1_ARGS]


def test_rllib_ppo_v1_mask_example(ray_local):
    out = example("rllib_ppo").main([*RLLIB_V1, "--agent-death", "mask"])
    assert out["iterations"] == 2 and out["env_steps_sampled"] >= 256
    assert out["agent_steps_sampled"] == 3 * out["env_steps_sampled"]  # every UAV, every step
    assert out["episode_len_mean"] == 20 and out["learner_modules"] == ["shared"]


def test_rllib_ppo_v1_remove_where_uavs_never_come_back(ray_local):
    """attrition: a failed UAV is lost, it leaves the episode for good (RLlib supports that)."""
    out = example("rllib_ppo").main(
        [*RLLIB_V1, "--agent-death", "remove", "--scenario", "attrition", "--max-distance", "600"]
    )
    assert out["env_steps_sampled"] >= 256
    assert out["agent_steps_sampled"] < 3 * out["env_steps_sampled"]  # lost UAVs left
    assert out["episode_len_mean"] <= 20


@v1_xfail(
    "RLlib's MultiAgentEpisode refuses an agent that is back after it was done (truncated when "
    "its UAV went down): use agent_death='mask', or 'remove' only where UAVs never come back"
)
def test_rllib_ppo_v1_remove_with_returns(ray_local):
    from ray.rllib.utils.error import MultiAgentEnvError

    with documented_failure(MultiAgentEnvError, r"already had its `SingleAgentEpisode\.is_done`"):
        example("rllib_ppo").main([*RLLIB_V1, "--agent-death", "remove"])
