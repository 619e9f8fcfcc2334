"""allocator/sweep_spec.py, sweep_directory.py, sweep.py and aggregate.py: search spaces, sweep
directories, the periodic driver, aggregation (no Ray needed), and real sweeps on a local 2-CPU
Ray instance (skipped without the ``ray`` extra), with the fault drill that makes trials fail."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from allocator import aggregate as agg
from allocator import sweep
from allocator.run_directory import RUN_FORMAT, RunDirectory
from allocator.sac import SACConfig
from allocator.sweep_directory import MARKER, SWEEP_FORMAT, prepare_directory
from allocator.sweep_spec import SweepError, SweepSpec, load_spec_file, train_config
from allocator.train import TrainConfig, Trainer, train
from baselines.stats import mean_ci

REPO = Path(__file__).resolve().parents[1]
TINY = {
    "n_uavs": 2, "total_steps": 40, "warmup_steps": 20, "sac.batch_size": 32,
    "sac.hidden_sizes": [32, 32], "eval_every": 20, "eval_episodes": 4, "num_envs": 2,
    "sac.buffer_size": 5000, "actor_delay": 10,
}  # fmt: skip
TINY_ARGS = [
    "--n-uavs", "2", "--total-steps", "40", "--warmup-steps", "20", "--sac.batch-size", "32",
    "--sac.hidden-sizes", "32", "32", "--eval-every", "20", "--eval-episodes", "4",
    "--num-envs", "2", "--sac.buffer-size", "5000", "--actor-delay", "10",
]  # fmt: skip


def tiny_config(**changes) -> TrainConfig:
    return train_config({**TINY, **changes})


def actor(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path / "last.pt", weights_only=True)["agent"]["actor"]


def assert_same_run(a: Path, b: Path) -> None:
    """Identical evaluations, episodes and final actor weights."""
    for name in ("eval.csv", "episodes.csv"):
        assert (a / name).read_text() == (b / name).read_text(), name
    wa, wb = actor(a), actor(b)
    assert wa.keys() == wb.keys()
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=0)


# -- search spaces --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "doc, match",
    [
        ({"grid": {"n_uav": [2, 4]}}, "unknown setting 'n_uav'; did you mean 'n_uavs'"),
        ({"grid": {"fleet_size": [2, 4]}}, "'fleet_size'; it is now called 'n_uavs'"),
        ({"fixed": {"learning_rate": 1e-3}}, "unknown setting 'learning_rate'"),
        ({"sample": {"sac.lrr": {"loguniform": [1e-5, 1e-3]}}}, "did you mean 'sac.lr'"),
        ({"fixed": {"lr": 1e-3}}, "did you mean 'sac.lr'"),
        ({"grids": {"seed": [0]}}, "unknown key"),
        ({"grid": {"seed": []}}, "non-empty list"),
        ({"grid": {"seed": [0, 0]}}, "repeated"),
        ({"grid": {"seed": ["zero"]}}, "seed='zero': expected int"),
        ({"grid": {"sac.hidden_sizes": [[32, "x"]]}}, "hidden_sizes"),
        ({"grid": {"seed": [0]}, "fixed": {"seed": 1}}, "more than once"),
        ({"grid": {"torch_threads": [1, 2]}}, "cannot be swept"),
        ({"sample": {"sac.lr": {"normal": [0, 1]}}}, "one of"),
        ({"sample": {"sac.lr": {"loguniform": [0.0, 1e-3]}}}, "low > 0"),
        ({"sample": {"sac.lr": {"uniform": [1e-3, 1e-4]}}}, "low < high"),
        ({"sample": {"sac.batch_size": {"uniform": [32, 64]}}}, "randint or choice"),
        ({"grid": {"seed": [0]}, "num_samples": 3}, "num_samples > 1"),
        ({"max_failures": -1}, "max_failures"),
    ],
)
def test_bad_search_spaces_are_rejected(doc, match):
    with pytest.raises(SweepError, match=match):
        SweepSpec.from_dict(doc)


def test_invalid_trial_values_fail_before_any_training():
    spec = SweepSpec.from_dict({"grid": {"sac.policy": ["dirichlet", "beta"]}, "fixed": TINY})
    with pytest.raises(SweepError, match=r"invalid trial.*beta"):
        spec.check_trials()
    fixed = {k: v for k, v in TINY.items() if k != "warmup_steps"}
    spec = SweepSpec.from_dict({"grid": {"warmup_steps": [20, 5]}, "fixed": fixed})
    with pytest.raises(SweepError, match="warm-up"):
        spec.check_trials()


def test_grid_points_and_param_space():
    spec = SweepSpec.from_dict({
        "grid": {"seed": [0, 1, 2], "sac.policy": ["dirichlet", "logistic-normal"],
                 "sac.hidden_sizes": [[32, 32], [64]]},
        "fixed": {**{k: v for k, v in TINY.items() if k != "sac.hidden_sizes"}, "sac.lr": 3e-4},
        "sample": {"sac.entropy.initial_gap": {"uniform": [0.1, 0.5]}},
        "num_samples": 2,
    })  # fmt: skip
    points = list(spec.grid_points())
    assert len(points) == 12 and spec.check_trials() == 24
    assert {(p["seed"], p["sac.policy"], tuple(p["sac.hidden_sizes"])) for p in points} == {
        (s, p, h) for s in (0, 1, 2) for p in ("dirichlet", "logistic-normal")
        for h in ((32, 32), (64,))
    }  # fmt: skip
    assert all(p["sac.lr"] == 3e-4 and "sac.entropy.initial_gap" not in p for p in points)
    assert train_config(points[0]).sac.hidden_sizes in ((32, 32), (64,))

    class FakeTune:  # the param space is built from Tune's constructors, called like this
        @staticmethod
        def grid_search(values):
            return ("grid", values)

        @staticmethod
        def uniform(lo, hi):
            return ("uniform", lo, hi)

    space = spec.param_space(FakeTune)
    assert space["seed"] == ("grid", [0, 1, 2]) and space["sac.lr"] == 3e-4
    assert space["sac.entropy.initial_gap"] == ("uniform", 0.1, 0.5)


def test_values_are_coerced_to_the_field_types():
    spec = SweepSpec.from_dict(
        {"fixed": {"total_steps": 3e4, "sac.lr": 1, "sac.entropy.initial_gap": 0}}
    )
    assert spec.fixed == {"total_steps": 30000, "sac.lr": 1.0, "sac.entropy.initial_gap": 0.0}
    with pytest.raises(SweepError, match="expected int"):
        SweepSpec.from_dict({"fixed": {"total_steps": 2.5}})
    with pytest.raises(SweepError, match="expected int"):
        SweepSpec.from_dict({"fixed": {"seed": True}})


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_spec_files_and_command_line_overrides(tmp_path, suffix):
    doc = {"grid": {"seed": [0, 1], "sac.policy": ["dirichlet"]}, "fixed": {"total_steps": 100}}
    path = tmp_path / f"spec{suffix}"
    if suffix == ".yaml":
        yaml = pytest.importorskip("yaml")
        path.write_text(yaml.safe_dump(doc))
    else:
        path.write_text(json.dumps(doc))
    assert load_spec_file(path).to_dict() == SweepSpec.from_dict(doc).to_dict()
    args = sweep.build_parser().parse_args([
        "--out", str(tmp_path / "o"), "--spec", str(path), "--policies", "dirichlet",
        "gaussian-softmax", "--total-steps", "40", "--seed", "3",
        "--grid", "sac.hidden_sizes=[[32, 32], [64, 64]]", "--grid", "sac.lr=1e-4,3e-4",
    ])  # fmt: skip
    spec = sweep.spec_from_args(args)
    assert spec.grid == {
        "sac.policy": ["dirichlet", "gaussian-softmax"],
        "sac.hidden_sizes": [[32, 32], [64, 64]],
        "sac.lr": [1e-4, 3e-4],
    }
    assert spec.fixed == {"total_steps": 40, "seed": 3}  # the flag moved seed out of the grid
    bad = tmp_path / "bad.yaml"
    bad.write_text("grid: [unclosed\n")
    pytest.importorskip("yaml")
    with pytest.raises(SweepError, match="not valid YAML"):
        load_spec_file(bad)
    with pytest.raises(SweepError, match="not found"):
        load_spec_file(tmp_path / "missing.json")


def test_cli_reports_unknown_parameters_and_dry_runs(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        sweep.main(["--out", str(tmp_path / "o"), "--grid", "n_uav=2,4", "--dry-run"])
    assert exc.value.code == 2
    assert "unknown setting 'n_uav'" in capsys.readouterr().err
    assert sweep.main(["--out", str(tmp_path / "o"), "--seeds", "0", "1", "--policies",
                       "dirichlet", "logistic-normal", *TINY_ARGS, "--dry-run"]) == 0  # fmt: skip
    assert "4 trials" in capsys.readouterr().out
    assert not (tmp_path / "o").exists()  # a dry run writes nothing


# -- Ray is optional ------------------------------------------------------------------------------
def test_missing_ray_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    with pytest.raises(sweep.RayNotInstalled, match=r'pip install -e "\.\[ray\]"'):
        sweep.import_ray()
    with pytest.raises(SystemExit):
        sweep.main(["--out", str(tmp_path / "o"), "--seeds", "0", *TINY_ARGS])
    assert 'pip install -e ".[ray]"' in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_nothing_else_imports_ray():
    """Importing every module of the packages (sweep.py included) loads no Ray; only sweep.py
    mentions it in an import."""
    code = (
        "import importlib, pkgutil, sys\n"
        "for pkg in ('uav_fleet_env', 'allocator', 'baselines'):\n"
        "    mod = importlib.import_module(pkg)\n"
        "    for info in pkgutil.walk_packages(mod.__path__, pkg + '.'):\n"
        "        importlib.import_module(info.name)\n"
        "print(sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                          timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "[]"
    importers = []
    for path in [*REPO.glob("uav_fleet_env/**/*.py"), *REPO.glob("allocator/**/*.py"),
                 *REPO.glob("baselines/**/*.py")]:  # fmt: skip
        for line in path.read_text().splitlines():
            s = line.strip()
            if s.startswith(("import ray", "from ray ", "from ray.")):
                importers.append(path.relative_to(REPO).as_posix())
    assert set(importers) == {"allocator/sweep.py"}


# -- sweep directories ----------------------------------------------------------------------------
def test_sweep_directory_marker_and_version_checks(tmp_path):
    spec = SweepSpec.from_dict({"grid": {"seed": [0, 1]}, "fixed": TINY})
    out = tmp_path / "sw"
    with pytest.raises(SweepError, match="no sweep to continue"):
        prepare_directory(out, None, "2.61.0", "cmd")
    assert prepare_directory(out, spec, "2.61.0", "cmd").to_dict() == spec.to_dict()
    meta = json.loads((out / MARKER).read_text())
    assert meta["format"] == SWEEP_FORMAT and meta["ray_version"] == "2.61.0"
    # Continuing: the same spec, or none (the saved one); a patch release of Ray is fine.
    assert prepare_directory(out, spec, "2.61.3", "cmd").to_dict() == spec.to_dict()
    assert prepare_directory(out, None, "2.61.0", "cmd").to_dict() == spec.to_dict()
    other = SweepSpec.from_dict({"grid": {"seed": [0, 1, 2]}, "fixed": TINY})
    with pytest.raises(SweepError, match=r"different search space.*grid"):
        prepare_directory(out, other, "2.61.0", "cmd")
    with pytest.raises(SweepError, match=r"Ray 2\.61\.0, this is Ray 2\.62\.0"):
        prepare_directory(out, None, "2.62.0", "cmd")
    (out / MARKER).write_text(json.dumps({**meta, "format": "uav-fleet-rl/sweep/0"}))
    with pytest.raises(SweepError, match="format 'uav-fleet-rl/sweep/0'"):
        prepare_directory(out, spec, "2.61.0", "cmd")
    (out / MARKER).write_text("{not json")
    with pytest.raises(SweepError, match="corrupt"):
        prepare_directory(out, spec, "2.61.0", "cmd")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match="not a sweep directory"):
        prepare_directory(foreign, spec, "2.61.0", "cmd")


# -- the periodic driver: exactly an uninterrupted run --------------------------------------------
@pytest.mark.parametrize("total", [40, 50])
def test_training_in_periods_equals_train(tmp_path, total):
    config = tiny_config(total_steps=total)
    whole = train(config, tmp_path / "whole")
    run = RunDirectory.create(tmp_path / "periods", config.to_dict(), command="test")
    trainer = Trainer(config, run)
    trainer.start()
    seen = []
    sweep.train_in_periods(trainer, lambda e: seen.append((e["step"], trainer.progress.step)))
    assert seen == [(s, s) for s in ([20, 40] if total == 40 else [20, 40, 50])]
    assert trainer.cfg.total_steps == total
    assert_same_run(whole, run.path)
    assert sweep.last_eval(run.path) == sweep.last_eval(whole)


def test_interrupted_periods_resume_exactly(tmp_path):
    """A trial stopped after its first period and restored from last.pt (what a retried trial
    does) ends as the uninterrupted run."""
    config = tiny_config(total_steps=60)
    whole = train(config, tmp_path / "whole")
    run = RunDirectory.create(tmp_path / "part", config.to_dict(), command="test")
    trainer = Trainer(config, run)
    trainer.start()

    class Killed(Exception):
        pass

    def die(evaluation):
        raise Killed

    with pytest.raises(Killed):
        sweep.train_in_periods(trainer, die)
    assert trainer.progress.step == 20 and trainer.cfg.total_steps == 60
    again = Trainer(config, RunDirectory.open(run.path))
    again.load_checkpoint()
    steps = []
    sweep.train_in_periods(again, lambda e: steps.append(e["step"]))
    assert steps == [40, 60]
    assert_same_run(whole, run.path)


# -- aggregation without Ray ----------------------------------------------------------------------
def fake_run(
    path: Path,
    seed: int,
    policy: str,
    finals: list[float],
    total: int = 40,
    lr: float = 1e-4,
    proportional: float = 25.0,
    episodes: bool = True,
) -> Path:
    """A run directory with config.json, eval.csv (steps 20, 40, ...) and episodes.csv."""
    path.mkdir(parents=True)
    config = TrainConfig(n_uavs=2, seed=seed, total_steps=total, eval_every=20,
                         sac=SACConfig(policy=policy, lr=lr)).resolved().to_dict()  # fmt: skip
    meta = {"format": RUN_FORMAT, "config": config, "command": "fake"}
    (path / "config.json").write_text(json.dumps(meta))
    with (path / "eval.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", *agg.EVAL_KEYS])
        for i, m in enumerate(finals):
            w.writerow([20 * (i + 1), m, proportional, m - proportional, m - proportional - 1,
                        m - proportional + 1])  # fmt: skip
    if episodes:
        with (path / "episodes.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["step", "episode", "return", "missions"])
            for k in range(12):
                w.writerow([2 + 3 * k, k + 1, 0.0, 10 + seed + k])
    return path


def test_aggregate_groups_seeds_with_t_intervals(tmp_path):
    root = tmp_path / "runs"
    fake_run(root / "a0", 0, "dirichlet", [20.0, 30.0])
    fake_run(root / "a1", 1, "dirichlet", [21.0, 26.0])
    fake_run(root / "a2", 2, "dirichlet", [22.0, 31.0])
    fake_run(root / "b0", 0, "gaussian-softmax", [19.0, 24.0])
    fake_run(root / "b1", 1, "gaussian-softmax", [18.0, 27.0], episodes=False)
    fake_run(root / "short", 3, "dirichlet", [40.0], total=40)  # stopped at step 20 of 40
    runs = [agg.load_run(p) for p in sorted(root.iterdir())]
    doc = agg.summarize(runs)
    assert doc["varying"] == []
    assert [(g["policy"], g["seeds"]) for g in doc["groups"]] == [
        ("dirichlet", [0, 1, 2]), ("gaussian-softmax", [0, 1])]  # fmt: skip
    want = mean_ci([30.0, 26.0, 31.0])
    got = doc["groups"][0]["allocator_missions"]
    assert got["mean"] == pytest.approx(29.0) and got["ci95"] == pytest.approx(list(want.ci95))
    diff = doc["groups"][0]["diff_vs_proportional"]
    assert diff["mean"] == pytest.approx(4.0) and diff["ci95"] == pytest.approx(
        [v - 25.0 for v in want.ci95])  # fmt: skip
    assert doc["groups"][0]["proportional_missions"]["ci95"] == pytest.approx([25.0, 25.0])
    assert [r["path"] for r in doc["incomplete"]] == [str(root / "short")]
    table = agg.markdown_table(doc)
    assert "| 2 | dirichlet | 3 | 40 | 29.0 ± " in table
    assert f"{4.0:+.2f} [{want.ci95[0] - 25:+.2f}, {want.ci95[1] - 25:+.2f}]" in table


def test_aggregate_splits_groups_by_varied_settings(tmp_path):
    fake_run(tmp_path / "a", 0, "dirichlet", [20.0, 30.0], lr=1e-4)
    fake_run(tmp_path / "b", 1, "dirichlet", [21.0, 31.0], lr=1e-4)
    fake_run(tmp_path / "c", 0, "dirichlet", [10.0, 12.0], lr=1e-3)
    doc = agg.summarize([agg.load_run(tmp_path / n) for n in "abc"])
    assert doc["varying"] == ["sac.lr"]
    assert sorted((g["settings"]["sac.lr"], len(g["seeds"])) for g in doc["groups"]) == [
        (1e-4, 2), (1e-3, 1)]  # fmt: skip
    single = next(g for g in doc["groups"] if g["settings"]["sac.lr"] == 1e-3)
    assert single["allocator_missions"]["ci95"] is None  # one seed: no interval, not a fake one
    assert "| 2 | dirichlet | 0.001 | 1 | 40 | 12.0 |" in agg.markdown_table(doc)


def test_aggregate_reads_a_sweeps_newest_checkpoints(tmp_path, capsys):
    """Layout <sweep>/<trial>/checkpoint_NNNNNN/run: the newest checkpoint is the final run."""
    sw = tmp_path / "sw"
    for seed in (0, 1):
        trial = sw / f"n2-dirichlet-s{seed}-abc_0000{seed}"
        fake_run(trial / "checkpoint_000000" / "run", seed, "dirichlet", [20.0])
        fake_run(trial / "checkpoint_000001" / "run", seed, "dirichlet", [20.0, 30.0 + seed])
        (trial / "result.json").write_text("")
    (sw / "tuner.pkl").write_text("")
    (sw / "results").mkdir()
    found = agg.find_runs([sw])
    assert sorted(p.parent.name for p in found) == ["checkpoint_000001"] * 2
    out = tmp_path / "res"
    assert agg.main([str(sw), "--out", str(out)]) == 0
    doc = json.loads((out / "results.json").read_text())
    assert doc["format"] == agg.RESULTS_FORMAT and doc["groups"][0]["seeds"] == [0, 1]
    assert doc["groups"][0]["allocator_missions"]["mean"] == pytest.approx(30.5)
    assert "| 2 | dirichlet | 2 | 40 | 30.5 ± " in (out / "results.md").read_text()
    for name in ("training-n2.png", "eval-n2.png"):
        assert (out / name).stat().st_size > 1000, name
    with pytest.raises(SystemExit):  # never overwrites silently
        agg.main([str(sw), "--out", str(out)])
    assert "--overwrite" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit):
        agg.main([str(empty), "--out", str(tmp_path / "r2")])
    assert "holds no run directory" in capsys.readouterr().err


def test_training_band_is_the_interval_over_seeds(tmp_path):
    runs = [agg.load_run(fake_run(tmp_path / f"r{s}", s, "dirichlet", [20.0, 30.0]))
            for s in range(3)]  # fmt: skip
    steps, values = agg.training_curves(runs)
    assert values.shape == (3, agg.CURVE_POINTS) and steps[0] == 2 and steps[-1] == 35
    mean, _, hi = agg._band(values)
    # Seeds s have missions 10 + s + k: the rolling means differ by exactly 1 per seed.
    np.testing.assert_allclose(values[1] - values[0], 1.0)
    np.testing.assert_allclose(hi - mean, mean_ci([0.0, 1.0, 2.0]).half_width)


# -- real sweeps on a local Ray instance ----------------------------------------------------------
# One Ray instance for all of them: with pytest-xdist, `--dist loadgroup` keeps them on one worker.
ray_group = pytest.mark.xdist_group("ray")


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray", reason='needs the ray extra: pip install -e ".[ray]"')
    # address="local": our own instance, never a cluster that `ray start` left on this machine
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def fail_once(marks: Path, kill: bool = False) -> Callable[[str, int], None]:
    """The fault drill, as ``run_sweep``'s ``before_report`` hook: every trial fails once, at the
    end of the period after its first checkpoint, before reporting it. It raises, or (``kill``)
    its worker process kills itself with SIGKILL. A marker file per trial in ``marks`` (holding
    the step of the checkpoint it must resume from) makes it once, across the worker processes.

    A closure that imports what it uses: Ray pickles it by value (its workers cannot import this
    test module)."""
    marks_dir = str(marks)

    def before_report(trial_id: str, checkpoint_step: int) -> None:
        import os
        import signal
        from pathlib import Path

        marker = Path(marks_dir) / f"{trial_id}.failed"
        if marker.exists():
            return
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(f"{checkpoint_step}\n")
        if kill:
            os.kill(os.getpid(), signal.SIGKILL)
        raise RuntimeError(
            f"fault drill: injected failure of trial {trial_id}, to resume from the checkpoint "
            f"of step {checkpoint_step}"
        )

    return before_report


def trial_dirs(out: Path) -> list[Path]:
    return sorted(p for p in out.iterdir() if p.is_dir() and (p / "params.json").is_file())


def reported(trial: Path, key: str = "step") -> list:
    """``key`` of every result the trial reported (all its attempts), from Tune's result.json."""
    return [json.loads(line)[key] for line in (trial / "result.json").read_text().splitlines()]


def reported_steps(trial: Path) -> list[int]:
    return reported(trial, "step")


@pytest.fixture(scope="module")
def finished_sweep(ray_local, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweeps") / "main"
    spec = SweepSpec.from_dict(
        {"grid": {"seed": [0, 1], "sac.policy": ["dirichlet", "gaussian-softmax"]}, "fixed": TINY}
    )
    outcome = sweep.run_sweep(out, spec, command="test", verbose=0)
    return out, outcome


@ray_group
def test_sweep_completes_and_aggregates(finished_sweep, tmp_path):
    out, outcome = finished_sweep
    assert outcome.finished == 4 and outcome.errored == []
    trials = trial_dirs(out)
    assert len(trials) == 4
    for trial in trials:
        assert reported_steps(trial) == [20, 40]
        assert reported(trial, "complete") == [False, True]
        assert set(reported(trial, "trial_id")) == {trial.name.rsplit("-", 1)[1]}
    doc = json.loads((out / "results" / "results.json").read_text())
    assert [(g["n_uavs"], g["policy"], g["seeds"]) for g in doc["groups"]] == [
        (2, "dirichlet", [0, 1]), (2, "gaussian-softmax", [0, 1])]  # fmt: skip
    assert doc["incomplete"] == []
    assert (out / "results" / "eval-n2.png").is_file()
    # A trial's run directory is exactly what `allocator.train` makes for its config.
    run = next(p for p in agg.find_runs([out]) if "n2-gaussian-softmax-s1" in str(p))
    plain = train(tiny_config(seed=1, **{"sac.policy": "gaussian-softmax"}), tmp_path / "plain")
    assert_same_run(plain, run)


@ray_group
def test_restarted_finished_sweep_trains_nothing(finished_sweep):
    out, _ = finished_sweep
    before = {t.name: (t / "result.json").read_text() for t in trial_dirs(out)}
    outcome = sweep.run_sweep(out, None, aggregate=False, verbose=0)
    assert outcome.finished == 4
    assert {t.name: (t / "result.json").read_text() for t in trial_dirs(out)} == before


@ray_group
def test_killed_trial_resumes_from_its_checkpoint(ray_local, tmp_path):
    """Its worker process is SIGKILLed during the period after the step-20 checkpoint."""
    marks = tmp_path / "marks"
    spec = SweepSpec.from_dict(
        {"grid": {"seed": [0]}, "fixed": {**TINY, "total_steps": 60}, "max_failures": 1}
    )
    drill = fail_once(marks, kill=True)
    outcome = sweep.run_sweep(
        tmp_path / "sw", spec, aggregate=False, verbose=0, before_report=drill
    )
    assert outcome.finished == 1 and outcome.errored == []
    assert [m.read_text().strip() for m in marks.iterdir()] == ["20"]  # it was killed
    (trial,) = trial_dirs(tmp_path / "sw")
    # not [20, 20, 40, 60]: resumed from step 20 (a resume from scratch reports 20 again).
    # Under load Tune's driver may not have logged the killed worker's step-20 result before
    # the kill: [40, 60].
    steps = reported_steps(trial)
    assert steps in ([20, 40, 60], [40, 60]), steps
    plain = train(tiny_config(total_steps=60), tmp_path / "plain")
    assert_same_run(plain, agg.find_runs([tmp_path / "sw"])[0])


@ray_group
def test_restarted_sweep_keeps_finished_trials_and_resumes_the_rest(ray_local, tmp_path):
    """The trial of 20 steps finishes; the one of 60 fails after step 20 with no retries left.
    The same command again (CLI, joining the running instance by address) finishes the failed
    trial from its checkpoint and leaves the finished one alone."""
    out = tmp_path / "sw"
    tiny = [a for a in TINY_ARGS if a not in ("--total-steps", "40")]
    # A 20-step trial that learns (the actor starts after the warm-up and burn-in)
    tiny += ["--warmup-steps", "16", "--actor-delay", "2"]
    args = ["--out", str(out), "--seeds", "0", "--grid", "total_steps=20,60", *tiny,
            "--max-failures", "0"]  # fmt: skip
    spec = sweep.spec_from_args(sweep.build_parser().parse_args(args))
    drill = fail_once(tmp_path / "marks")
    outcome = sweep.run_sweep(out, spec, aggregate=False, verbose=0, command="first",
                              before_report=drill)  # fmt: skip
    assert outcome.finished == 1 and len(outcome.errored) == 1
    short, long = sorted(trial_dirs(out), key=lambda t: len(reported_steps(t)))
    assert reported_steps(short) == [20] and reported_steps(long) == [20]
    short_result = (short / "result.json").read_text()

    address = ray_local.get_runtime_context().gcs_address
    done = subprocess.run(
        [sys.executable, "-m", "allocator.sweep", *args, "--address", address],
        capture_output=True, text=True, cwd=tmp_path, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "continuing the sweep" in done.stdout
    assert (short / "result.json").read_text() == short_result
    assert reported_steps(long) == [20, 40, 60]
    doc = json.loads((out / "results" / "results.json").read_text())
    assert sorted(g["settings"]["total_steps"] for g in doc["groups"]) == [20, 60]
    # Continuing with another search space is refused, and so is a different version's marker.
    other = [a if a != "total_steps=20,60" else "total_steps=20,80" for a in args]
    with pytest.raises(SystemExit):
        sweep.main([*other, "--address", address])
    meta = json.loads((out / MARKER).read_text())
    (out / MARKER).write_text(json.dumps({**meta, "format": "uav-fleet-rl/sweep/0"}))
    with pytest.raises(SweepError, match="format"):
        sweep.run_sweep(out, None, verbose=0)
