"""Bad input to the evaluation and aggregation command lines, and malformed checkpoints: each is
refused with a message naming it, before any work, and never reported as a result."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
from pathlib import Path

import pytest
import torch

import baselines.evaluate as baselines_cli
from allocator import aggregate as agg
from allocator import evaluate as allocator_cli
from allocator import networks
from allocator.checkpoint import load_policy
from allocator.checkpoint_file import TRAIN_FORMAT
from allocator.run_directory import RUN_FORMAT
from allocator.sac import SACAgent, SACConfig
from allocator.train import TrainConfig

PRETRAINED = Path(__file__).resolve().parents[1] / "allocator" / "pretrained"
N4 = PRETRAINED / "uav_fleet_v0-n4.pt"
N4_DIRECT = PRETRAINED / "uav_fleet_v0-n4-direct.pt"
not_root = pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes into read-only dirs"
)


@pytest.fixture
def no_work(monkeypatch):
    """Every refusal here must come before the evaluation starts."""

    def work(*args, **kwargs):
        raise AssertionError("the evaluation started")

    monkeypatch.setattr(allocator_cli, "evaluate", work)
    monkeypatch.setattr(baselines_cli, "evaluate", work)


def refused(main, argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        main([str(a) for a in argv])
    assert exit_.value.code == 2
    return capsys.readouterr().err


# -- python -m allocator.evaluate ----------------------------------------------------------------
@pytest.mark.parametrize(
    ("checkpoints", "names", "words"),
    [
        ([N4], ["oracle"], "--names oracle: the name of a baseline"),
        ([N4], ["proportional"], "--names proportional: the name of a baseline"),
        ([N4, N4_DIRECT], ["residual", "equal"], "--names equal: the name of a baseline"),
        ([N4, N4_DIRECT], ["mine", "mine"], "--names must be distinct; repeated: mine"),
    ],
)
def test_evaluate_names_never_hide_a_checkpoint(tmp_path, capsys, no_work, checkpoints, names,
                                                words):  # fmt: skip
    out = tmp_path / "eval.json"
    err = refused(allocator_cli.main, [*checkpoints, "--names", *names, "--out", out], capsys)
    assert words in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--out", "{tmp}"], "--out {tmp} is a directory"),
        (["--out", "{tmp}", "--overwrite"], "--out {tmp} is a directory"),
        (["--out", "{tmp}/file/eval.json"], "{tmp}/file is a file, not a directory"),
        (["--out", "{tmp}/e.json", "--seed", "-1"], "--seed must be >= 0"),
    ],
    ids=["out-dir", "out-dir-overwrite", "out-under-a-file", "negative-seed"],
)
def test_evaluate_output_and_seed_are_checked_before_the_work(tmp_path, capsys, no_work, argv,
                                                              words):  # fmt: skip
    (tmp_path / "file").write_text("")
    argv = [a.format(tmp=tmp_path) for a in argv]
    err = refused(allocator_cli.main, [N4, "--episodes", "2", *argv], capsys)
    assert words.format(tmp=tmp_path) in err


@not_root
def test_evaluate_refuses_a_read_only_out_before_the_work(tmp_path, capsys, no_work):
    tmp_path.chmod(0o500)
    try:
        err = refused(allocator_cli.main, [N4, "--out", tmp_path / "e.json"], capsys)
    finally:
        tmp_path.chmod(0o700)
    assert f"--out {tmp_path / 'e.json'} cannot be written" in err


# -- python -m baselines.evaluate ----------------------------------------------------------------
def baselines_argv(out: Path, *extra) -> list:
    return ["--n-uavs-list", "2", "--max-distances", "200", "--episodes", "2", "--policies",
            "equal", "--no-progress", "--out", out, *extra]  # fmt: skip


@pytest.mark.parametrize(
    ("out", "extra", "words"),
    [
        ("{tmp}", ["--overwrite"], "--out {tmp} is a directory"),
        ("{tmp}/file/r.json", [], "{tmp}/file is a file, not a directory"),
        ("{tmp}/r.json", ["--plots", "{tmp}/file"], "--plots {tmp}/file is a file, not a dir"),
        ("{tmp}/r.json", ["--plots", "{tmp}/file/figs"], "{tmp}/file is a file, not a dir"),
        ("{tmp}/r.json", ["--seed", "-1"], "-1 must be >= 0"),
    ],
    ids=["out-dir-overwrite", "out-under-a-file", "plots-a-file", "plots-under-a-file", "seed"],
)
def test_baselines_outputs_and_seed_are_checked_before_the_work(tmp_path, capsys, no_work, out,
                                                                extra, words):  # fmt: skip
    (tmp_path / "file").write_text("")
    argv = baselines_argv(out.format(tmp=tmp_path), *(a.format(tmp=tmp_path) for a in extra))
    assert words.format(tmp=tmp_path) in refused(baselines_cli.main, argv, capsys)
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (
            ["--env", "uav_fleet_v1", "--n-uavs-list", str(10**8), "--policies", "equal+rtf"],
            "n_uavs=100000000 with 10 components per UAV",
        ),
        (["--n-uavs-list", "4", "--episodes", str(10**11)], "episodes=100000000000 with 1 polic"),
    ],
    ids=["v1-fleet-beyond-memory", "episodes-beyond-memory"],
)
def test_baselines_limits_are_usage_errors_not_tracebacks(tmp_path, capsys, extra, words):
    argv = [*baselines_argv(tmp_path / "r.json")[4:], *extra]  # without --n-uavs-list 2
    err = refused(baselines_cli.main, argv, capsys)
    assert "error:" in err and words in err, err
    assert not (tmp_path / "r.json").exists()


@not_root
def test_baselines_refuse_read_only_plots_before_the_work(tmp_path, capsys, no_work):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        err = refused(baselines_cli.main, baselines_argv(tmp_path / "r.json", "--plots",
                                                         locked / "figs"), capsys)  # fmt: skip
    finally:
        locked.chmod(0o700)
    assert f"--plots {locked / 'figs'} cannot be written" in err


# -- the committed results of a clone ------------------------------------------------------------
RESULTS = Path(__file__).resolve().parents[1] / "results"


@pytest.mark.parametrize(
    ("main", "argv", "name"),
    [
        (baselines_cli.main, ["--no-progress"], "baselines.json"),
        (allocator_cli.main, [N4], "allocator-n4.json"),
    ],
    ids=["baselines", "allocator"],
)
def test_the_readme_command_on_a_clone_says_where_to_write_instead(capsys, no_work, monkeypatch,
                                                                   main, argv, name):  # fmt: skip
    """The README's command writes a committed result: refused (never silently replaced), with
    the way to write one's own."""
    monkeypatch.chdir(RESULTS.parent)
    committed = RESULTS / name
    before = committed.read_bytes()
    err = refused(main, [*argv, "--out", f"results/{name}"], capsys)
    assert f"--out results/{name} exists and is a result committed with the repository" in err
    assert f"e.g. --out runs/{name}" in err and "--overwrite to regenerate" in err
    assert committed.read_bytes() == before


def test_an_existing_file_elsewhere_only_asks_for_overwrite(tmp_path, capsys, no_work):
    out = tmp_path / "mine.json"
    out.write_text("{}")
    err = refused(baselines_cli.main, baselines_argv(out), capsys)
    assert f"--out {out} exists; pass --overwrite to replace it" in err and "committed" not in err


def test_baselines_print_the_results_table(tmp_path, capsys):
    out = tmp_path / "r.json"
    argv = ["--n-uavs-list", "2", "--max-distances", "200", "--episodes", "3", "--policies",
            "proportional", "wear_aware", "--no-progress", "--out", str(out)]  # fmt: skip
    assert baselines_cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "| fleet | max distance | proportional | wear_aware | wear_aware − proportional |" in (
        printed
    )
    assert "| 2 | 200 |" in printed and f"wrote {out}" in printed


# -- checkpoints -----------------------------------------------------------------------------------
def edited(tmp_path: Path, edit) -> Path:
    state = torch.load(N4, weights_only=True)
    edit(state)
    path = tmp_path / "edited.pt"
    torch.save(state, path)
    return path


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda s: s.pop("features"), "missing 'features'"),
        (lambda s: s.pop("train_config"), "missing 'train_config'"),
        (lambda s: s["agent"].pop("actor"), "missing 'actor' in 'agent'"),
        (lambda s: s["agent"].pop("scaling"), "missing 'scaling' in 'agent'"),
        (lambda s: s.__setitem__("agent", [1, 2]), "'agent' is not a dict"),
        (lambda s: s["features"].__setitem__("kind", "x-ray"), "feature kind 'x-ray'"),
        (lambda s: s["features"].__setitem__("colour", "red"), "colour"),
        (lambda s: s["agent"]["config"].__setitem__("gamma", "high"), "malformed"),
        (lambda s: s["agent"]["actor"].popitem(), "malformed"),
    ],
)
def test_a_malformed_checkpoint_is_named(tmp_path, capsys, edit, words):
    path = edited(tmp_path, edit)
    with pytest.raises(ValueError, match=f"checkpoint {path} is malformed") as err:
        load_policy(path)
    assert words in str(err.value)
    cli_err = refused(allocator_cli.main, [path, "--out", tmp_path / "e.json"], capsys)
    assert f"checkpoint {path} is malformed" in cli_err


def test_a_malformed_run_checkpoint_is_named(tmp_path):
    path = tmp_path / "last.pt"
    torch.save({"format": TRAIN_FORMAT, "config": {"n_uavs": 4}}, path)
    with pytest.raises(ValueError, match="malformed: missing 'agent'"):
        load_policy(path)
    torch.save({"format": TRAIN_FORMAT, "config": {"n_uavs": 4}, "agent": {}}, path)
    with pytest.raises(ValueError, match="missing 'features' in 'config'"):
        load_policy(path)


@pytest.fixture
def no_layers(monkeypatch):
    """Absurd sizes must be refused from the shapes, before a single layer is allocated."""

    def linear(*args, **kwargs):
        raise AssertionError(f"a layer was built: Linear{args}")

    monkeypatch.setattr(networks.nn, "Linear", linear)


def set_hidden(state, sizes):
    state["agent"]["config"]["hidden_sizes"] = sizes


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda s: set_hidden(s, [10**9]), "parameters, more than"),
        (lambda s: set_hidden(s, [50_000, 50_000]), "parameters, more than"),
        (lambda s: s["agent"].__setitem__("obs_dim", 10**12), "obs_dim=1000000000000"),
    ],
)
def test_a_checkpoint_asking_for_absurd_networks_is_refused(tmp_path, no_layers, edit, words):
    path = edited(tmp_path, edit)
    with pytest.raises(ValueError, match=f"checkpoint {path}") as err:
        load_policy(path)
    assert words in str(err.value)


def test_the_network_size_bound(no_layers):
    from allocator.sac import MAX_PARAMETERS, check_network_size

    config = SACConfig(hidden_sizes=(32,), batch_size=8, buffer_size=8)
    with pytest.raises(ValueError, match=re.escape(f"more than the {MAX_PARAMETERS:.0e} allowed")):
        check_network_size(10**12, 4, config)
    with pytest.raises(ValueError, match="parameters"):
        SACAgent(10**12, 4, config)
    with pytest.raises(ValueError, match="obs_dim must be an integer >= 1"):
        check_network_size(0, 4, config)
    check_network_size(10**5, 4, config)  # 3.2e6 + 4 x 3.2e6 + ...: allowed


# -- python -m allocator.aggregate ----------------------------------------------------------------
def fake_run(path: Path, seed: int = 0, total: int = 40) -> Path:
    path.mkdir(parents=True)
    config = TrainConfig(n_uavs=2, seed=seed, total_steps=total).resolved().to_dict()
    (path / "config.json").write_text(json.dumps({"format": RUN_FORMAT, "config": config}))
    with (path / "eval.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", *agg.EVAL_KEYS])
        w.writerows([[20, 20.0 + seed, 25.0, -5.0, -6.0, -4.0],
                     [40, 30.0 + seed, 25.0, 5.0, 4.0, 6.0]])  # fmt: skip
    with (path / "episodes.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "episode", "return", "missions"])
        w.writerows([[3 + 3 * k, k + 1, 0.0, 10 + k] for k in range(6)])
    return path


def test_aggregate_refuses_a_run_counted_twice(tmp_path, capsys):
    a, b = fake_run(tmp_path / "a", 0), fake_run(tmp_path / "b", 1)
    out = tmp_path / "out"
    assert agg.main([str(a), str(b), "--out", str(out)]) == 0  # two seeds: fine
    shutil.rmtree(out)
    link = tmp_path / "link"
    link.symlink_to(a)
    sweep = tmp_path / "sweep"
    trial_run = fake_run(sweep / "trial" / "checkpoint_000001" / "run", 2)
    cases = [
        ([a, b, a], f"the same run directory is given twice, {a} and {a}"),
        ([a, link, b], f"the same run directory is given twice, {a} and {link}"),
        ([a, tmp_path / "b" / ".." / "a"], "the same run directory is given twice"),
        ([sweep, trial_run], f"given twice, {trial_run} (in {sweep}) and {trial_run}:"),
    ]
    for paths, words in cases:
        err = refused(agg.main, [*paths, "--out", out], capsys)
        assert words in err, err
        assert not out.exists()


def test_aggregate_refuses_the_same_seed_trained_twice(tmp_path, capsys):
    a = fake_run(tmp_path / "a", 0)
    shutil.copytree(a, tmp_path / "copy")
    err = refused(agg.main, [a, tmp_path / "copy", "--out", tmp_path / "out"], capsys)
    assert f"{a} and {tmp_path / 'copy'} have the same config, seed included" in err


@pytest.mark.parametrize(
    ("name", "line", "text", "words"),
    [
        ("eval.csv", 3, "40,abc,25,5,4,6", "line 3: allocator_missions_mean is 'abc', not a"),
        ("eval.csv", 3, "40,30.0,25", "line 3: 3 cells, the header has 6"),
        ("eval.csv", 2, "twenty,20,25,-5,-6,-4", "line 2: step is 'twenty', not a number"),
        ("eval.csv", 2, "20.5,20,25,-5,-6,-4", "line 2: step is '20.5', not an integer"),
        ("episodes.csv", 4, "9,3,0.0,many", "line 4: missions is 'many', not a number"),
        ("episodes.csv", 2, "3,1", "line 2: 2 cells, the header has 4"),
    ],
)
def test_aggregate_names_the_file_and_line_of_a_garbage_row(tmp_path, capsys, name, line, text,
                                                            words):  # fmt: skip
    run = fake_run(tmp_path / "run")
    lines = (run / name).read_text().splitlines()
    lines[line - 1] = text
    (run / name).write_text("\n".join(lines) + "\n")
    err = refused(agg.main, [run, "--out", tmp_path / "out"], capsys)
    assert f"{run / name}, {words}" in err, err
    assert not (tmp_path / "out" / "results.json").exists()


def test_every_option_of_the_baselines_command_says_what_it_is_and_its_default():
    parser = baselines_cli.build_parser()
    for action in parser._actions:
        assert action.help, f"{action.option_strings} has no help"
        if action.default not in (None, False, "==SUPPRESS==") and action.dest != "help":
            assert "default" in action.help, f"{action.option_strings}: default not said"


def test_evaluate_takes_a_pretrained_name_where_it_takes_a_path(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # from any directory, as from_pretrained
    out = tmp_path / "e.json"
    assert allocator_cli.main(["uav_fleet_v0-n4", "--episodes", "2", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["config"]["checkpoints"] == {"allocator": "uav_fleet_v0-n4"}  # as given
    assert any(r["policy"] == "allocator" for r in doc["results"])
