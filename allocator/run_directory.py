"""A training run's directory: its config, CSV logs, lock, evaluations and end-of-run report.

Nothing produced is ever overwritten silently: a non-empty directory is never reused, a run is
resumed only from its own ``last.pt`` (``allocator.train``), and one process at a time trains
into it (an ``flock``). A resume checks every CSV log row by row before it trains
(:func:`read_log`): a last row cut short (a kill or a full disk mid-append) is dropped and said,
a damaged row before it refuses the resume, naming the file and line.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import json
import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

import uav_fleet_env
from baselines.results_io import write_file

RUN_FORMAT = "uav-fleet-rl/run/7"
"""``config.json``'s format: the resolved ``TrainConfig`` as a nested dict, every field."""


def read_run_config(meta_path: Path) -> dict:
    """The ``config`` of a run's ``config.json``; ``ValueError`` naming the file if it is not
    one of this version (earlier versions wrote a flat config without a ``format``)."""
    try:
        meta = json.loads(meta_path.read_text())
        found = meta.get("format")
        config = meta["config"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise ValueError(f"cannot read the run's config {meta_path}: {err!r}") from err
    if found != RUN_FORMAT:
        raise ValueError(
            f"{meta_path} is of format {found!r}, not {RUN_FORMAT!r}: the run was made by an "
            "earlier version of uav-fleet-rl (a config without settings of this version, such "
            "as arch, or with defaults that have changed since) and this version cannot read "
            "it; train it again"
        )
    if not isinstance(config, dict):
        raise ValueError(f"{meta_path} is malformed: its 'config' is not a dict")
    return config


LOGS = ("metrics.csv", "episodes.csv", "eval.csv")
"""Every CSV log a run writes (``RunDirectory.append_csv`` writes no other)."""


class LogRow(NamedTuple):
    line: int
    """Its line number in the file (the header is line 1)."""
    text: str
    """The line as written, its line ending included."""
    values: tuple[float, ...]


@dataclass(frozen=True)
class Log:
    """A run's CSV log, every row checked (:func:`read_log`)."""

    path: Path
    header: tuple[str, ...]
    """Its column names; empty if the header itself was cut short (``torn``)."""
    header_text: str
    rows: tuple[LogRow, ...]
    torn: str | None = None
    """Where and why the last line was left out (cut short), or None."""

    def column(self, name: str) -> np.ndarray:
        """The values of column ``name``; ``ValueError`` naming the file if it has none."""
        if name not in self.header:
            raise ValueError(f"{self.path}: header has no column {name}")
        i = self.header.index(name)
        return np.array([row.values[i] for row in self.rows])


def read_log(path: str | os.PathLike, torn_last: bool = False) -> Log:
    """A run's CSV log (``LOGS``), every line checked: a whole line (its line ending written), as
    many cells as the header, each a number, the first (``step``) an integer. A malformed line
    raises ``ValueError`` naming the file and line. With ``torn_last`` a malformed last line is
    left out instead, ``Log.torn`` saying why: what a kill or a full disk mid-append leaves (an
    append cannot damage an earlier line, which still raises)."""
    path = Path(path)
    # undecodable bytes become U+FFFD, which no number parses: named by their line
    lines = path.read_bytes().decode(errors="replace").splitlines(keepends=True)
    header: list[str] | None = None
    header_text, rows, torn = "", [], None
    for k, line in enumerate(lines, start=1):
        cells, problem = _check_line(line, header)
        if problem is not None:
            if torn_last and k == len(lines):
                torn = f"line {k}: {problem}"
                break
            raise ValueError(f"{path}, line {k}: {problem}")
        if header is None:
            header, header_text = cells, line
        else:
            rows.append(LogRow(k, line, tuple(float(c) for c in cells)))
    if header is None and not torn_last:
        raise ValueError(f"{path} is empty (no header)")
    if header is None and torn is None:
        torn = "line 1: empty (no header)"  # killed between creating the file and its header
    return Log(path, tuple(header or ()), header_text, tuple(rows), torn)


def _check_line(line: str, header: list[str] | None) -> tuple[list[str], str | None]:
    """(cells, what is wrong with them or None) of one line of a log; ``header`` None: the line
    is the header."""
    if not line.endswith("\n"):
        return [], "cut short (no line ending)"
    cells = next(csv.reader([line]), [])
    if header is None:
        first = cells[:1] == ["step"]
        return cells, None if first else "not a header (its first column is not step)"
    if len(cells) != len(header):
        return cells, f"{len(cells)} cells, the header has {len(header)}"
    for name, cell in zip(header, cells, strict=True):
        try:
            float(cell)
        except ValueError:
            return cells, f"{name} is {cell!r}, not a number"
    try:
        int(cells[0])
    except ValueError:
        return cells, f"step is {cells[0]!r}, not an integer"
    return cells, None


def actor_learned(
    step: int, warmup_steps: int, updates_per_step: int, update_every: int, actor_delay: int
) -> bool:
    """Whether the policy at vector step ``step`` is one the actor has learned: after the warm-up
    and past the critic burn-in of ``actor_delay`` updates (before it, the initial policy).
    ``updates_per_step`` updates are made every ``update_every`` steps after the warm-up."""
    return max(step - warmup_steps, 0) // update_every * updates_per_step > actor_delay


class RunDirectory:
    """A training run's directory: config, CSV logs, checkpoints, plots."""

    def __init__(self, path: Path, config: dict):
        self.path = path
        self.config = config
        self._tb: Any = None  # None: not tried yet; False: tensorboard missing; else a writer

    @classmethod
    def create(cls, path: str | os.PathLike, config: dict, command: str) -> RunDirectory:
        """Make the new run directory ``path``. Raises ``FileExistsError`` if it holds files, and
        ``ValueError`` naming it if it cannot be made (a file, a read-only parent...), leaving
        nothing behind."""
        path = Path(path)
        try:
            if path.is_dir() and any(path.iterdir()):
                raise FileExistsError(
                    f"run directory {path} already exists and is not empty; use --resume {path} "
                    "to continue it, or choose another --out"
                )
            if path.exists() and not path.is_dir():
                raise ValueError(f"run directory {path} is an existing file; choose another --out")
            made = next((p for p in [*reversed(path.parents), path] if not p.exists()), None)
            meta = {
                "format": RUN_FORMAT,
                "config": config,
                "command": command,
                "version": uav_fleet_env.__version__,
            }
            try:
                path.mkdir(parents=True, exist_ok=True)
                write_file(path / "config.json", json.dumps(meta, indent=2) + "\n")
            except OSError:
                # A directory without its config.json can be neither resumed nor reused.
                if made is not None:
                    shutil.rmtree(made, ignore_errors=True)
                else:
                    (path / "config.json").unlink(missing_ok=True)
                raise
        except FileExistsError:
            raise
        except OSError as err:
            raise ValueError(f"cannot create run directory {path}: {err.strerror or err}") from err
        return cls(path, config)

    @classmethod
    def open(cls, path: str | os.PathLike) -> RunDirectory:
        path = Path(path)
        meta_path = path / "config.json"
        if not meta_path.is_file():
            raise FileNotFoundError(f"{path} is not a run directory (no config.json)")
        if not (path / "last.pt").is_file():
            raise FileNotFoundError(f"{path} has no last.pt checkpoint to resume from")
        return cls(path, read_run_config(meta_path))

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Refuse a second process training into the same directory.

        An exclusive ``flock`` on ``.lock``: taking it is one atomic step, and the kernel
        releases it when its holder exits, however it dies, so no lock is ever stale. The pid in
        the file, written once the lock is held, only names the holder in the error.
        """
        fd = self._take_lock()
        try:
            yield
        finally:
            # Unlink while still holding it: a process that opened this file meanwhile finds,
            # once it gets the lock, that the path is no longer its file, and tries again.
            with contextlib.suppress(OSError):
                (self.path / ".lock").unlink()
            os.close(fd)
            if self._tb:
                self._tb.close()

    def _take_lock(self) -> int:
        lock = self.path / ".lock"
        # A run that cannot create files here would train and then fail to save last.pt. The
        # .lock a killed run leaves behind opens even where nothing can be created.
        if self.path.is_dir() and not os.access(self.path, os.W_OK | os.X_OK):
            raise RuntimeError(
                f"cannot lock run directory {self.path}: permission denied (this user cannot "
                "create files in it)"
            )
        for _ in range(100):
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
                writable = True
            except PermissionError as denied:  # another user's lock file: flock works read-only
                try:
                    fd, writable = os.open(lock, os.O_RDONLY), False
                except FileNotFoundError:  # none to share: the directory refused to create it
                    raise RuntimeError(
                        f"cannot lock run directory {self.path}: permission denied creating {lock}"
                    ) from denied
                except OSError as err:
                    raise RuntimeError(f"cannot lock run directory {self.path}: {err}") from err
            except OSError as err:
                raise RuntimeError(f"cannot lock run directory {self.path}: {err}") from err
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                holder = _lock_holder(fd)
                os.close(fd)
                if isinstance(err, BlockingIOError):
                    raise RuntimeError(f"run directory {self.path} is in use by {holder}") from None
                raise RuntimeError(f"cannot lock run directory {self.path}: {err}") from err
            try:
                mine = os.fstat(fd)
                current = os.stat(lock)
                same = (mine.st_dev, mine.st_ino) == (current.st_dev, current.st_ino)
            except FileNotFoundError:
                same = False
            if same:
                if writable:
                    os.ftruncate(fd, 0)
                    os.write(fd, f"{os.getpid()}\n".encode())
                return fd
            os.close(fd)  # its holder released and removed it between our open and flock
        raise RuntimeError(f"cannot lock run directory {self.path}: its .lock keeps changing")

    def append_csv(self, name: str, header: list[str], rows: list[list]) -> None:
        assert name in LOGS, f"{name} is not one of the logs a resume checks ({LOGS})"
        path = self.path / name
        new = not path.exists()
        with path.open("a", newline="") as f:
            writer = csv.writer(f)
            if new:
                writer.writerow(header)
            writer.writerows(rows)

    def truncate_csvs(self, step: int) -> list[str]:
        """Drop the log rows written after the checkpoint (at ``step``) a resumed run restarts
        from, and a last row cut short (one line each returned, to report). Every log is
        checked row by row first (:func:`read_log`): a damaged row before the last raises
        ``ValueError`` naming file and line, and no file is changed."""
        logs = []
        for name in LOGS:
            path = self.path / name
            if path.exists():
                try:
                    logs.append(read_log(path, torn_last=True))
                except ValueError as err:
                    raise ValueError(
                        f"cannot resume {self.path}: {err}; a crash mid-append cuts only the "
                        "last row, so this log was damaged otherwise: repair or remove that line"
                    ) from None
        notes = []
        for log in logs:
            if log.torn is not None:
                notes.append(
                    f"{log.path}, {log.torn}: dropped this last row, cut short as a crash "
                    "mid-append leaves it"
                )
            if not log.header:  # the next append writes the header again
                log.path.unlink()
                continue
            kept = [r.text for r in log.rows if r.values[0] <= step]
            if len(kept) == len(log.rows) and log.torn is None:
                continue
            # whole or not at all: a kill mid-rewrite must not cost the rows kept
            write_file(log.path, "".join([log.header_text, *kept]))
        return notes

    def tensorboard(self, scalars: dict[str, float], step: int) -> None:
        """Mirror scalars to TensorBoard when it is installed (optional dependency)."""
        if self._tb is None:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                self._tb = False
                return
            self._tb = SummaryWriter(str(self.path / "tensorboard"))
        if self._tb:
            for k, v in scalars.items():
                if k != "step" and np.isfinite(v):
                    self._tb.add_scalar(k, v, step)

    def evaluations(self) -> tuple[float | None, tuple[int, float] | None]:
        """From ``eval.csv``: the starting policy's score (evaluations before the actor learns,
        i.e. during the critic burn-in; with residual actions and no behaviour cloning that
        policy is the prior), and (step, score) of the best evaluation of a policy the actor
        learned, which is what ``best.pt`` holds. ``None`` where there is no such evaluation."""
        path = self.path / "eval.csv"
        if not path.is_file():
            return None, None
        cfg = self.config
        key = self.score[0]
        start, best = None, None
        try:
            log = read_log(path)
            steps, scores = log.column("step").astype(int).tolist(), log.column(key).tolist()
        except ValueError as err:
            raise ValueError(f"{path} is not an eval.csv of train.py: {err}") from err
        for step, score in zip(steps, scores, strict=True):
            if actor_learned(step, cfg["warmup_steps"], cfg["updates_per_step"],
                             cfg["update_every"], cfg["actor_delay"]):  # fmt: skip
                if best is None or score > best[1]:
                    best = (step, score)
            elif start is None:
                start = score
        return start, best

    @property
    def score(self) -> tuple[str, str]:
        """(eval.csv's column that picks best.pt, its unit): missions on uav_fleet_v0, the
        return (distance net of costs) on uav_fleet_v1."""
        if self.config["env"] == "uav_fleet_v1":
            return "allocator_return_mean", "return"
        return "allocator_missions_mean", "missions"

    def selection_report(self) -> str:
        """One line on best.pt against the starting policy, for the end of a run."""
        start, best = self.evaluations()
        if best is None:
            return "no evaluation of a learned policy yet: no best.pt"
        text = f"best.pt: step {best[0]}, {best[1]:.2f} {self.score[1]} on the evaluation episodes"
        if start is None:
            return text
        prior = self.config["features"]["action"] == "residual" and not self.config["bc_updates"]
        start_name = "its prior" if prior else "its start"  # behaviour cloning moves the start
        if best[1] < start:
            return (f"{text}; BELOW {start_name} ({start:.2f}): the actor never improved on "
                    "where it started, fly the starting policy instead")  # fmt: skip
        return f"{text} ({best[1] - start:+.2f} against {start_name}, {start:.2f})"


def _lock_holder(fd: int) -> str:
    with contextlib.suppress(OSError, ValueError):
        return f"process {int(os.pread(fd, 32, 0).decode().strip())}"
    return "another process"  # it holds the lock but has not written its pid yet
