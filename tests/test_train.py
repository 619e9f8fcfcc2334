"""allocator/train.py and allocator/evaluate.py: smoke, determinism, exact resume, bad input."""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from policy_checks import assert_flies_exactly
from script_modules import load_script

from allocator import evaluate as evaluate_cli
from allocator import train as train_mod
from allocator.checkpoint import load_policy
from allocator.checkpoint_file import POLICY_FORMAT
from allocator.cli import add_config_arguments, from_flat, given_settings
from allocator.export import export
from allocator.features import FeatureConfig
from allocator.policy import AllocatorPolicy
from allocator.run_directory import RunDirectory
from allocator.sac import SACAgent, SACConfig
from baselines.harness import evaluate
from baselines.registry import make_policy

REPO = Path(__file__).resolve().parents[1]
TINY = [
    "--n-uavs", "2", "--warmup-steps", "20", "--sac.batch-size", "32", "--num-envs", "2",
    "--eval-every", "20", "--eval-episodes", "4", "--checkpoint-every", "20", "--log-every", "10",
    "--sac.hidden-sizes", "32", "32", "--sac.buffer-size", "5000", "--bc-updates", "20",
    "--actor-delay", "10",
]  # fmt: skip


PAPER_SETUP = ["--features.action", "direct", "--sac.lr", "1e-4", "--sac.actor-lr", "1e-4",
               "--warmup-policy", "random", "--actor-delay", "0"]  # fmt: skip


def run(out: Path, steps: int, *extra: str) -> Path:
    train_mod.main([*TINY, "--total-steps", str(steps), "--out", str(out), *extra])
    return out


def actor_weights(path: Path) -> dict[str, torch.Tensor]:
    state = torch.load(path / "last.pt", weights_only=True)
    return state["agent"]["actor"]


def assert_same_weights(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_cli_smoke_run_writes_everything(tmp_path):
    out = run(tmp_path / "run", 40)
    for name in ("config.json", "metrics.csv", "episodes.csv", "eval.csv", "last.pt", "best.pt",
                 "training_curve.png"):  # fmt: skip
        assert (out / name).is_file(), name
    meta = json.loads((out / "config.json").read_text())
    assert meta["config"]["n_uavs"] == 2 and meta["config"]["sac"]["hidden_sizes"] == [32, 32]
    assert meta["config"]["reward_scale"] == pytest.approx(0.01)
    assert len((out / "eval.csv").read_text().splitlines()) == 3  # header + steps 20 and 40
    agent, features, cfg = load_policy(out / "best.pt")
    assert agent.act_dim == 2 and features.n_uavs == 2 and cfg["sac"]["policy"] == "dirichlet"
    # config.json holds the resolved config, every field: it rebuilds the run's TrainConfig
    config = train_mod.TrainConfig.from_dict(meta["config"])
    assert config.to_dict() == meta["config"] and config.features.n_uavs == 2
    assert config.sac.symmetric_start is True and config.sac.hidden_sizes == (32, 32)
    # step 20 is still the critic burn-in (0 updates): best.pt is the policy the actor learned
    assert torch.load(out / "best.pt", weights_only=True)["step"] == 40
    # last.pt is a policy too, with the same action mapping (prior included) as best.pt
    _, last_features, _ = load_policy(out / "last.pt")
    assert last_features == features
    assert (features.action, features.prior) == ("residual", "wear_aware_tuned")
    start, best = RunDirectory.open(out).evaluations()
    assert start is not None and best is not None and best[0] == 40


def test_the_end_of_a_run_says_when_best_pt_is_below_its_starting_policy(tmp_path):
    config = {"warmup_steps": 1000, "updates_per_step": 1, "update_every": 1, "actor_delay": 3000,
              "bc_updates": 0,
              "features": {"action": "residual"}, "env": "uav_fleet_v0"}  # fmt: skip
    run_dir = RunDirectory(tmp_path, config)
    # steps 2000 and 4000 are the critic burn-in (the prior); 6000 on is the learned actor
    run_dir.append_csv("eval.csv", ["step", "allocator_missions_mean"],
                       [[2000, 101.97], [4000, 101.97], [6000, 97.5], [8000, 101.3]])  # fmt: skip
    assert run_dir.evaluations() == (101.97, (8000, 101.3))
    assert "BELOW its prior (101.97)" in run_dir.selection_report()
    run_dir.append_csv("eval.csv", [], [[10000, 102.5]])
    report = run_dir.selection_report()
    assert "step 10000" in report and "+0.53 against its prior" in report
    assert "no best.pt" in RunDirectory(tmp_path / "empty", config).selection_report()


def test_an_eval_csv_that_is_not_train_pys_is_named(tmp_path):
    config = {
        "warmup_steps": 10,
        "updates_per_step": 1,
        "update_every": 1,
        "actor_delay": 0,
        "env": "uav_fleet_v0",
    }
    run_dir = RunDirectory(tmp_path, config)
    run_dir.append_csv("eval.csv", ["step", "missions"], [[20, 50.1]])
    with pytest.raises(ValueError, match=r"eval\.csv is not an eval\.csv of train\.py"):
        run_dir.evaluations()


def test_script_entry_point_runs_as_a_file(tmp_path):
    """`python allocator/train.py ...` works as well as `python -m allocator.train`."""
    cmd = [sys.executable, str(REPO / "allocator" / "train.py"), *TINY, "--total-steps", "40",
           "--out", str(tmp_path / "r")]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "r" / "last.pt").is_file()


def test_behaviour_cloning_starts_sac_from_the_warmup_policy(tmp_path):
    """Cloning the warm-up actions makes the actor's deterministic action the prognostic shares."""
    cfg = train_mod.TrainConfig(
        n_uavs=3, total_steps=1, warmup_steps=50, bc_updates=2000, warmup_policy="prognostic",
        sac=SACConfig(batch_size=64, hidden_sizes=(64, 64), buffer_size=1000, lr=1e-4,
                      actor_lr=None),
        features=FeatureConfig(action="direct"),
    )  # fmt: skip
    cfg = cfg.resolved()
    trainer = train_mod.Trainer(cfg, RunDirectory.create(tmp_path / "r", cfg.to_dict(), "test"))
    trainer.start()
    scale = trainer.agent.scaling
    obs = scale.obs(trainer.envs.observe())
    for _ in range(cfg.warmup_steps):  # fill the buffer the way run_loop's warm-up does
        action = trainer._warmup_actions(obs)
        t = trainer.envs.step(action)
        flags = np.zeros(len(obs), bool)
        trainer.agent.buffer.add(obs, action, np.ones(len(obs)), scale.obs(t.final_obs), flags,
                                 flags)  # fmt: skip
        obs = scale.obs(t.obs)
    # The warm-up states whose shares are far from equal (fresh fleets are nearly equal, and so
    # is the initial actor): there the actor has to learn them.
    seen = trainer.agent.buffer.obs[: trainer.agent.buffer.size]
    shares = torch.as_tensor(seen[:, cfg.feature_config().shares_slice])
    far = (shares - 1 / 3).abs().amax(1) > 0.1
    seen, shares = seen[far.numpy()], shares[far]
    assert len(seen) >= 20

    def error() -> float:
        with torch.no_grad():
            pred = trainer.agent.actor(torch.as_tensor(seen)).deterministic
        return float((pred - shares).abs().mean())

    before = error()
    trainer._behaviour_cloning()
    assert error() < 0.6 * before, (before, error())


def test_two_seeded_runs_are_identical(tmp_path):
    a = run(tmp_path / "a", 40)
    b = run(tmp_path / "b", 40)
    assert_same_weights(actor_weights(a), actor_weights(b))
    assert (a / "eval.csv").read_text() == (b / "eval.csv").read_text()
    assert (a / "episodes.csv").read_text() == (b / "episodes.csv").read_text()
    c = run(tmp_path / "c", 40, "--seed", "1")
    assert (a / "episodes.csv").read_text() != (c / "episodes.csv").read_text()


LOGS = ("metrics.csv", "episodes.csv", "eval.csv")
"""Every CSV a run writes."""


def log_rows(path: Path, name: str) -> list[list[str]]:
    """A CSV log's rows, header first, without metrics.csv's wall clock (elapsed_s)."""
    with (path / name).open(newline="") as f:
        rows = list(csv.reader(f))
    if "elapsed_s" in rows[0]:
        i = rows[0].index("elapsed_s")
        rows = [r[:i] + r[i + 1 :] for r in rows]
    return rows


def assert_same_logs(a: Path, b: Path) -> None:
    """Row for row the same CSV logs (metrics.csv up to its clock)."""
    for name in LOGS:
        rows_a, rows_b = log_rows(a, name), log_rows(b, name)
        assert rows_a[0] == rows_b[0], name
        for k, (row_a, row_b) in enumerate(itertools.zip_longest(rows_a, rows_b)):
            assert row_a == row_b, f"{name} line {k + 1}: {row_a} != {row_b}"


class Interrupted(Exception):
    """A crash in the middle of a run."""


def test_resume_equals_an_uninterrupted_run(tmp_path, monkeypatch):
    # A clock that advances half a second a reading: the elapsed times grow with the work done,
    # whatever the machine's speed (rounded to 0.01 s, a fast machine's real ones can all be 0).
    ticks = itertools.count(start=1000.0, step=0.5)
    monkeypatch.setattr(train_mod.time, "perf_counter", lambda: next(ticks))
    whole = run(tmp_path / "whole", 60)
    part = run(tmp_path / "part", 40)
    saved = torch.load(part / "last.pt", weights_only=True)["progress"]["elapsed_s"]
    train_mod.main(["--resume", str(part), "--total-steps", "60"])
    assert_same_weights(actor_weights(whole), actor_weights(part))
    assert_same_logs(whole, part)
    # the resumed run's clock goes on from its checkpoint instead of starting again at 0
    with (part / "metrics.csv").open() as f:
        elapsed = [float(r["elapsed_s"]) for r in csv.DictReader(f)]
    assert len(elapsed) == 6 and elapsed == sorted(set(elapsed)) and elapsed[0] > 0
    assert elapsed[3] <= round(saved, 2) < elapsed[4]  # steps 40 (the checkpoint) and 50


@pytest.mark.parametrize("extra", [[], ["--max-cycles", "1"]], ids=["episodes", "every-step"])
def test_a_run_interrupted_after_its_checkpoint_resumes_to_the_same_logs(
    tmp_path, monkeypatch, extra
):
    """A run that dies past its last checkpoint (step 40) has logged rows that the resumed run
    logs again: they must be dropped, exactly. With --max-cycles 1 every step ends episodes,
    the step right after the checkpoint (41) included."""
    whole = run(tmp_path / "whole", 60, *extra)
    log_episodes = train_mod.Trainer._log_episodes

    def crash_after_step_44(self, slots, missions):
        log_episodes(self, slots, missions)
        if self.progress.step >= 45:
            raise Interrupted

    monkeypatch.setattr(train_mod.Trainer, "_log_episodes", crash_after_step_44)
    with pytest.raises(Interrupted):
        run(tmp_path / "part", 60, *extra)
    part = tmp_path / "part"
    assert torch.load(part / "last.pt", weights_only=True)["progress"]["step"] == 40
    assert int(log_rows(part, "episodes.csv")[-1][0]) > 40  # rows past the checkpoint
    monkeypatch.undo()
    train_mod.main(["--resume", str(part)])
    assert_same_weights(actor_weights(whole), actor_weights(part))
    assert_same_logs(whole, part)


def test_a_run_directory_of_an_earlier_version_is_refused_by_name(tmp_path, capsys):
    """Earlier versions wrote a flat config without a format: it is not guessed at."""
    part = run(tmp_path / "part", 40)
    meta = json.loads((part / "config.json").read_text())
    flat = {"config": {"n_uavs": 2, "policy": "dirichlet", "lr": 3e-4}, "command": "x"}
    for old in (flat, {**meta, "format": "uav-fleet-rl/run/1"}):
        (part / "config.json").write_text(json.dumps(old))
        with pytest.raises(SystemExit):
            train_mod.main(["--resume", str(part), "--total-steps", "60"])
        err = capsys.readouterr().err
        assert "earlier version of uav-fleet-rl" in err and "config.json" in err


def test_a_config_json_missing_a_field_is_refused_by_name(tmp_path, capsys):
    part = run(tmp_path / "part", 40)
    meta = json.loads((part / "config.json").read_text())
    del meta["config"]["sac"]["entropy"]["gap_max"]
    (part / "config.json").write_text(json.dumps(meta))
    with pytest.raises(SystemExit):
        train_mod.main(["--resume", str(part), "--total-steps", "60"])
    assert "missing 'gap_max'" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["last.pt", "best.pt"])
def test_a_checkpoint_of_an_earlier_format_is_refused_by_name(tmp_path, kind):
    out = run(tmp_path / "run", 40)
    state = torch.load(out / kind, weights_only=True)
    old = {"last.pt": "uav-fleet-rl/train-state/2", "best.pt": "uav-fleet-rl/policy/1"}[kind]
    torch.save({**state, "format": old}, out / kind)
    with pytest.raises(ValueError, match="earlier version of uav-fleet-rl"):
        load_policy(out / kind)


def test_existing_run_directory_is_never_overwritten(tmp_path):
    out = run(tmp_path / "run", 40)
    before = (out / "last.pt").read_bytes()
    with pytest.raises(SystemExit):
        run(out, 40)
    assert (out / "last.pt").read_bytes() == before


@pytest.mark.parametrize(
    "args, match",
    [
        (["--sac.batch-size", "64", "--sac.buffer-size", "32"], "batch_size"),
        (["--sac.tau", "0"], "tau"),
        (["--sac.tau", "1.5"], "tau"),
        (["--sac.lr", "-0.001"], "lr"),
        (["--sac.policy", "beta"], "policy"),
        (["--n-uavs", "1"], "n_uavs"),
        (["--warmup-steps", "5"], "warm-up"),
        (["--warmup-policy", "expert"], "warmup_policy"),
        (["--features.kind", "hidden_state", "--warmup-policy", "random"], "feature kind"),
        (
            [
                "--features.kind",
                "state",
                "--features.action",
                "direct",
                "--warmup-policy",
                "prognostic",
            ],
            "needs features.kind",
        ),
        (
            ["--features.kind", "state", "--features.action", "direct", "--bc-updates", "-1"],
            "bc_updates",
        ),
        (["--features.action", "relative"], "action 'relative'"),
        (["--features.kind", "state"], "features must be 'prognostic'"),
        (["--actor-delay", "-1"], "actor_delay"),
        (["--sac.actor-lr", "-0.00001"], "actor_lr"),
        # refused before the run directory exists, not by the trainer inside it
        (["--seed", "-1"], "seed must be >= 0"),
        (["--eval-seed", "-1"], "eval_seed must be >= 0"),
        (["--torch-threads", "0"], "torch_threads must be >= 1"),
        (["--reward-scale", "-1"], "reward_scale must be > 0"),
        (["--reward-scale", "nan"], "reward_scale must be a finite number"),
        (["--reward-scale", "0"], "reward_scale must be > 0"),  # not replaced by the default
        (["--sac.lr", "inf"], "lr must be a finite number"),
        (["--sac.actor-lr", "inf"], "actor_lr must be a finite number"),
        (["--sac.gamma", "nan"], "gamma must be a finite number"),
        (["--sac.initial-alpha", "inf"], "initial_alpha must be a finite number"),
        (["--max-distance", "0"], "max_distance"),  # was a ZeroDivisionError
        (["--max-distance", "inf"], "max_distance"),
        (["--warmup-concentration", "inf"], "warmup_concentration"),
        (["--sac.hidden-sizes", "1000000000"], "parameters"),  # refused before allocating
        (["--sac.buffer-size", "1000000000000"], "GiB of replay memory"),  # was a mid-run failure
    ],
)
def test_invalid_hyperparameters_are_rejected(tmp_path, capsys, args, match):
    with pytest.raises(SystemExit) as exit_:
        run(tmp_path / "bad", 40, *args)
    assert exit_.value.code == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_an_out_that_cannot_be_a_run_directory_is_named(tmp_path, capsys, monkeypatch):
    a_file = tmp_path / "file"
    a_file.write_text("not a directory")
    for out, words in ((a_file, "is an existing file"), (a_file / "run", "cannot create")):
        with pytest.raises(SystemExit) as exit_:
            run(out, 40)
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert str(out) in err and words in err, err
    assert a_file.read_text() == "not a directory"
    # a read-only parent (simulated: root may write anywhere): no half-made directory remains
    os_open = os.open

    def read_only(path, *args, **kwargs):  # config.json's temporary file cannot be created
        if Path(path).name.startswith(".config.json."):
            raise PermissionError(13, "Permission denied", str(path))
        return os_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", read_only)
    with pytest.raises(SystemExit) as exit_:
        run(tmp_path / "new" / "run", 40)
    assert exit_.value.code == 2
    assert "Permission denied" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes anyway")
def test_an_out_under_a_read_only_directory_is_named(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(SystemExit) as exit_:
            run(locked / "run", 40)
    finally:
        locked.chmod(0o700)
    assert exit_.value.code == 2
    assert str(locked / "run") in capsys.readouterr().err
    assert not (locked / "run").exists()


def test_resume_refuses_a_total_that_trains_nothing(tmp_path, capsys):
    out = run(tmp_path / "run", 40)
    logs = {name: (out / name).read_bytes() for name in LOGS}
    last = (out / "last.pt").read_bytes()
    for extra in (["--total-steps", "40"], ["--total-steps", "30"], []):
        with pytest.raises(SystemExit) as exit_:
            train_mod.main(["--resume", str(out), *extra])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert "checkpoint" in err and "at step 40" in err and str(out) in err, err
    assert {name: (out / name).read_bytes() for name in LOGS} == logs
    assert (out / "last.pt").read_bytes() == last


def test_resume_rejects_a_missing_or_foreign_directory(tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match="run directory"):
        train_mod.resume(tmp_path)
    with pytest.raises(SystemExit):  # the CLI says so instead of a traceback
        train_mod.main(["--resume", str(tmp_path)])
    assert "not a run directory" in capsys.readouterr().err


def test_resume_refuses_to_change_the_config(tmp_path, capsys):
    out = run(tmp_path / "run", 40)
    with pytest.raises(SystemExit):
        train_mod.main(["--resume", str(out), "--sac.lr", "0.1"])
    assert "--resume takes only --total-steps" in capsys.readouterr().err


def test_checkpoint_errors_name_the_problem(tmp_path):
    out = run(tmp_path / "run", 40)
    with pytest.raises(ValueError, match="fleet of 2 UAVs, not 3"):
        AllocatorPolicy.from_checkpoint(out / "best.pt", n_uavs=3)
    with pytest.raises(FileNotFoundError):
        AllocatorPolicy.from_checkpoint(tmp_path / "nope.pt")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes((out / "best.pt").read_bytes()[:1000])
    with pytest.raises(ValueError, match="cannot read checkpoint"):
        AllocatorPolicy.from_checkpoint(corrupt)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(ValueError, match="not a"):
        AllocatorPolicy.from_checkpoint(foreign)
    policy = AllocatorPolicy.from_checkpoint(out / "best.pt")
    with pytest.raises(ValueError, match="2 UAVs"):
        evaluate({"allocator": policy}, n_uavs=3, max_distance=200, episodes=2, seed=0)


def test_evaluate_cli_writes_harness_json(tmp_path, capsys):
    out = run(tmp_path / "run", 40)
    target = tmp_path / "eval.json"
    evaluate_cli.main([str(out / "best.pt"), "--episodes", "8", "--out", str(target)])
    doc = json.loads(target.read_text())
    policies = {r["policy"] for r in doc["results"]}
    assert {"allocator", "equal", "proportional", "wear_aware", "oracle"} <= policies
    assert any(p["policy"] == "allocator" and p["vs"] == "oracle" for p in doc["paired"])
    features = doc["config"]["features"]["allocator"]
    assert (features["action"], features["prior"]) == ("residual", "wear_aware_tuned")
    printed = capsys.readouterr().out
    assert (
        f"gap to the oracle closed: {evaluate_cli.describe_gap(doc['versus_best_baseline'][0])}"
        in printed
    )
    with pytest.raises(SystemExit):  # refuses to overwrite
        evaluate_cli.main([str(out / "best.pt"), "--episodes", "8", "--out", str(target)])
    assert "exists" in capsys.readouterr().err


@pytest.mark.slow
def test_two_uav_allocator_beats_equal_split(tmp_path):
    """A short real training run of the paper's method (direct actions, no prior to lean on):
    the 2-UAV allocator beats the equal split, paired CI > 0."""
    out = tmp_path / "n2"
    args = ["--n-uavs", "2", "--total-steps", "6000", "--eval-every", "2000",
            "--eval-episodes", "100", "--sac.hidden-sizes", "64", "64", "--out", str(out),
            *PAPER_SETUP]  # fmt: skip
    train_mod.main(args)
    policy = AllocatorPolicy.from_checkpoint(out / "best.pt")
    policies = {"allocator": policy, "equal": make_policy("equal")}
    result = evaluate(policies, n_uavs=2, max_distance=200, episodes=500, seed=99)
    diff = result.paired("allocator", "equal")
    assert diff.ci95[0] > 0, f"allocator - equal = {diff.mean:+.2f} {diff.ci95}"


def test_critic_resolution_script_compares_critic_and_true_action_effects(tmp_path):
    critic_resolution = load_script("critic_resolution")
    out = run(tmp_path / "run", 40)
    doc = critic_resolution.measure(out / "last.pt", episodes=3, actions=3, seed=0,
                                    fractions=[0.0, 0.5])  # fmt: skip
    assert [r["episode_fraction"] for r in doc["points"]] == [0.0, 0.5]
    first = doc["points"][0]
    assert first["states"] == 3  # every episode is still flying at its start
    for r in doc["points"]:
        assert r["rms_critic_effect"] > 0 and np.isfinite(r["rms_critic_error"])  # samples differ
    # Every candidate the uniform action: replicas of an episode fly identical futures, so every
    # true and every critic effect is exactly zero (common random numbers, exact accounting).
    same = critic_resolution.measure(out / "last.pt", episodes=3, actions=3, seed=0,
                                     fractions=[0.0, 0.5], sample=False)  # fmt: skip
    for r in same["points"]:
        assert r["rms_true_effect"] == 0, r  # exact: the same futures
        assert r["rms_critic_effect"] < 1e-6, r  # the same inputs, up to batched float32 matmul
    slim = tmp_path / "slim.pt"
    export(out / "best.pt", slim)
    with pytest.raises(ValueError, match="slim checkpoint"):
        critic_resolution.measure(slim, episodes=2, actions=2, seed=0, fractions=[0.0])
    direct = run(tmp_path / "direct", 40, "--features.action", "direct")
    with pytest.raises(ValueError, match="not residual"):
        critic_resolution.measure(direct / "last.pt", episodes=2, actions=2, seed=0,
                                  fractions=[0.0])  # fmt: skip


@pytest.mark.parametrize(("prior", "other"), [("wear_aware_tuned", "wear_aware"),
                                              ("wear_aware", "wear_aware_tuned")])  # fmt: skip
def test_an_untrained_residual_allocator_flies_exactly_its_prior(prior, other):
    """Symmetric start + residual actions: before any update the allocator is its prior."""
    cfg = train_mod.TrainConfig(
        n_uavs=3, sac=SACConfig(hidden_sizes=(16,)), features=FeatureConfig(prior=prior)
    ).resolved()
    agent = SACAgent(cfg.feature_config().obs_dim, 3, cfg.sac_config(), seed=0)
    allocator = AllocatorPolicy(agent, cfg.feature_config())
    assert_flies_exactly(allocator, make_policy(prior), 3, unlike=make_policy(other))


def test_select_pretrained_keeps_priors_apart_and_writes_the_recorded_commands(tmp_path, capsys):
    select = load_script("select_pretrained")
    runs = tmp_path / "runs"
    run(runs / "tuned", 40)
    other = run(runs / "other", 40, "--features.prior", "wear_aware", "--seed", "1")
    with pytest.raises(SystemExit):  # one file name per fleet size: which prior would it be?
        select.main([str(runs), "--out", str(tmp_path / "out")])
    assert "several priors" in capsys.readouterr().err
    shutil.rmtree(runs / "tuned")
    select.main([str(runs), "--out", str(tmp_path / "out")])
    readme = (tmp_path / "out" / "README.md").read_text()
    assert (tmp_path / "out" / "uav_fleet_v0-n2.pt").is_file()
    assert "from_pretrained" in readme  # the loading instructions survive a regeneration
    line = next(line for line in readme.splitlines() if "uav_fleet_v0-n2.pt" in line)
    command = line.split("`")[3]
    meta = json.loads((other / "config.json").read_text())
    assert config_of(command) == meta["config"]  # the command as run, --out made portable
    assert command.endswith("--out runs/other --features.prior wear_aware --seed 1")
    assert str(tmp_path) not in readme  # no absolute path of this machine


def config_of(command: str) -> dict:
    """The resolved TrainConfig that ``python allocator/train.py ...`` would train today."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--out")
    add_config_arguments(parser, train_mod.TrainConfig)
    args = parser.parse_args(shlex.split(command)[2:])
    given = given_settings(train_mod.TrainConfig, args)
    return from_flat(train_mod.TrainConfig, given).resolved().to_dict()


@pytest.mark.parametrize(
    ("ci", "gap", "words"),
    [((-0.3, -0.1), -2.0, "none (below it)"), ((-0.01, 0.03), 0.16, "a tie"),
     ((0.02, 0.06), 0.4, "40%"), ((0.02, 0.06), None, "n/a")],
)  # fmt: skip
def test_a_tie_is_never_reported_as_a_share_of_the_gap(ci, gap, words):
    assert words in evaluate_cli.describe_gap({"diff_ci95": list(ci), "gap_closed": gap})


# -- what a user sees: progress without a terminal, --help, the size of last.pt -------------------
def test_progress_lines_when_stdout_is_not_a_terminal(tmp_path, capsys):
    """Under capsys stdout is not a terminal (a log file, CI, nohup): tqdm draws nothing there,
    so a plain line every 5 % of total_steps says how far the run is."""
    run(tmp_path / "run", 40)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("train: step")]
    steps = [int(ln.split()[2].split("/")[0]) for ln in lines]
    assert steps == list(range(2, 41, 2))  # every 5 % of 40 steps
    assert lines[-1].startswith("train: step 40/40 (100%)")
    assert "s elapsed, ~0 s left" in lines[-1] and "episodes, missions (last 10)" in lines[-1]
    assert "warm-up" in lines[0]  # step 2 of 20 warm-up steps: no update yet
    assert "estimating the time left" in lines[0]  # warm-up's rate says nothing of the rest
    last = lines[-1].split("; ")[-1]
    assert last.startswith("entropy ") and "(target " in last and ", alpha " in last


def test_time_left_extrapolates_the_learning_phase_not_the_warm_up():
    """A run of 10,000 steps whose 1,000 warm-up steps took 2 s and whose learning steps take
    0.1 s each: the estimate is the learning steps' rate times the steps left (a linear
    extrapolation of the elapsed time would say ~18 s at step 1,000), none before that phase
    has run ESTIMATE_AFTER steps, 0 at the end."""
    time_left = train_mod.time_left
    assert time_left(500, 10_000, None, 1.0) is None  # warm-up: no learning step measured yet
    since = (1_001, 2.1)  # the end of the first step with updates, on the run's clock
    few = 1_001 + train_mod.ESTIMATE_AFTER - 1
    assert time_left(few, 10_000, since, 2.1 + 0.1 * (few - 1_001)) is None
    assert time_left(2_001, 10_000, since, 102.1) == pytest.approx(0.1 * 7_999)
    assert time_left(10_000, 10_000, since, 902.0) == 0.0


def test_no_progress_lines_on_a_terminal(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(train_mod, "stdout_is_terminal", lambda: True)  # the bar's job there
    run(tmp_path / "run", 40)
    assert "train: step" not in capsys.readouterr().out


def test_progress_lines_of_a_resumed_run_go_on_from_its_step(tmp_path, capsys):
    part = run(tmp_path / "part", 40)
    capsys.readouterr()
    train_mod.main(["--resume", str(part), "--total-steps", "80"])
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("train: step")]
    assert [ln.split()[2] for ln in lines] == [f"{s}/80" for s in range(44, 81, 4)]


def test_help_states_each_default_once(capsys):
    with pytest.raises(SystemExit):
        train_mod.main(["--help"])
    text = capsys.readouterr().out
    options = re.split(r"\n  (?=-)", text.split("options:", 1)[1])
    for option in options:
        said = len(re.findall(r"default", option, flags=re.I))
        assert said <= 1, f"the default is stated {said} times: {' '.join(option.split())}"
    assert "(default: None)" not in text
    flat = " ".join(text.split())
    assert "--out OUT new run directory (default: runs/<env>-n<N>-<policy>-s<seed>-<time>)" in flat
    assert "(default: 4)" in flat and "~150 MB" in flat  # fleet size; last.pt's size


def test_evaluate_help_describes_episodes_and_seed(capsys):
    with pytest.raises(SystemExit):
        evaluate_cli.main(["--help"])
    flat = " ".join(capsys.readouterr().out.split())
    assert "--episodes EPISODES paired episodes" in flat and "(default: 1000)" in flat
    assert "--seed SEED root seed of the episode seeds" in flat and "(default: 0)" in flat


def test_last_pt_holds_only_the_filled_replay_rows(tmp_path):
    """A capacity of 10^6 costs no disk: last.pt saves buffer.size rows (2 fleets x 40 steps)."""
    out = run(tmp_path / "run", 40, "--sac.buffer-size", "1000000")
    buffer = torch.load(out / "last.pt", weights_only=True)["agent"]["buffer"]
    assert buffer["capacity"] == 1_000_000 and buffer["size"] == 80
    assert all(buffer[k].shape[0] == 80 for k in ("obs", "action", "reward", "next_obs"))
    assert (out / "last.pt").stat().st_size < 2_000_000


def pretrained_rows() -> list[tuple[str, str]]:
    readme = (REPO / "allocator" / "pretrained" / "README.md").read_text()
    rows = [line.split("`") for line in readme.splitlines() if line.startswith("| `uav_fleet")]
    return [(cells[1], cells[3]) for cells in rows]


def test_every_pretrained_checkpoint_has_a_row():
    names = {name for name, _ in pretrained_rows()}
    assert names == {p.name for p in (REPO / "allocator" / "pretrained").glob("*.pt")}


@pytest.mark.parametrize(
    ("name", "command"), pretrained_rows(), ids=[n for n, _ in pretrained_rows()]
)
def test_a_pretrained_checkpoints_command_trains_its_recorded_config(name, command):
    """The command in allocator/pretrained/README.md, run today, trains the very config the
    checkpoint holds (every field explicit; a resume only extends total_steps)."""
    state = torch.load(REPO / "allocator" / "pretrained" / name, weights_only=True)
    assert state["format"] == POLICY_FORMAT
    first, *resumed = command.split(" && ")
    want = dict(state["train_config"])
    if resumed:
        words = shlex.split(resumed[0])
        want["total_steps"] = int(words[words.index("--total-steps") + 1])
        got = {**config_of(first), "total_steps": want["total_steps"]}
    else:
        got = config_of(first)
    assert got == want
    out = shlex.split(first)[shlex.split(first).index("--out") + 1]
    assert state["exported_from"] == f"{out}/best.pt"
    agent, features, _ = load_policy(REPO / "allocator" / "pretrained" / name)
    assert features.to_dict() == want["features"] and agent.config.to_dict() == want["sac"]


def test_update_every_k_steps_counts_the_burn_in_in_updates(tmp_path, capsys):
    # TINY: warm-up 20 steps, actor_delay 10 updates; one update every 4 steps after the warm-up
    with pytest.raises(SystemExit):  # 5 updates by step 40: the actor would never learn
        run(tmp_path / "short", 40, "--update-every", "4")
    assert "critic burn-in last to step 63" in capsys.readouterr().err
    out = run(tmp_path / "run", 80, "--update-every", "4")
    state = torch.load(out / "last.pt", weights_only=True)
    assert state["agent"]["n_updates"] == (80 - 20) // 4  # steps 24, 28, ..., 80
    assert RunDirectory.open(out).evaluations()[1][0] == 80  # step 64 on is the learned actor


def test_fused_adam_is_the_default_and_false_is_torchs_loop_bit_for_bit():
    small = {"hidden_sizes": (8,), "batch_size": 16, "buffer_size": 64}

    def critic_after_updates(agent: SACAgent) -> torch.Tensor:
        rng = np.random.default_rng(0)
        obs = rng.random((64, 6), dtype=np.float32)
        agent.buffer.add(obs, agent.random_actions(64), rng.random(64), obs,
                         np.zeros(64, bool), np.zeros(64, bool))  # fmt: skip
        for _ in range(3):
            agent.update()
        return torch.cat([p.detach().flatten() for p in agent.critic.parameters()])

    fused = SACAgent(6, 3, SACConfig(**small), seed=0)
    loop = SACAgent(6, 3, SACConfig(**small, fused_adam=False), seed=0)
    assert fused.critic_opt.defaults["fused"] and not loop.critic_opt.defaults["fused"]
    fused_weights, loop_weights = critic_after_updates(fused), critic_after_updates(loop)
    assert not torch.equal(fused_weights, loop_weights)  # the last bits differ ...
    torch.testing.assert_close(fused_weights, loop_weights)  # ... and only they
    # false is torch's default Adam: the updates of the pretrained checkpoints' runs
    reference = SACAgent(6, 3, SACConfig(**small, fused_adam=False), seed=0)
    reference.critic_opt = torch.optim.Adam(reference.critic.parameters(), lr=reference.config.lr)
    reference.actor_opt = torch.optim.Adam(
        reference.actor.parameters(), lr=reference.config.actor_lr
    )
    assert torch.equal(critic_after_updates(reference), loop_weights)


def test_the_speed_table_compares_recipes_seed_by_seed_on_paired_episodes(tmp_path, capsys):
    script = load_script("training_speed_table")
    runs = tmp_path / "speed"
    for seed in ("0", "1"):
        run(runs / f"loop-s{seed}", 40, "--seed", seed, "--sac.fused-adam", "false")
        run(runs / f"fused-s{seed}", 40, "--seed", seed)
    out = tmp_path / "speed.json"
    args = [str(runs), "--arms", "loop", "fused", "--episodes", "4", "--out", str(out)]
    capsys.readouterr()  # (the trainings' progress lines)
    assert script.main(args) == 0
    doc = json.loads(out.read_text())
    assert doc["recipes"] == {"loop": "the reference", "fused": "sac.fused_adam=True"}
    assert doc["seeds"] == [0, 1] and set(doc["training_seconds"]["fused"]) == {"0", "1"}
    assert {"loop-s0", "fused-s1", "wear_aware_tuned", "oracle"} <= set(doc["missions"])
    table = capsys.readouterr().out
    assert table.count("\n| ") == 2 and "| fused | sac.fused_adam=True |" in table  # 2 arms
    assert script.table(doc) == table.strip()
    with pytest.raises(SystemExit):  # a written result is never replaced silently
        script.main(args)
    assert "exists" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a CI needs two episodes
        script.main([str(runs), "--episodes", "1"])
    assert "--episodes: 1 must be >= 2" in capsys.readouterr().err
    shutil.rmtree(runs / "fused-s1")
    with pytest.raises(SystemExit):  # the arms must have the same seeds
        script.main([*args[:-1], str(tmp_path / "other.json")])
    assert "different seeds" in capsys.readouterr().err
    run(runs / "fused-s1", 40, "--seed", "1", "--max-cycles", "30")
    capsys.readouterr()
    with pytest.raises(SystemExit):  # and differ in their recipe alone
        script.main([*args[:-1], str(tmp_path / "other.json")])
    assert "more than its recipe" in capsys.readouterr().err
