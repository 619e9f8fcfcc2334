"""Run directories and checkpoints: nothing produced is ever overwritten silently.

Two kinds of checkpoint, both plain ``torch.save`` files that load with
``torch.load(path, weights_only=True)`` (tensors, dicts, lists, numbers and strings only):

- ``last.pt``: the whole training state (agent with optimisers and replay buffer, the fleets
  mid-episode with their random streams, the feature memory, counters) for an exact resume;
- ``best.pt`` and ``allocator/pretrained/*.pt``: a deployable policy (actor, critics, scaling,
  feature and training config), no replay buffer.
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
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

import uav_fleet_env
from allocator.features import FeatureConfig
from allocator.sac import SACAgent, SACConfig
from allocator.scaling import Scaling

if TYPE_CHECKING:
    from allocator.train import TrainConfig, Trainer

TRAIN_FORMAT = "uav-fleet-rl/train-state/2"
SLIM_AGENT_KEYS = ("format", "obs_dim", "act_dim", "config", "actor", "scaling", "n_updates")
"""What a slim (act-only) policy checkpoint keeps of the agent."""
POLICY_FORMAT = "uav-fleet-rl/policy/1"


def to_torch(tree: Any) -> Any:
    """numpy arrays -> tensors, recursively (``weights_only`` refuses numpy arrays)."""
    if isinstance(tree, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(tree))
    if isinstance(tree, dict):
        return {k: to_torch(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return type(tree)(to_torch(v) for v in tree)
    return tree


def to_numpy(tree: Any) -> Any:
    if isinstance(tree, torch.Tensor):
        return tree.numpy()
    if isinstance(tree, dict):
        return {k: to_numpy(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return type(tree)(to_numpy(v) for v in tree)
    return tree


def atomic_save(obj: Any, path: Path) -> None:
    """Write to a temporary file, then rename: a crash never leaves a half-written checkpoint."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def read_checkpoint(path: str | os.PathLike, expected_format: str | tuple[str, ...]) -> dict:
    """The checkpoint dict in ``path``, of ``expected_format`` (or one of several)."""
    path = Path(path)
    formats = (expected_format,) if isinstance(expected_format, str) else expected_format
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated, corrupt or foreign: say which file
        raise ValueError(f"cannot read checkpoint {path}: {err}") from err
    if not isinstance(state, dict) or state.get("format") not in formats:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        wanted = " or ".join(map(repr, formats))
        raise ValueError(f"{path} is not a {wanted} checkpoint (found {found!r})")
    return state


def checkpoint_step(path: str | os.PathLike) -> int:
    """The vector step a ``last.pt`` was saved at, without reading its replay buffer."""
    path = Path(path)
    try:
        try:  # mmap: only the few bytes of the counters are read
            state = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        except RuntimeError:  # a file torch cannot map (legacy format): read it all
            state = torch.load(path, map_location="cpu", weights_only=True)
        return int(state["progress"]["step"])
    except Exception as err:
        raise ValueError(f"cannot read the step of checkpoint {path}: {err!r}") from err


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
            meta = {"config": config, "command": command, "version": uav_fleet_env.__version__}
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
        try:
            config = json.loads(meta_path.read_text())["config"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ValueError(f"cannot read the run's config {meta_path}: {err!r}") from err
        if not isinstance(config, dict):
            raise ValueError(f"{meta_path} is malformed: its 'config' is not a dict")
        return cls(path, config)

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
        start, best = None, None
        with path.open(newline="") as f:
            for row in csv.DictReader(f):
                try:
                    step, score = int(row["step"]), float(row["allocator_missions_mean"])
                except (KeyError, TypeError, ValueError) as err:
                    raise ValueError(f"{path} is not an eval.csv of train.py: {err!r}") from err
                # runs from before the burn-in had no actor_delay
                if actor_learned(step, cfg["warmup_steps"], cfg["updates_per_step"],
                                 cfg.get("actor_delay", 0)):  # fmt: skip
                    if best is None or score > best[1]:
                        best = (step, score)
                elif start is None:
                    start = score
        return start, best

    def selection_report(self) -> str:
        """One line on best.pt against the starting policy, for the end of a run."""
        start, best = self.evaluations()
        if best is None:
            return "no evaluation of a learned policy yet: no best.pt"
        text = f"best.pt: step {best[0]}, {best[1]:.2f} missions on the evaluation episodes"
        if start is None:
            return text
        prior = self.config.get("action") == "residual" and not self.config.get("bc_updates")
        start_name = "its prior" if prior else "its start"  # behaviour cloning moves the start
        if best[1] < start:
            return (f"{text}; BELOW {start_name} ({start:.2f}): the actor never improved on "
                    "where it started, fly the starting policy instead")  # fmt: skip
        return f"{text} ({best[1] - start:+.2f} against {start_name}, {start:.2f})"

    def plot_training_curve(self) -> None:
        from allocator.plots import training_curve

        episodes = self.path / "episodes.csv"
        if episodes.exists():
            title = f"N = {self.config['fleet_size']}, {self.config['policy']}"
            training_curve([episodes], self.path / "training_curve.png", title=title)


def _lock_holder(fd: int) -> str:
    with contextlib.suppress(OSError, ValueError):
        return f"process {int(os.pread(fd, 32, 0).decode().strip())}"
    return "another process"  # it holds the lock but has not written its pid yet


def save_training_state(trainer: Trainer) -> None:
    prog = trainer.progress
    state = {
        "format": TRAIN_FORMAT,
        "config": trainer.cfg.to_dict(),
        "agent": trainer.agent.state_dict(include_buffer=True),
        "envs": to_torch(trainer.envs.state_dict()),
        "ep_return": torch.from_numpy(trainer.ep_return.copy()),
        "progress": {
            "step": prog.step,
            "episodes": prog.episodes,
            "best_eval": float(prog.best_eval),
            "episode_seed_children": prog.episode_seed_children,
            "returns": torch.from_numpy(prog.returns.copy()),
            "lengths": torch.from_numpy(prog.lengths.copy()),
            "elapsed_s": float(prog.elapsed_s),
        },
    }
    atomic_save(state, trainer.run.path / "last.pt")


def load_training_state(trainer: Trainer) -> None:
    state = read_checkpoint(trainer.run.path / "last.pt", TRAIN_FORMAT)
    from allocator.train import LEGACY_CONFIG_DEFAULTS

    saved = {**LEGACY_CONFIG_DEFAULTS, **state["config"]}
    mine = trainer.cfg.to_dict()
    keys = sorted(set(saved) | set(mine))
    differ = [k for k in keys if k != "total_steps" and saved.get(k) != mine.get(k)]
    if differ:
        raise ValueError(f"last.pt was written with a different config: {differ}")
    trainer.agent.load_state_dict(state["agent"])
    trainer.envs.load_state_dict(to_numpy(state["envs"]))
    trainer.ep_return = state["ep_return"].numpy().copy()
    p = state["progress"]
    prog = trainer.progress
    prog.step, prog.episodes = int(p["step"]), int(p["episodes"])
    prog.best_eval = float(p["best_eval"])
    prog.episode_seed_children = int(p["episode_seed_children"])
    prog.returns, prog.lengths = p["returns"].numpy().copy(), p["lengths"].numpy().copy()
    prog.elapsed_s = float(p.get("elapsed_s", 0.0))  # checkpoints before it: time restarts
    trainer.episode_root = np.random.SeedSequence(
        trainer.cfg.seed, spawn_key=(7,), n_children_spawned=prog.episode_seed_children
    )
    trainer.run.truncate_csvs(prog.step)


def save_policy(path: Path, agent: SACAgent, config: TrainConfig, step: int) -> None:
    """A deployable checkpoint: the agent without its replay buffer, plus its setup.

    ``python -m allocator.export`` slims it further to what acting needs (the small files of
    ``allocator/pretrained/``).
    """
    state = {
        "format": POLICY_FORMAT,
        "agent": agent.state_dict(include_buffer=False),
        "features": config.feature_config().to_dict(),
        "train_config": config.to_dict(),
        "step": step,
        "version": uav_fleet_env.__version__,
    }
    atomic_save(state, Path(path))


def _require(state: Any, keys: tuple[str, ...], path: Path, where: str = "") -> None:
    if not isinstance(state, dict):
        what = repr(where) if where else "it"
        raise ValueError(f"checkpoint {path} is malformed: {what} is not a dict")
    missing = [k for k in keys if k not in state]
    if missing:
        raise ValueError(
            f"checkpoint {path} is malformed: missing {', '.join(map(repr, missing))}"
            + (f" in {where!r}" if where else "")
        )


def load_policy(path: str | os.PathLike) -> tuple[SACAgent, FeatureConfig, dict]:
    """(agent, feature config, training config) from a policy checkpoint (or a ``last.pt``).

    Raises ``FileNotFoundError``, or ``ValueError`` naming the file for anything else: not a
    checkpoint, a checkpoint of another kind, missing or inconsistent entries, or networks
    beyond ``allocator.sac.MAX_PARAMETERS`` (refused before anything is allocated).
    """
    path = Path(path)
    state = read_checkpoint(path, (POLICY_FORMAT, TRAIN_FORMAT))
    if state["format"] == POLICY_FORMAT:
        _require(state, ("agent", "features", "train_config"), path)
        features, train_cfg = state["features"], state["train_config"]
    else:  # a run's last.pt is a policy too
        _require(state, ("agent", "config"), path)
        train_cfg = state["config"]
        _require(train_cfg, ("fleet_size", "max_distance", "features"), path, "config")
        from allocator.train import LEGACY_CONFIG_DEFAULTS as legacy  # train imports this module

        features = {
            "n_uavs": train_cfg["fleet_size"],
            "max_distance": train_cfg["max_distance"],
            "kind": train_cfg["features"],
            "action": train_cfg.get("action", legacy["action"]),
            "prior": train_cfg.get("prior", legacy["prior"]),
        }
    saved = state["agent"]
    slim = bool(state.get("slim"))
    _require(saved, SLIM_AGENT_KEYS[1:] if slim else _FULL_AGENT_KEYS, path, "agent")
    try:
        if not isinstance(features, dict):
            raise TypeError("features is not a dict")
        feature_config = FeatureConfig(**features)
        obs_dim, act_dim = saved["obs_dim"], saved["act_dim"]
        if (obs_dim, act_dim) != (feature_config.obs_dim, feature_config.n_uavs):
            raise ValueError(
                f"its agent is for obs_dim={obs_dim}, act_dim={act_dim}, its features give "
                f"{feature_config.obs_dim}, {feature_config.n_uavs}"
            )
        # SACAgent refuses networks beyond MAX_PARAMETERS before building any
        agent = SACAgent(obs_dim, act_dim, SACConfig.from_dict(saved["config"]))
        if slim:
            agent.actor.load_state_dict(saved["actor"])
            agent.scaling = Scaling.from_state_dict(saved["scaling"])
            agent.n_updates = saved["n_updates"]
        else:
            agent.load_state_dict(saved)
    except KeyError as err:
        raise ValueError(f"checkpoint {path} is malformed: missing {err.args[0]!r}") from err
    except (TypeError, ValueError, RuntimeError, AttributeError, OverflowError) as err:
        raise ValueError(f"checkpoint {path} is malformed: {err}") from err
    return agent, feature_config, train_cfg


_FULL_AGENT_KEYS = (
    *SLIM_AGENT_KEYS[1:],
    "critic",
    "critic_target",
    "log_alpha",
    "actor_opt",
    "critic_opt",
    "alpha_opt",
    "entropy_schedule",
    "torch_generator",
    "warmup_rng",
    "buffer",
    "buffer_rng",
)
"""What a full agent state (``SACAgent.state_dict``) holds besides its format."""
