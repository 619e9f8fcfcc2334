"""A training run's directory: its config, CSV logs, lock, evaluations and end-of-run report.

Nothing produced is ever overwritten silently: a non-empty directory is never reused, a run is
resumed only from its own ``last.pt`` (``allocator.train``), and one process at a time trains
into it (an ``flock``).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

import uav_fleet_env

RUN_FORMAT = "uav-fleet-rl/run/4"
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


def actor_learned(step: int, warmup_steps: int, updates_per_step: int, actor_delay: int) -> bool:
    """Whether the policy at vector step ``step`` is one the actor has learned: after the warm-up
    and past the critic burn-in of ``actor_delay`` updates (before it, the initial policy)."""
    return (step - warmup_steps) * updates_per_step > actor_delay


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
                (path / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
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
        for _ in range(100):
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
                writable = True
            except PermissionError:  # another user's lock file: flock works on a read-only fd
                try:
                    fd, writable = os.open(lock, os.O_RDONLY), False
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
        path = self.path / name
        new = not path.exists()
        with path.open("a", newline="") as f:
            writer = csv.writer(f)
            if new:
                writer.writerow(header)
            writer.writerows(rows)

    def truncate_csvs(self, step: int) -> None:
        """Drop log rows written after the checkpoint a resumed run restarts from."""
        for name in ("metrics.csv", "episodes.csv", "eval.csv"):
            path = self.path / name
            if not path.exists():
                continue
            with path.open(newline="") as f:
                rows = list(csv.reader(f))
            kept = [rows[0]] + [r for r in rows[1:] if int(r[0]) <= step]
            with path.open("w", newline="") as f:
                csv.writer(f).writerows(kept)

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
        with path.open(newline="") as f:
            for row in csv.DictReader(f):
                try:
                    step, score = int(row["step"]), float(row[key])
                except (KeyError, TypeError, ValueError) as err:
                    raise ValueError(f"{path} is not an eval.csv of train.py: {err!r}") from err
                if actor_learned(step, cfg["warmup_steps"], cfg["updates_per_step"],
                                 cfg["actor_delay"]):  # fmt: skip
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

    def plot_training_curve(self) -> None:
        from allocator.plots import training_curve

        episodes = self.path / "episodes.csv"
        if episodes.exists():
            title = f"N = {self.config['fleet_size']}, {self.config['sac']['policy']}"
            column = "return" if self.config["env"] == "uav_fleet_v1" else "missions"
            training_curve([episodes], self.path / "training_curve.png", title=title, column=column)


def _lock_holder(fd: int) -> str:
    with contextlib.suppress(OSError, ValueError):
        return f"process {int(os.pread(fd, 32, 0).decode().strip())}"
    return "another process"  # it holds the lock but has not written its pid yet
