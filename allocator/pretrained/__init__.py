"""Pretrained allocators shipped with the package, loaded by name (see ``README.md`` here).

    >>> from allocator.pretrained import available
    >>> "uav_fleet_v0-n4" in available()
    True

``allocator.policy.AllocatorPolicy.from_pretrained(name)`` and
``FleetController.from_pretrained(name, env)`` load them from any working directory; the files
are package data read through ``importlib.resources``.
"""

from __future__ import annotations

import difflib
import os
import re
from contextlib import AbstractContextManager
from importlib import resources
from pathlib import Path

SUFFIX = ".pt"


def available() -> list[str]:
    """The names of the shipped checkpoints (file names without ``.pt``), n4 before n12."""
    files = resources.files(__name__)
    names = [f.name[: -len(SUFFIX)] for f in files.iterdir() if f.name.endswith(SUFFIX)]
    return sorted(names, key=_natural)


def _natural(name: str) -> list:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def checkpoint(name: str) -> AbstractContextManager[Path]:
    """A context manager giving the file path of the pretrained checkpoint ``name``.

    ``name`` is a file name of this package with or without ``.pt`` (``"uav_fleet_v0-n4"``).
    Raises ``ValueError`` for an unknown name, listing the available ones.
    """
    names = available()
    stem = name[: -len(SUFFIX)] if name.endswith(SUFFIX) else name
    if stem not in names:
        close = difflib.get_close_matches(stem, names, n=3)
        hint = f"did you mean {' or '.join(repr(c) for c in close)}? " if close else ""
        raise ValueError(
            f"no pretrained allocator named {name!r}; {hint}available: {', '.join(names)}"
        )
    return resources.as_file(resources.files(__name__) / (stem + SUFFIX))


def file_of(path_or_name: str | os.PathLike) -> Path:
    """The checkpoint file a command line names: ``path_or_name`` itself where that file exists
    or it names a directory, else the shipped checkpoint of that name (``uav_fleet_v0-n4``), so
    that every command taking a checkpoint path takes a pretrained name too."""
    path = Path(path_or_name)
    stem = path.name.removesuffix(SUFFIX)
    if path.exists() or path.parent != Path(".") or stem not in available():
        return path
    return Path(str(resources.files(__name__) / (stem + SUFFIX)))  # package data on disk
