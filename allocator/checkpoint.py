"""Checkpoint formats and atomic I/O (the run directory around them: ``allocator.run_directory``).

Two kinds of checkpoint, both plain ``torch.save`` files that load with
``torch.load(path, weights_only=True)`` (tensors, dicts, lists, numbers and strings only):

- ``last.pt``: the whole training state (agent with optimisers and replay buffer, the fleets
  mid-episode with their random streams, the feature memory, counters) for an exact resume;
- ``best.pt`` and ``allocator/pretrained/*.pt``: a deployable policy (actor, critics, scaling,
  feature and training config), no replay buffer.

Every read goes through :func:`verify_checkpoint` (the CRC of every member of the zip archive,
which ``torch.load`` does not check), every write through ``baselines.results_io.write_file``.
"""

from __future__ import annotations

import os
import pickle
import re
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import torch

import uav_fleet_env
from allocator.features import MAINTENANCE_COLUMNS, FeatureConfig
from allocator.sac import CHECKPOINT_FORMAT as SAC_FORMAT
from allocator.sac import SACAgent, SACConfig
from allocator.scaling import Scaling
from allocator.set_sac import CHECKPOINT_FORMAT as SET_FORMAT
from allocator.set_sac import SetSACAgent
from baselines.results_io import write_file

TRAIN_FORMAT = "uav-fleet-rl/train-state/5"
POLICY_FORMAT = "uav-fleet-rl/policy/4"
OLD_FORMATS = {
    "uav-fleet-rl/train-state/1": TRAIN_FORMAT,
    "uav-fleet-rl/train-state/2": TRAIN_FORMAT,
    "uav-fleet-rl/train-state/3": TRAIN_FORMAT,
    "uav-fleet-rl/train-state/4": TRAIN_FORMAT,
    "uav-fleet-rl/policy/1": POLICY_FORMAT,
    "uav-fleet-rl/policy/2": POLICY_FORMAT,
    "uav-fleet-rl/policy/3": POLICY_FORMAT,
}
"""Formats of earlier versions (their configs lack settings of this one, e.g. arch): refused by
name."""
SIZE_KEYS = {SAC_FORMAT: ("obs_dim", "act_dim"), SET_FORMAT: ("uav_dim", "n_max", "maintenance")}
"""The sizes each kind of agent state records (an MLP's input and output, a set agent's
features per UAV, largest trained fleet and maintenance head)."""
SLIM_KEYS = ("format", "config", "actor", "scaling", "n_updates")
"""What a slim (act-only) policy checkpoint keeps of the agent, besides its sizes."""


def slim_agent_keys(agent_format: str) -> tuple[str, ...]:
    """The keys a slim checkpoint keeps of an agent state of ``agent_format`` (``ValueError``
    for a format this version does not read, e.g. one written before a format change)."""
    if agent_format not in SIZE_KEYS:
        raise ValueError(
            f"an agent of format {agent_format!r} is not one this version reads "
            f"({sorted(SIZE_KEYS)}): retrain it, or export it with the version that wrote it"
        )
    return (*SLIM_KEYS, *SIZE_KEYS[agent_format])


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
    """``torch.save`` through the one writer of result files (``baselines.results_io``): a
    crash or a full disk never leaves half a checkpoint, and the error names the file."""
    write_file(path, lambda f: torch.save(obj, f))


def verify_checkpoint(path: str | os.PathLike) -> None:
    """Check that ``path`` is a whole, undamaged checkpoint file before torch reads it.

    ``torch.save`` writes a zip archive whose members each carry a CRC, and ``torch.load``
    checks none of them: a checkpoint with zeroed or flipped bytes would load, and be scored.
    Reads the whole file once (about 0.1 s for a 150 MB ``last.pt``). Raises
    ``FileNotFoundError``, or ``ValueError`` naming the file: a directory or another
    non-regular file, not a zip archive (truncated, or not a checkpoint), no ``data.pkl``
    (a zip archive of something else), or a damaged member (named).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    if path.is_dir():
        raise ValueError(
            f"checkpoint {path} is a directory, not a checkpoint file (a run directory holds "
            "best.pt and last.pt)"
        )
    if not path.is_file():
        raise ValueError(f"checkpoint {path} is not a regular file")
    try:
        with zipfile.ZipFile(path) as archive:
            if not any(m.filename.endswith("/data.pkl") for m in archive.infolist()):
                raise ValueError(
                    f"checkpoint {path} is a zip archive without data.pkl: not a file torch.save "
                    "wrote"
                )
            damaged = archive.testzip()  # the first member whose CRC does not match
    except zipfile.BadZipFile:
        raise ValueError(
            f"cannot read checkpoint {path}: not a zip archive as torch.save writes (the file "
            "is truncated or damaged, or not a checkpoint)"
        ) from None
    except (OSError, EOFError, zlib.error, NotImplementedError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else _describe(err)
        raise ValueError(f"cannot read checkpoint {path}: {reason}") from None
    if damaged is not None:
        raise ValueError(
            f"checkpoint {path} is damaged: its member {damaged!r} fails its CRC check (the "
            "file was changed or corrupted after it was written); nothing of it was used"
        )


def _describe(err: BaseException) -> str:
    """An exception as ``Type: reason``; the type alone says something where the reason is
    empty (``EOFError()``) or a bare key (``KeyError(101)``)."""
    # torch's own messages end in a plea to report them upstream: not the user's business here
    reason = str(err).split("  (Could this error message be improved?")[0].strip()
    return f"{type(err).__name__}: {reason}" if reason else type(err).__name__


def _load(path: Path, mmap: bool = False) -> Any:
    """``torch.load`` of a verified checkpoint, tensors and plain data only (``weights_only``)."""
    verify_checkpoint(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as err:
        found = re.search(r"GLOBAL (\S+)", str(err))
        what = f" ({found.group(1)})" if found else ""
        # torch's message advises retrying with weights_only=False, which runs the code
        raise ValueError(
            f"checkpoint {path} holds objects other than tensors and plain data{what}: refused "
            "for safety, nothing of it was run (a uav-fleet-rl checkpoint holds only tensors, "
            "numbers, strings, lists and dicts)"
        ) from None
    except Exception as err:  # a crafted archive with intact CRCs
        raise ValueError(
            f"cannot read checkpoint {path}: {_describe(err)} (an intact zip archive, but not "
            "one torch.save wrote)"
        ) from err


def read_checkpoint(path: str | os.PathLike, expected_format: str | tuple[str, ...]) -> dict:
    """The checkpoint dict in ``path``, of ``expected_format`` (or one of several), from a
    verified file (:func:`verify_checkpoint`)."""
    path = Path(path)
    formats = (expected_format,) if isinstance(expected_format, str) else expected_format
    state = _load(path)
    found = state.get("format") if isinstance(state, dict) else None
    if found in OLD_FORMATS and OLD_FORMATS[found] in formats:
        raise ValueError(
            f"{path} is a {found!r} checkpoint of an earlier version of uav-fleet-rl (its "
            f"config lacks settings of this version, or leaves them to defaults that have "
            f"changed since); this version reads {OLD_FORMATS[found]!r} only: train it again"
        )
    if not isinstance(state, dict) or found not in formats:
        found = found if isinstance(state, dict) else type(state).__name__
        wanted = " or ".join(map(repr, formats))
        raise ValueError(f"{path} is not a {wanted} checkpoint (found {found!r})")
    return state


def checkpoint_step(path: str | os.PathLike) -> int:
    """The vector step a ``last.pt`` was saved at, from a verified file; memory-mapped, so the
    replay buffer is not copied into memory."""
    path = Path(path)
    state = _load(path, mmap=True)
    try:
        return int(state["progress"]["step"])
    except Exception as err:
        raise ValueError(f"cannot read the step of checkpoint {path}: {_describe(err)}") from err


def save_policy(
    path: Path,
    agent: SACAgent | SetSACAgent,
    features: FeatureConfig,
    train_config: dict,
    step: int,
) -> None:
    # train_config is TrainConfig.to_dict() of a resolved config (every field explicit).
    """A deployable checkpoint: the agent without its replay buffer, plus its setup.

    ``python -m allocator.export`` slims it further to what acting needs (the small files of
    ``allocator/pretrained/``).
    """
    state = {
        "format": POLICY_FORMAT,
        "agent": agent.state_dict(include_buffer=False),
        "features": features.to_dict(),
        "train_config": train_config,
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


def load_policy(
    path: str | os.PathLike,
) -> tuple[SACAgent | SetSACAgent, FeatureConfig, dict]:
    """(agent, feature config, training config) from a policy checkpoint (or a ``last.pt``).

    The agent is a :class:`SACAgent` (arch mlp) or a :class:`SetSACAgent` (arch set; the
    feature config is then for its largest trained fleet, ``for_fleet`` gives any other).
    Raises ``FileNotFoundError``, or ``ValueError`` naming the file for anything else: not a
    checkpoint, a damaged one (:func:`verify_checkpoint`), a checkpoint of another kind, missing
    or inconsistent entries, networks beyond ``allocator.sac.MAX_PARAMETERS`` (refused before
    anything is allocated) or a replay buffer no memory holds.
    """
    path = Path(path)
    state = read_checkpoint(path, (POLICY_FORMAT, TRAIN_FORMAT))
    if state["format"] == POLICY_FORMAT:
        _require(state, ("agent", "features", "train_config"), path)
        features, train_cfg = state["features"], state["train_config"]
    else:  # a run's last.pt is a policy too
        _require(state, ("agent", "config"), path)
        train_cfg = state["config"]
        _require(train_cfg, ("features",), path, "config")
        features = train_cfg["features"]
    saved = state["agent"]
    _require(saved, ("format",), path, "agent")
    kind = saved["format"]
    if kind not in SIZE_KEYS:
        # the same kind of agent, another version: what a format change leaves behind
        earlier = str(kind).rsplit("/", 1)[0] in {f.rsplit("/", 1)[0] for f in SIZE_KEYS}
        raise ValueError(
            f"checkpoint {path} was written by an earlier version of uav-fleet-rl (agent format "
            f"{kind!r}; this version reads {sorted(SIZE_KEYS)}): train it again"
            if earlier
            else f"checkpoint {path} is malformed: its agent is of format {kind!r}, not one of "
            f"{sorted(SIZE_KEYS)}"
        )
    slim = bool(state.get("slim"))
    keys = slim_agent_keys(kind) if slim else (*slim_agent_keys(kind), *_FULL_AGENT_KEYS)
    _require(saved, keys[1:], path, "agent")
    try:
        feature_config = FeatureConfig.from_dict(features)
        config = SACConfig.from_dict(saved["config"])
        agent: SACAgent | SetSACAgent
        if kind == SET_FORMAT:
            # a maintenance head reads uav_fleet_v1's columns besides the features' rows
            expect = feature_config.uav_dim + MAINTENANCE_COLUMNS * (
                saved["maintenance"] is not None
            )
            if saved["uav_dim"] != expect:
                raise ValueError(
                    f"its agent has {saved['uav_dim']} features per UAV, its features give {expect}"
                )
            agent = SetSACAgent(
                saved["uav_dim"], saved["n_max"], config, maintenance=saved["maintenance"]
            )
        else:
            obs_dim, act_dim = saved["obs_dim"], saved["act_dim"]
            if (obs_dim, act_dim) != (feature_config.obs_dim, feature_config.n_uavs):
                raise ValueError(
                    f"its agent is for obs_dim={obs_dim}, act_dim={act_dim}, its features give "
                    f"{feature_config.obs_dim}, {feature_config.n_uavs}"
                )
            # SACAgent refuses networks beyond MAX_PARAMETERS before building any
            agent = SACAgent(obs_dim, act_dim, config)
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
    except MemoryError as err:  # sizes no machine holds (the replay buffer's, e.g.)
        sizes = ", ".join(f"{k}={saved[k]!r}" for k in SIZE_KEYS[kind])
        raise ValueError(
            f"checkpoint {path} is malformed: its agent ({sizes}, buffer_size="
            f"{saved['config'].get('buffer_size')!r}) does not fit in memory ({err})"
        ) from None
    return agent, feature_config, train_cfg


_FULL_AGENT_KEYS = (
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
"""What a full agent state (``SACAgent.state_dict``, ``SetSACAgent.state_dict``) holds besides
the slim keys."""
