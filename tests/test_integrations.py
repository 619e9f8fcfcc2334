"""The env in other libraries (issue 6): every example in ``examples/`` runs for real with a tiny
budget, and the env passes PettingZoo's conformance tests on whatever versions are installed.

Each library's test is skipped, with the reason, where the library is missing.
``.ci/integrations.sh`` builds the environments where they run, under ``.venvs/`` of the clone
(or ``$UAV_VENVS``): ``integ`` (SB3, TorchRL, Tianshou on the newest releases), ``compat``
(pettingzoo 1.26 + gymnasium 1.2) and ``rllib`` (RLlib, which pins gymnasium 1.2.2).
``UAV_EXPECT_PETTINGZOO`` / ``UAV_EXPECT_GYMNASIUM`` (set by that script where it pins a version)
make the version test fail if an environment drifted from what it claims to test; where one is
unset its version test is skipped, with the reason, rather than passed.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pettingzoo
import pytest
import torch
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test

from uav_fleet_env import uav_fleet_v0

torch.set_num_threads(1)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
RLLIB_SKIP = (
    "RLlib is not installed here (it pins gymnasium 1.2.2, so it has its own environment): run "
    "`bash .ci/integrations.sh --rllib`, or pip install 'uav-fleet-rl[rllib]' in a separate venv"
)


def example(name: str):
    """Import ``examples/<name>.py`` as a module (examples are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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


def test_pettingzoo_registry_where_available():
    if not hasattr(pettingzoo, "make"):
        pytest.skip(f"pettingzoo {pettingzoo.__version__} has no register/make (added in 1.27)")
    par = pettingzoo.make("parallel", "uav_fleet/UAVFleet-v0", n_uavs=2)
    aec = pettingzoo.make("aec", "uav_fleet/UAVFleet-v0", n_uavs=2)
    assert par.possible_agents == aec.possible_agents == ["uav_0", "uav_1"]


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


# -- Tianshou --------------------------------------------------------------------------------
def test_tianshou_example():
    pytest.importorskip("tianshou", reason="tianshou not installed ([tianshou])")
    out = example("tianshou_pettingzoo").main(
        ["--steps", "60", "--n-uavs", "3", "--max-cycles", "4", "--num-envs", "2"]
    )
    assert out["n_collected_steps"] >= 60 and out["n_collected_episodes"] >= 2
    assert out["agent_ids_seen"] == ["uav_0", "uav_1", "uav_2"]
    assert out["reward_shape"][1] == 3 and 0 < out["action_range"][0] <= out["action_range"][1]


# -- RLlib (own environment) -----------------------------------------------------------------
def test_rllib_ppo_example():
    pytest.importorskip("ray.rllib", reason=RLLIB_SKIP)
    out = example("rllib_ppo").main(["--steps", "256", "--iterations", "2", "--max-cycles", "20"])
    assert out["iterations"] == 2 and out["env_steps_sampled"] >= 256
    assert out["agent_steps_sampled"] == 4 * out["env_steps_sampled"]
    assert out["render_is_text"] and out["learner_modules"] == ["shared"]
