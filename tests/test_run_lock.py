"""RunDirectory.lock (allocator.run_directory): one process per run directory, never stale."""

from __future__ import annotations

import multiprocessing
import os
import signal
from pathlib import Path

import pytest
from test_train import TINY

from allocator import train as train_mod
from allocator.run_directory import RunDirectory

# fork: the contenders start in milliseconds and only touch files (no torch in the children)
fork = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="needs the fork start method"
)
TIMEOUT = 60.0


def contend(path: str, start, tried, results) -> None:
    """Take the lock when every contender is ready; hold it until every one has tried."""
    start.wait(TIMEOUT)
    try:
        with RunDirectory(Path(path), {}).lock():
            tried.wait(TIMEOUT)
            results.put(("in", os.getpid(), ""))
    except RuntimeError as err:
        tried.wait(TIMEOUT)
        results.put(("refused", os.getpid(), str(err)))


@fork
@pytest.mark.parametrize("contenders", [2, 3])
def test_exactly_one_of_processes_started_together_gets_the_lock(tmp_path, contenders):
    ctx = multiprocessing.get_context("fork")
    for attempt in range(6):
        path = tmp_path / f"run{attempt}"
        path.mkdir()
        start, tried = ctx.Barrier(contenders), ctx.Barrier(contenders)
        results = ctx.Queue()
        procs = [
            ctx.Process(target=contend, args=(str(path), start, tried, results))
            for _ in range(contenders)
        ]
        for p in procs:
            p.start()
        outcomes = [results.get(timeout=TIMEOUT) for _ in procs]
        for p in procs:
            p.join(TIMEOUT)
            assert p.exitcode == 0
        winners = [o for o in outcomes if o[0] == "in"]
        assert len(winners) == 1, f"attempt {attempt}: {outcomes}"
        for kind, _, message in outcomes:
            if kind == "refused":
                assert f"run directory {path} is in use by" in message, message
        assert not (path / ".lock").exists()  # released and removed


def hold(path: str, holding) -> None:
    with RunDirectory(Path(path), {}).lock():
        holding.set()
        signal.pause()


@fork
def test_the_lock_of_a_killed_process_is_free_and_a_live_one_is_named(tmp_path):
    ctx = multiprocessing.get_context("fork")
    holding = ctx.Event()
    holder = ctx.Process(target=hold, args=(str(tmp_path), holding))
    holder.start()
    try:
        assert holding.wait(TIMEOUT)
        with (
            pytest.raises(RuntimeError, match=f"in use by process {holder.pid}"),
            RunDirectory(tmp_path, {}).lock(),
        ):
            pass
    finally:
        os.kill(holder.pid, signal.SIGKILL)  # dies holding it: no cleanup code runs
        holder.join(TIMEOUT)
    assert (tmp_path / ".lock").exists()
    with RunDirectory(tmp_path, {}).lock():  # the kernel released it with the process
        assert (tmp_path / ".lock").read_text().strip() == str(os.getpid())


def test_a_lock_in_this_process_refuses_a_second_one(tmp_path):
    """Two trainers of one process into one directory are as wrong as two processes."""
    run = RunDirectory(tmp_path, {})
    second = RunDirectory(tmp_path, {})
    with run.lock(), pytest.raises(RuntimeError, match="is in use"), second.lock():
        pass
    with run.lock():  # released on exit
        pass


@fork
def test_resume_of_a_directory_in_use_is_a_clear_cli_error(tmp_path, capsys):
    out = tmp_path / "run"
    train_mod.main([*TINY, "--total-steps", "40", "--out", str(out)])
    capsys.readouterr()
    ctx = multiprocessing.get_context("fork")
    holding = ctx.Event()
    holder = ctx.Process(target=hold, args=(str(out), holding))
    holder.start()
    try:
        assert holding.wait(TIMEOUT)
        with pytest.raises(SystemExit) as exit_:
            train_mod.main(["--resume", str(out), "--total-steps", "60"])
    finally:
        os.kill(holder.pid, signal.SIGKILL)
        holder.join(TIMEOUT)
    assert exit_.value.code == 2
    assert f"run directory {out} is in use by process {holder.pid}" in capsys.readouterr().err
