"""The one writer of result files and checkpoints, and the check of an output path before work.

Every file the project produces as a result (the JSON and markdown of the command lines, a
sweep's marker, a MARL cell's record, ``best.pt`` and ``last.pt``) is written by
:func:`write_file`: into a temporary file in the directory of its target, then renamed over it,
so that a crash or a full disk never leaves half a file and never loses the old one. What the
path already is decides what happens:

- nothing, or a regular file: written (an existing file is replaced, or with ``replace=False``
  refused with ``FileExistsError``);
- a symbolic link: written *through* to its target when the target is a regular file or does
  not exist yet. The link stays a link, the temporary file goes into the target's directory;
- anything else, or a link to anything else (a directory, a character or block device such as
  ``/dev/null``, a fifo, a socket, ``/proc/self/fd/1``): refused by name, nothing touched.

:func:`output_problem` applies the same rule (and the refusal to replace a file without
``--overwrite``) before a command starts its work, so a bad ``--out`` never costs a run.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO, cast

REPO = Path(__file__).resolve().parents[1]
COMMITTED_RESULTS = REPO / "results"
"""The repository's committed results (a clone's; an installed package has none)."""

_KINDS = {
    stat.S_IFDIR: "a directory",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFIFO: "a fifo",
    stat.S_IFSOCK: "a socket",
}


def _target(path: Path) -> Path:
    """Where a file written at ``path`` lands: ``path``, or the final target of the symbolic
    link ``path`` is (which need not exist yet)."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _not_regular(path: Path) -> str | None:
    """Why no file can be written at ``path``: it, or the target of the link it is, exists and
    is not a regular file (``None``: it may be written). Raises ``OSError`` for a path that
    cannot be examined (a loop of links, a directory we may not search)."""
    target = _target(path)
    try:
        mode = os.stat(target).st_mode
    except (FileNotFoundError, NotADirectoryError):  # not there (yet): nothing in the way
        return None
    if stat.S_ISREG(mode):
        return None
    what = _KINDS.get(stat.S_IFMT(mode), "not a regular file")
    if target != path:
        return f"{path} is a symbolic link to {target}, which is {what}, not a regular file"
    return f"{path} is {what}, not a regular file"


class _Recorder:
    """The file a writing function writes to: keeps the first ``OSError`` of a write, which
    ``torch.save`` turns into a ``RuntimeError`` without its reason (a full disk says
    "unexpected pos 150336 vs 150224")."""

    def __init__(self, file: BinaryIO) -> None:
        self.file = file
        self.error: OSError | None = None

    def write(self, data: bytes) -> int:
        try:
            return self.file.write(data)
        except OSError as err:
            self.error = self.error or err
            raise

    def flush(self) -> None:
        self.file.flush()


def write_file(
    path: str | os.PathLike,
    content: str | bytes | Callable[[BinaryIO], object],
    *,
    replace: bool = True,
) -> None:
    """Write ``content`` (text as UTF-8, bytes, or a function that writes to the binary file
    it is given, e.g. ``lambda f: torch.save(obj, f)``) to ``path`` atomically, parents made.

    The rules for links and other files are the module docstring's. Raises ``OSError`` naming
    the file: ``FileExistsError`` with ``replace=False`` when the file exists (also when it
    appeared while writing), and for a path that is not a regular file, or a failed write (a
    full disk, a file too large): the old file is then intact and the temporary one removed.
    """
    path = Path(path)
    try:
        problem = _not_regular(path)
    except OSError as err:
        raise OSError(f"cannot write {path}: {err.strerror or err}") from err
    if problem:
        raise OSError(f"{problem}: refused, nothing written")
    target = _target(path)
    base = target.parent
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():  # mkdir would say "File exists"
        raise OSError(f"cannot write {path}: {base} is a file, not a directory")
    # a fresh name, opened with O_EXCL: never a file (or a link planted at a known name) that
    # is someone else's
    tmp = target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    sink = None
    made = False
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        made = True
        with open(fd, "wb") as f:
            if callable(content):
                sink = _Recorder(f)
                content(cast(BinaryIO, sink))
            else:
                f.write(content.encode() if isinstance(content, str) else content)
            f.flush()
            os.fsync(f.fileno())
        if replace:
            os.replace(tmp, target)
        else:
            os.link(tmp, target)  # fails if the file exists, even one made meanwhile
    except Exception as err:
        cause = sink.error if sink is not None and sink.error is not None else err
        if not isinstance(cause, OSError):  # not the file's fault: the caller's error as it is
            raise
        if made and not replace and isinstance(err, FileExistsError):
            raise FileExistsError(f"{path} exists") from None
        reason = cause.strerror or repr(cause)
        kept = "is unchanged" if os.path.lexists(target) else "was not written"
        raise OSError(f"cannot write {path}: {reason}; {path} {kept}") from err
    finally:
        if made:
            tmp.unlink(missing_ok=True)


def output_problem(path: Path, overwrite: bool = False, directory: bool = False) -> str | None:
    """Why the output file (or with ``directory``, the output directory) ``path`` could not be
    written, or ``None``. Checked before the work, so an evaluation never ends in an error at
    its last line; nothing is created. A file follows :func:`write_file`'s rules: a symbolic
    link counts as its target, anything but a regular file is refused."""
    try:
        if directory:
            if path.exists() and not path.is_dir():
                return f"{path} is a file, not a directory"
        elif path.is_dir() and not path.is_symlink():
            return f"{path} is a directory; give a file name"
        elif problem := _not_regular(path):
            return problem
        elif path.exists() and not overwrite:
            if _committed_result(path):
                return (
                    f"{path} exists and is a result committed with the repository: write yours "
                    f"elsewhere, e.g. --out {Path('runs') / path.name} (runs/ is not committed), "
                    "or pass --overwrite to regenerate the committed file"
                )
            return f"{path} exists; pass --overwrite to replace it"
        # the nearest existing ancestor (of a link's target) must be a directory we can create
        # files in
        base = path if directory and path.is_dir() else _target(path).parent
        while not base.exists() and base != base.parent:
            base = base.parent
        if not base.is_dir():
            return f"{path} cannot be created: {base} is a file, not a directory"
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as err:
        return f"{path} cannot be written: {err.strerror or err}"
    return None


def _committed_result(path: Path) -> bool:
    """Whether ``path`` is one of the clone's committed ``results/`` files."""
    try:
        return path.resolve().is_relative_to(COMMITTED_RESULTS.resolve())
    except OSError:
        return False


def at_least(low: int) -> Callable[[str], int]:
    """An ``argparse`` type: an integer >= ``low`` (the scripts' episode counts and seeds)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value} must be >= {low}")
        return value

    return parse


def add_result_arguments(parser: argparse.ArgumentParser, episodes: int = 1000) -> None:
    """The options of a script that flies policies on paired episodes and writes one results
    JSON: ``--episodes``, ``--seed``, ``--out``, ``--overwrite`` and ``--table`` (print a
    written JSON's table and stop); :func:`result_table_or_checked_output` acts on them."""
    parser.add_argument("--episodes", type=at_least(2), default=episodes,
                        help="paired episodes (default: %(default)s)")  # fmt: skip
    parser.add_argument("--seed", type=at_least(0), default=0, help="their root seed")
    parser.add_argument("--out", type=Path, help="JSON file to write")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--table", type=Path, help="print the table of this JSON and stop")


def result_table_or_checked_output(
    parser: argparse.ArgumentParser, args: argparse.Namespace, table: Callable[[Any], str]
) -> bool:
    """True once ``--table``'s table is printed (the script is done); else ``--out`` is checked
    before any work (a ``parser`` error naming the problem) and False."""
    if args.table is not None:
        print(table(json.loads(args.table.read_text())))
        return True
    if args.out is not None and (problem := output_problem(args.out, args.overwrite)):
        parser.error(f"--out {problem}")
    return False
