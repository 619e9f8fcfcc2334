"""Issue 25, items 4 and 5: a resumed run's logs are checked row by row before it trains, a
directory it cannot write is named, and settings are never silently replaced (a v1 checkpoint
on another scenario; the MARL table's in test_marl_benchmark.py, the calibration's --table in
test_calibrate_v1.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from test_train import LOGS, REPO, assert_same_logs, log_rows, run

from allocator import train as train_mod
from allocator.policy import FleetController
from uav_fleet_env import uav_fleet_v1


# -- item 4: torn CSV rows ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[Path, Path]:
    """(a run stopped at its checkpoint of step 40 of 60, the same run uninterrupted)."""
    root = tmp_path_factory.mktemp("runs")
    return run(root / "part", 40), run(root / "whole", 60)


@pytest.fixture
def part(runs, tmp_path) -> Path:
    return Path(shutil.copytree(runs[0], tmp_path / "part"))


def resume(path: Path) -> None:
    train_mod.main(["--resume", str(path), "--total-steps", "60"])


def lines(path: Path) -> list[str]:
    """The lines of a log as written (their CRLF endings kept)."""
    with path.open(newline="") as f:
        return f.readlines()


def write(path: Path, text: str) -> None:
    with path.open("w", newline="") as f:
        f.write(text)


@pytest.mark.parametrize("cut", ["first character", "half"])
def test_a_row_cut_short_after_the_checkpoint_is_dropped_and_named(runs, part, capsys, cut):
    """A kill (or a full disk) mid-append leaves a last row cut short: of its step "50" only
    the "5" (which a filter on the step keeps: 5 <= 40), or half its cells. Every log's is
    dropped and named; the resumed run then logs exactly what an uninterrupted run does."""
    whole = runs[1]
    for name in LOGS:
        mine = lines(part / name)
        following = lines(whole / name)[len(mine)].rstrip("\r\n")  # the row the kill cut
        torn = following[:1] if cut == "first character" else following[: len(following) // 2]
        with (part / name).open("a", newline="") as f:
            f.write(torn)
    capsys.readouterr()
    resume(part)
    out = capsys.readouterr().out
    for name in LOGS:
        said = [ln for ln in out.splitlines() if str(part / name) in ln]
        assert said and "dropped" in said[0] and "cut short" in said[0], out[-2000:]
    assert_same_logs(whole, part)


def test_a_last_row_cut_short_before_the_checkpoint_is_dropped_and_named(runs, part, capsys):
    """The checkpoint's own evaluation row (step 40), cut in half: dropped and named, the rest
    kept and continued as the uninterrupted run (the resumed run does not log step 40 again)."""
    whole = runs[1]
    rows = lines(part / "eval.csv")
    assert rows[-1].startswith("40,")
    write(part / "eval.csv", "".join(rows[:-1]) + rows[-1][: len(rows[-1]) // 2])
    capsys.readouterr()
    resume(part)
    out = capsys.readouterr().out
    assert f"{part / 'eval.csv'}, line {len(rows)}" in out and "dropped" in out, out[-2000:]
    expected = [r for r in log_rows(whole, "eval.csv") if r[0] != "40"]
    assert log_rows(part, "eval.csv") == expected
    for name in ("metrics.csv", "episodes.csv"):
        assert log_rows(part, name) == log_rows(whole, name), name


def corrupt_a_number(row: str) -> str:
    cells = row.split(",")
    cells[2] = "x"
    return ",".join(cells)


def drop_a_cell(row: str) -> str:
    return row.rsplit(",", 1)[0] + "\r\n"


def cut_in_half(row: str) -> str:
    return row[: len(row) // 2] + "\r\n"


@pytest.mark.parametrize(
    ("name", "line", "damage", "words"),
    [("metrics.csv", 3, corrupt_a_number, "is 'x', not a number"),
     ("episodes.csv", 2, drop_a_cell, "3 cells, the header has 4"),
     ("eval.csv", 2, cut_in_half, "cells, the header has 6")],
)  # fmt: skip
def test_a_damaged_row_before_the_last_refuses_the_resume(part, capsys, name, line, damage, words):
    """Only the last row can be cut by a crash mid-append: a damaged row before it is refused
    by file and line before any training, and nothing of the run is changed."""
    rows = lines(part / name)
    assert line < len(rows)  # not the last row
    rows[line - 1] = damage(rows[line - 1])
    write(part / name, "".join(rows))
    before = {p.name: p.read_bytes() for p in part.iterdir()}
    with pytest.raises(SystemExit) as exit_:
        resume(part)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert f"{part / name}, line {line}: " in err and words in err, err
    assert {p.name: p.read_bytes() for p in part.iterdir()} == before


def test_resume_into_a_directory_it_cannot_write_says_permission_denied(part, capsys, monkeypatch):
    """Root writes anywhere, so the directory's refusal is simulated where it happens: creating
    the run's .lock raises PermissionError (the error a read-only directory gives a user)."""
    real_open = os.open

    def read_only_directory(path, flags, *args, **kwargs):
        if Path(path) == part / ".lock" and flags & os.O_CREAT:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", read_only_directory)
    before = {p.name: p.read_bytes() for p in part.iterdir()}
    with pytest.raises(SystemExit) as exit_:
        resume(part)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "permission denied" in err and str(part) in err and "No such file" not in err, err
    assert {p.name: p.read_bytes() for p in part.iterdir()} == before


def without_root_privileges() -> list[str] | None:
    """The command prefix that runs a command unable to write where its user may not: none for
    a user, ``setpriv`` without the capabilities that let root write anywhere for root (None
    where that is not available)."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return []
    prefix = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search,-fowner"]
    if shutil.which("setpriv") is None or subprocess.run([*prefix, "true"]).returncode != 0:
        return None
    return prefix


@pytest.mark.parametrize("stale_lock", [False, True], ids=["no-lock", "killed-holders-lock"])
def test_resume_into_a_read_only_directory_says_permission_denied(part, stale_lock):
    """A real read-only directory, also with the .lock a killed run leaves behind: a file this
    user may open, in a directory where it can create nothing (last.pt could not be saved, at
    the end of the training)."""
    prefix = without_root_privileges()
    if prefix is None:
        pytest.skip("root without setpriv writes anywhere")
    if stale_lock:
        (part / ".lock").write_text("12345\n")
    cmd = [*prefix, sys.executable, "-m", "allocator.train", "--resume", str(part),
           "--total-steps", "60"]  # fmt: skip
    part.chmod(0o500)
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO,
                              env={**os.environ, "OMP_NUM_THREADS": "1"})  # fmt: skip
    finally:
        part.chmod(0o700)
    assert done.returncode == 2, done.stderr[-2000:]
    assert f"cannot lock run directory {part}: permission denied" in done.stderr, done.stderr
    assert "train: step" not in done.stdout  # refused before any training


# -- item 5: settings silently replaced ---------------------------------------------------------
V1 = "uav_fleet_v1-set"


def controller(**settings) -> tuple[FleetController, object]:
    env = uav_fleet_v1.parallel_env(n_uavs=4, **settings)
    return FleetController.from_pretrained(V1, env), env


@pytest.mark.parametrize(
    ("settings", "named"),
    [({"max_cycles": 100}, ["max_cycles: checkpoint 300, env 100"]),
     ({"hangar_slots": 2}, ["hangar_slots: checkpoint 1, env 2"]),
     ({"hangar_slots": None}, ["hangar_slots: checkpoint 1, env None"]),
     ({"maintenance_time": None}, ["maintenance_time: checkpoint 3, env None"]),
     ({"scenario": "repair"}, ["hangar_slots: checkpoint 1, env None",
                               "maintenance_time: checkpoint 3, env None"]),
     ({"scenario": "attrition"}, ["max_cycles: checkpoint 300, env 1000",
                                  "hangar_slots: checkpoint 1, env None",
                                  "maintenance_time: checkpoint 3, env None"])],
)  # fmt: skip
def test_a_v1_checkpoint_refuses_settings_its_rows_read_otherwise(settings, named):
    """The maintenance head reads the fraction of the horizon left, the hangar's free fraction
    and whether preventive maintenance exists: on other values it sees other things."""
    with pytest.raises(ValueError) as err:
        controller(**settings)
    text = str(err.value)
    assert "scenario 'maintenance'" in text and all(n in text for n in named), text
    path = Path(__file__).resolve().parents[1] / "allocator" / "pretrained" / f"{V1}.pt"
    with pytest.raises(ValueError, match=named[0]):  # a checkpoint file: the same check
        FleetController(path, uav_fleet_v1.parallel_env(n_uavs=4, **settings))


@pytest.mark.parametrize(
    ("settings", "named"),
    [({"repair_cost": 100.0}, ["repair_cost: checkpoint 2000.0, env 100.0"]),
     ({"maintenance_cost": 50.0, "repair_time": 20},
      ["maintenance_cost: checkpoint 300.0, env 50.0", "repair_time: checkpoint 10, env 20"]),
     ({"maintenance_time": 2}, ["maintenance_time: checkpoint 3, env 2"]),
     ({"uav_range": float("inf")}, ["uav_range: checkpoint 80.0, env inf"])],
)  # fmt: skip
def test_a_v1_checkpoint_warns_of_settings_its_rows_do_not_read(settings, named):
    """Costs, times and the range reach the policy only through what happens: it flies, and
    the warning says what differs from its training."""
    with pytest.warns(UserWarning) as caught:
        made, env = controller(**settings)
    text = " ".join(str(w.message) for w in caught)
    assert "scenario 'maintenance'" in text and all(n in text for n in named), text
    env.reset(seed=0)
    assert set(made(env)) == set(env.agents)


def test_a_v1_checkpoint_on_its_own_scenario_says_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        controller()
        controller(scenario="maintenance", max_cycles=300, uav_range=80.0)
