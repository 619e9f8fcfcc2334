"""Export a run's best policy as a small deployable checkpoint (``allocator/pretrained/``).

    python -m allocator.export runs/n4-dirichlet-s0/best.pt allocator/pretrained/uav_fleet_v0-n4.pt

The slim checkpoint keeps the actor and the observation/reward scaling (what acting needs, see
``docs/allocator.md``), the feature and training config, and ``exported_from``: the source as a
path relative to the working directory, or as ``<run directory>/<file>`` when it lies outside,
never an absolute path of the machine that exported it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from allocator.checkpoint import slim_agent_keys
from allocator.checkpoint_file import POLICY_FORMAT, atomic_save, read_checkpoint


def export(src: Path, dst: Path, overwrite: bool = False) -> Path:
    if dst.exists() and not overwrite:
        raise FileExistsError(f"{dst} exists; pass --overwrite to replace it")
    state = read_checkpoint(src, POLICY_FORMAT)
    agent = state["agent"]
    state["agent"] = {k: agent[k] for k in slim_agent_keys(agent["format"])}
    state["slim"] = True
    state["exported_from"] = portable_source(src)
    dst.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(state, dst)
    return dst


def portable_source(src: Path) -> str:
    """``src`` without the exporting machine's absolute directories: relative to the working
    directory when inside it, else its run directory and file name (``n4-dirichlet-s2/best.pt``)."""
    if not src.is_absolute():
        return src.as_posix()
    try:
        return src.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return Path(*src.parts[-2:]).as_posix()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m allocator.export", description=__doc__)
    parser.add_argument("src", type=Path, help="a run's best.pt")
    parser.add_argument("dst", type=Path, help="where to write the slim checkpoint")
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    try:
        print(f"wrote {export(args.src, args.dst, args.overwrite)}")
    except (FileExistsError, FileNotFoundError, ValueError) as err:
        parser.error(str(err))


if __name__ == "__main__":
    main()
