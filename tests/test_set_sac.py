"""The set allocator trained and flown end to end (issue 17): per-UAV features, the mixed-size
env, the set SAC agent, train.py --arch set, checkpoints at any fleet size, bad input."""

from __future__ import annotations

import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from script_modules import load_script

import allocator.train as train_mod
from allocator import evaluate as evaluate_mod
from allocator.checkpoint import load_policy
from allocator.env import AllocatorEnv, SetAllocatorEnv
from allocator.features import FeatureConfig, uav_features
from allocator.policy import AllocatorPolicy, FleetController, SetFleetPolicy
from allocator.sac import SACConfig
from allocator.set_sac import SET_POLICIES, SetSACAgent
from baselines.availability import flying_uavs
from baselines.harness import evaluate, run_fleet_policy
from baselines.registry import make_policy
from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.core.maintenance import scenario_params

SET_TINY = [
    "--arch", "set", "--n-uavs-list", "2", "3", "--warmup-steps", "20", "--sac.batch-size", "32",
    "--num-envs", "4", "--eval-every", "20", "--eval-episodes", "4", "--checkpoint-every", "20",
    "--log-every", "10", "--sac.hidden-sizes", "16", "16", "--sac.buffer-size", "5000",
    "--actor-delay", "10", "--features.action", "direct", "--warmup-policy", "random",
]  # fmt: skip


def set_run(out: Path, steps: int, *extra: str) -> Path:
    train_mod.main([*SET_TINY, "--total-steps", str(steps), "--out", str(out), *extra])
    return out


def seeds(root: int = 0):
    seq = np.random.SeedSequence(root)
    return lambda n: seq.spawn(n)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    return set_run(tmp_path_factory.mktemp("set") / "run", 40)


# -- features ---------------------------------------------------------------------------------
@pytest.mark.parametrize("action", ["direct", "residual"])
def test_uav_rows_hold_each_uavs_own_features_and_permute_with_the_uavs(action):
    config = FeatureConfig(n_uavs=5, max_distance=200.0, action=action)
    env = AllocatorEnv(config, 3, 100, seeds())
    flat = env.reset()
    prior = env.features.prior_shares if action == "residual" else None
    rows = uav_features(flat, config, prior)
    assert rows.shape == (3, 5, config.uav_dim)
    c = 10  # components per UAV: 4 hover bearings and coils, a pusher bearing and coil
    np.testing.assert_array_equal(rows[:, :, :c], flat[:, : 5 * c].reshape(3, 5, c))
    # shares x K: about 1 at any fleet size; they sum to K over the fleet
    np.testing.assert_allclose(rows[:, :, c : c + 3].sum(axis=1), 5.0, rtol=1e-5)
    assert (rows[..., -1] == 1).all()  # everyone up
    # the fleet's context is the same in every row
    assert (rows[:, :, -4:-1] == rows[:, :1, -4:-1]).all()
    # another fleet with the UAVs in another order: the rows come in that order too
    perm = np.array([3, 0, 4, 1, 2])
    state = flat[:, : 5 * c].reshape(3, 5, c)[:, perm].reshape(3, -1)
    extra = flat[:, 5 * c + 2 :]
    shares = [extra[:, i * 5 : (i + 1) * 5][:, perm] for i in range(3)]
    permuted = np.concatenate([state, flat[:, 5 * c : 5 * c + 2], *shares, extra[:, -1:]], 1)
    p_prior = None if prior is None else prior[:, perm]
    np.testing.assert_array_equal(uav_features(permuted, config, p_prior), rows[:, perm])


def test_the_per_uav_view_needs_the_prognostic_features():
    with pytest.raises(ValueError, match="prognostic"):
        _ = FeatureConfig(n_uavs=3, max_distance=200.0, kind="state", action="direct").uav_dim
    config = FeatureConfig(n_uavs=3, max_distance=200.0, action="direct")
    with pytest.raises(ValueError, match=r"shape \(B, 42\)"):
        uav_features(np.zeros((2, 40), np.float32), config)


# -- the mixed-size env -----------------------------------------------------------------------
def test_mixed_sizes_split_the_slots_and_pad_the_small_fleets():
    config = FeatureConfig(max_distance=200.0, action="direct")
    env = SetAllocatorEnv(config, (2, 5), 5, 50, seeds())
    obs = env.reset()
    assert obs.shape == (5, 5, config.uav_dim)
    assert env.sizes.tolist() == [2, 2, 2, 5, 5]
    assert (obs[:3, 2:] == 0).all() and (obs[:3, :2, -1] == 1).all() and (obs[3:, :, -1] == 1).all()
    up = obs[..., -1] > 0
    action = np.where(up, 1.0, 0.0) / up.sum(axis=1, keepdims=True)
    for _ in range(60):  # past max_cycles: every slot has ended an episode and restarted
        t = env.step(action)
        assert t.obs.shape == t.final_obs.shape == obs.shape
        assert ((t.obs[..., -1] > 0) == up).all()
    with pytest.raises(ValueError, match=r"shape \(5, 5\)"):
        env.step(action[:, :2])
    with pytest.raises(ValueError, match="each of the 2 fleet sizes"):
        SetAllocatorEnv(config, (2, 5), 1, 50, seeds())


def test_the_mixed_env_resumes_exactly_from_its_state():
    config = FeatureConfig(max_distance=200.0, action="residual")
    a = SetAllocatorEnv(config, (2, 4), 4, 30, seeds(1))
    a.reset()
    rng = np.random.default_rng(0)
    actions = [rng.dirichlet(np.ones(4), size=4).astype(np.float32) for _ in range(40)]
    for act in actions[:10]:
        a.step(act * (a.observe()[..., -1] > 0))
    state = a.state_dict()
    b = SetAllocatorEnv(config, (2, 4), 4, 30, seeds(1))
    b.reset()
    b.load_state_dict(state)
    # from here each draws its next episodes' seeds from its own stream, the two equal
    stream_a, stream_b = seeds(9), seeds(9)
    for g_a, g_b in zip(a.groups, b.groups, strict=True):
        g_a._next_seeds, g_b._next_seeds = stream_a, stream_b
    for act in actions[10:]:
        ta, tb = a.step(act * (a.observe()[..., -1] > 0)), b.step(act * (b.observe()[..., -1] > 0))
        np.testing.assert_array_equal(ta.obs, tb.obs)
        np.testing.assert_array_equal(ta.reward, tb.reward)


# -- the agent --------------------------------------------------------------------------------
def agent(seed: int = 0, **config) -> SetSACAgent:
    cfg = SACConfig(batch_size=16, buffer_size=500, hidden_sizes=(16, 16), **config)
    return SetSACAgent(7, 6, cfg, seed)


def set_obs(b: int, n: int, n_max: int = 6, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obs = np.zeros((b, n_max, 7), np.float32)
    obs[:, :n, :-1] = rng.random((b, n, 6))
    obs[:, :n, -1] = 1.0
    return obs


def test_the_agent_acts_on_any_n_uavs_and_never_on_a_padded_or_down_uav():
    a = agent()
    for n in (1, 2, 6):
        for det in (True, False):
            act = a.act(set_obs(3, n), deterministic=det)
            assert act.shape == (3, 6) and (act[:, n:] == 0).all()
            np.testing.assert_allclose(act.sum(axis=1), 1.0, rtol=1e-5)
    obs = set_obs(2, 6)
    obs[0, [1, 4], -1] = 0.0  # two UAVs of the first fleet are down
    act = a.act(obs)
    assert (act[0, [1, 4]] == 0).all() and (act[0] > 0).sum() == 4
    wider = np.zeros((2, 9, 7), np.float32)
    wider[:, :6] = obs  # a fleet larger than any trained: the same policy, padded
    np.testing.assert_allclose(a.act(wider, True)[:, :6], a.act(obs, True), rtol=1e-5)


def test_bad_set_input_is_named():
    a = agent()
    with pytest.raises(ValueError, match="no UAV is up"):
        a.act(np.zeros((2, 6, 7), np.float32))
    with pytest.raises(ValueError, match=r"shape \(B, N, 7\)"):
        a.act(np.zeros((2, 7), np.float32))
    with pytest.raises(ValueError, match="a fleet needs at least one UAV"):
        a.act(np.zeros((2, 0, 7), np.float32))
    bad = set_obs(2, 3)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        a.act(bad)
    with pytest.raises(ValueError, match="logistic-normal pins one UAV's logit"):
        SetSACAgent(7, 6, SACConfig(policy="logistic-normal"))


def fill(a: SetSACAgent, seed: int = 0) -> None:
    for n in (2, 4, 6):  # a replay of mixed fleet sizes
        obs = set_obs(20, n, seed=seed + n)
        a.buffer.add(obs, a.random_actions(obs), np.ones(20), obs, np.zeros(20), np.zeros(20))


@pytest.mark.parametrize("policy", SET_POLICIES)
def test_updates_on_mixed_sizes_are_finite_seeded_and_resume_exactly(policy):
    a, b = agent(3, policy=policy), agent(3, policy=policy)
    fill(a), fill(b)
    for _ in range(5):
        ma, mb = a.update(), b.update()
    assert all(torch.isfinite(v) for v in ma.values())
    for k in ma:
        assert torch.equal(ma[k], mb[k]), k
    # the target is the mean over the batch of each row's reference(K) - gap (K - 1)
    assert math_target(6, 1.0, policy) < float(ma["target_entropy"]) < math_target(2, 1.0, policy)
    c = agent(99, policy=policy)
    checkpoint = io.BytesIO()  # through a file, as a resume reads it (no tensors shared with a)
    torch.save(a.state_dict(), checkpoint)
    checkpoint.seek(0)
    c.load_state_dict(torch.load(checkpoint, weights_only=True))
    for _ in range(3):
        mc, ma = c.update(), a.update()
        assert all(torch.equal(mc[k], ma[k]) for k in ma)
    other = agent(4, policy=policy)
    fill(other)
    assert not torch.equal(other.update()["critic_loss"], a.update()["critic_loss"])


def math_target(k: int, gap: float, policy: str = "dirichlet") -> float:
    reference = -k if policy == "gaussian-softmax" else -math.lgamma(k)
    return reference - gap * (k - 1)


@pytest.mark.parametrize("policy", SET_POLICIES)
def test_the_symmetric_start_is_the_uniform_point_at_every_size(policy):
    a = agent(symmetric_start=True, policy=policy)
    for n in (2, 5):
        np.testing.assert_allclose(a.act(set_obs(4, n), deterministic=True)[:, :n], 1 / n,
                                   rtol=1e-6)  # fmt: skip
    # and its entropy meets the initial target at K = 4 (per free dimension, the schedule's gap)
    obs = torch.as_tensor(set_obs(1, 4))
    with torch.no_grad():
        entropy = float(a.actor(obs[..., :-1], obs[..., -1] > 0.5).entropy()[0])
    np.testing.assert_allclose(entropy, math_target(4, a.config.entropy.initial_gap, policy),
                               rtol=1e-4)  # fmt: skip


# -- train.py --arch set ----------------------------------------------------------------------
def test_a_set_run_trains_on_mixed_sizes_and_evaluates_each(trained):
    config = json.loads((trained / "config.json").read_text())["config"]
    assert config["arch"] == "set" and config["n_uavs_list"] == [2, 3]
    assert config["n_uavs"] == 3 and config["features"]["n_uavs"] == 3
    header = (trained / "eval.csv").read_text().splitlines()[0].split(",")
    assert {"n2_allocator_missions_mean", "n3_diff_ci95_lo", "allocator_missions_mean"} <= set(
        header
    )
    agent_, features, _ = load_policy(trained / "last.pt")
    assert isinstance(agent_, SetSACAgent) and features.uav_dim == agent_.uav_dim


def test_a_gaussian_softmax_set_run_trains_and_flies_another_n_uavs(tmp_path):
    run = set_run(tmp_path / "gs", 40, "--sac.policy", "gaussian-softmax")
    agent_, _, _ = load_policy(run / "last.pt")
    assert isinstance(agent_, SetSACAgent) and agent_.config.policy == "gaussian-softmax"
    policy = AllocatorPolicy.from_checkpoint(run / "last.pt", n_uavs=5)
    result = evaluate({"set": policy}, n_uavs=5, max_distance=200.0, episodes=2, seed=0)
    assert result.summary("set").mean > 0


def test_two_seeded_set_runs_are_identical_and_a_resume_continues_exactly(tmp_path):
    whole = set_run(tmp_path / "whole", 50)
    part = set_run(tmp_path / "part", 40)
    train_mod.main(["--resume", str(part), "--total-steps", "50"])
    a = torch.load(whole / "last.pt", weights_only=True)["agent"]["actor"]
    b = torch.load(part / "last.pt", weights_only=True)["agent"]["actor"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert (whole / "eval.csv").read_text() == (part / "eval.csv").read_text()
    assert (whole / "episodes.csv").read_text() == (part / "episodes.csv").read_text()


@pytest.mark.parametrize("n", [2, 4, 7])
def test_a_set_checkpoint_flies_n_uavs_list_it_never_saw(trained, n):
    policy = AllocatorPolicy.from_checkpoint(trained / "best.pt", n_uavs=n)
    policies = {"set": policy, "equal": make_policy("equal")}
    result = evaluate(policies, n_uavs=n, max_distance=200.0, episodes=3, seed=0)
    assert result.summary("set").mean > 0
    env = uav_fleet_v0.parallel_env(n_uavs=n)
    controller = FleetController(trained / "best.pt", env)
    env.reset(seed=0)
    steps = 0
    while env.agents and steps < 50:
        actions = controller(env)
        assert len(actions) == n
        np.testing.assert_allclose(sum(float(v[0]) for v in actions.values()), 1.0, rtol=1e-5)
        env.step(actions)
        steps += 1


def test_evaluate_cli_takes_a_n_uavs_for_a_set_checkpoint_only(trained, tmp_path, capsys):
    out = tmp_path / "n5.json"
    evaluate_mod.main([str(trained / "best.pt"), "--n-uavs", "5", "--episodes", "3",
                       "--out", str(out)])  # fmt: skip
    doc = json.loads(out.read_text())
    assert doc["config"]["n_uavs_list"] == [5]
    with pytest.raises(SystemExit):
        evaluate_mod.main([str(trained / "best.pt"), "--n-uavs", "0", "--out",
                           str(tmp_path / "x.json")])  # fmt: skip
    assert "--n-uavs must be >= 2" in capsys.readouterr().err
    mlp = Path(train_mod.__file__).parent / "pretrained" / "uav_fleet_v0-n4.pt"
    with pytest.raises(SystemExit):
        evaluate_mod.main([str(mlp), "--n-uavs", "6", "--out", str(tmp_path / "y.json")])
    assert "fixed-size (arch mlp) allocator for a fleet of 4 UAVs, not 6" in capsys.readouterr().err
    env = uav_fleet_v0.parallel_env(n_uavs=6)
    with pytest.raises(ValueError, match=r"for 4 UAVs, the env has 6 \(arch mlp"):
        FleetController(mlp, env)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--n-uavs-list", "4", "8"], "needs arch 'set'"),
        (["--arch", "set", "--n-uavs-list", "1", "4"], "distinct sizes >= 2"),
        (["--arch", "set", "--n-uavs-list", "4", "4"], "distinct sizes >= 2"),
        (["--arch", "set", "--n-uavs", "4", "--n-uavs-list", "4", "8"], "not both"),
        (["--arch", "set", "--sac.policy", "logistic-normal"], "has the policies"),
        (["--arch", "set", "--features.kind", "wear_rate", "--features.action", "direct"],
         "features.kind must be 'prognostic'"),
        (["--arch", "set", "--bc-updates", "5"], "bc_updates needs warmup_policy 'rule'"),
        (["--arch", "set", "--warmup-policy", "rule"],
         "flies a uav_fleet_v1 scenario's tuned rule"),
        (["--env", "uav_fleet_v1", "--arch", "set", "--scenario", "attrition", "--features.action",
          "direct", "--warmup-policy", "rule"], "fleets that end together"),
        (["--env", "uav_fleet_v1", "--arch", "set", "--features.action", "direct",
          "--warmup-policy", "rule", "--checkpoint-every", "500"],
         "checkpoint_every > warmup_steps"),
        (["--arch", "transformer"], "arch 'transformer' is not one of"),
    ],
)  # fmt: skip
def test_bad_set_settings_are_named(tmp_path, capsys, args, match):
    with pytest.raises(SystemExit):
        train_mod.main([*args, "--total-steps", "5000", "--out", str(tmp_path / "r")])
    assert match in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


# -- uav_fleet_v1: UAVs go down and come back --------------------------------------------------
class Watched(SetFleetPolicy):
    """The set policy, checking every decision it takes."""

    decisions = 0
    saw_down = 0

    def act(self, obs):
        shares, maintain = super().act(obs)
        flying = flying_uavs(maintain, obs)  # requests are ignored where nothing maintains
        assert (shares[~flying] == 0).all(), "a share for a UAV that does not fly"
        some = flying.any(axis=1)
        np.testing.assert_allclose(shares[some].sum(axis=1), 1.0, rtol=1e-5)
        assert (shares[~some] == 0).all()
        Watched.decisions += 1
        Watched.saw_down += int((~obs.up).sum())
        return shares, maintain


@pytest.mark.parametrize("scenario", ["attrition", "maintenance"])
def test_on_v1_the_set_policy_never_allocates_to_a_uav_that_is_down(trained, scenario):
    policy = Watched(AllocatorPolicy.from_checkpoint(trained / "best.pt"))
    Watched.decisions = Watched.saw_down = 0
    params = scenario_params(scenario, max_cycles=120)
    metrics = run_fleet_policy(policy, 5, params, np.arange(6, dtype=np.uint32))
    assert Watched.decisions == 120 or (scenario == "attrition" and Watched.decisions > 0)
    assert Watched.saw_down > 0  # availability did change mid-episode
    assert np.isfinite(metrics.ret).all()


def test_the_controller_flies_a_set_allocator_on_a_v1_parallel_env(trained):
    env = uav_fleet_v1.parallel_env(n_uavs=5, scenario="maintenance", max_cycles=80,
                                    agent_death="remove")  # fmt: skip
    controller = FleetController(trained / "best.pt", env)
    env.reset(seed=3)
    down_seen = False
    while env.agents:
        actions = controller(env)
        assert set(actions) == set(env.agents)  # only the UAVs that are up get an action
        down_seen |= len(env.agents) < 5
        env.step(actions)
    assert env.unwrapped.num_moves == 80 and down_seen
    mlp = Path(train_mod.__file__).parent / "pretrained" / "uav_fleet_v0-n4.pt"
    with pytest.raises(ValueError, match="needs an arch 'set' allocator"):
        FleetController(mlp, uav_fleet_v1.parallel_env(n_uavs=4))


@pytest.mark.slow
def test_the_comparison_script_scores_seeds_against_equal_and_the_oracle(trained, tmp_path, capsys):
    table = load_script("set_allocator_table")
    runs = tmp_path / "runs"
    for seed in (0, 1):  # two "seeds" (the same run): a t interval over seeds exists
        (runs / f"set-s{seed}").mkdir(parents=True)
        shutil.copy(trained / "best.pt", runs / f"set-s{seed}" / "best.pt")
    out = tmp_path / "set.json"
    args = [str(runs), "--out", str(out), "--episodes", "4", "--sizes", "2", "5",
            "--v1-sizes", "3", "--v1-episodes", "2"]  # fmt: skip
    assert table.main(args) == 0
    doc = json.loads(out.read_text())
    n2, n5 = doc["rows"]
    assert n2["trained"] and not n5["trained"]
    assert n2["baseline_score"]["equal"] == 0 and n2["baseline_score"]["oracle"] == 1
    m = n2["missions"]
    want = (m["set0"] - m["equal"]) / (m["oracle"] - m["equal"])
    assert n2["set"]["score"][0] == pytest.approx(want)
    assert n2["set"]["score"][0] == n2["set"]["score"][1]  # the same checkpoint, same episodes
    (v1,) = doc["v1_rows"]
    assert v1["n_uavs"] == 3 and set(v1["returns"]) >= {"set0", "wear_aware+life10"}
    printed = capsys.readouterr().out
    assert "| 5 | zero-shot |" in printed and "| 3 |" in printed
    with pytest.raises(SystemExit):  # a written result is never replaced silently
        table.main(args)
    assert "exists" in capsys.readouterr().err


def test_the_sampling_script_flies_each_checkpoint_as_its_mean_and_sampled(
    trained, tmp_path, capsys
):
    script = load_script("set_policy_sampling")
    runs = tmp_path / "drift"
    runs.mkdir()
    for seed in (0, 1):  # two "seeds" (the same checkpoint): a t interval over seeds exists
        shutil.copy(trained / "best.pt", runs / f"s{seed}-40.pt")
    out = tmp_path / "sampling.json"
    args = [str(runs), "--steps", "40", "--sizes", "3", "--episodes", "4", "--out", str(out)]
    assert script.main(args) == 0
    doc = json.loads(out.read_text())
    (row,) = doc["rows"]
    score = row["score"]
    assert score["equal"] == 0 and score["oracle"] == 1
    assert score["s0-40-mean"] == score["s1-40-mean"]  # the same policy, the same episodes
    assert score["s0-40-sampled"] != score["s0-40-mean"]  # sampling flies other shares
    assert "| 40 | 3 |" in capsys.readouterr().out
    again = tmp_path / "again.json"
    script.main([*args[:-1], str(again)])
    assert json.loads(again.read_text())["rows"] == doc["rows"]  # the same draws again
    with pytest.raises(SystemExit):  # a written result is never replaced silently
        script.main(args)
    with pytest.raises(FileNotFoundError, match=r"step\(s\) \[50\]"):
        script.main([str(runs), "--steps", "40", "50", "--sizes", "3", "--episodes", "4"])
    shutil.copy(trained / "best.pt", runs / "s0-50.pt")  # seed 1 has no step 50
    with pytest.raises(FileNotFoundError, match=r"no \['s1-50.pt'\]"):
        script.main([str(runs), "--steps", "40", "50", "--sizes", "3", "--episodes", "4"])
