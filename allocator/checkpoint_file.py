"""What a checkpoint file is: its formats, the one way to write one (through the one writer of
result files) and to read one (every zip member's CRC verified before torch reads anything).
Below the agents (``allocator.sac`` and ``allocator.set_sac`` load through it) and above
nothing of the allocator; ``allocator.checkpoint`` builds policies from what it reads."""

from __future__ import annotations

import os
import pickle
import re
import zipfile
import zlib
from pathlib import Path
from typing import Any

import torch

from baselines.results_io import write_file

TRAIN_FORMAT = "uav-fleet-rl/train-state/9"
POLICY_FORMAT = "uav-fleet-rl/policy/6"
OLD_FORMATS = {
    "uav-fleet-rl/train-state/1": TRAIN_FORMAT,
    "uav-fleet-rl/train-state/2": TRAIN_FORMAT,
    "uav-fleet-rl/train-state/3": TRAIN_FORMAT,
    "uav-fleet-rl/train-state/4": TRAIN_FORMAT,
    "uav-fleet-rl/train-state/5": TRAIN_FORMAT,
    "uav-fleet-rl/train-state/6": TRAIN_FORMAT,  # v0 fleets on FleetSimulator's old state
    "uav-fleet-rl/train-state/7": TRAIN_FORMAT,  # features without v1_prior
    "uav-fleet-rl/policy/1": POLICY_FORMAT,
    "uav-fleet-rl/policy/2": POLICY_FORMAT,
    "uav-fleet-rl/policy/3": POLICY_FORMAT,
    "uav-fleet-rl/policy/4": POLICY_FORMAT,  # features without v1_prior
}
"""Formats of earlier versions (their configs lack settings of this one, e.g. arch): refused by
name."""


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
