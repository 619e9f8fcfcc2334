"""Pick the best seed per (fleet size, policy) from training runs and export it, slim.

    python scripts/select_pretrained.py runs/allocators --out allocator/pretrained

"Best" is the highest evaluation score during training, measured on the training evaluation
episodes (``eval_seed``), which are disjoint from the seed-0 episodes the README reports: the
selection does not leak into the reported numbers. Writes ``uav_fleet_v0-n{N}.pt`` for the
default (Dirichlet, residual actions), ``uav_fleet_v0-n{N}-{policy}.pt`` for the other families,
with ``-direct`` appended for the paper's direct actions, and a README with the exact command
that trained each one.
"""

from __future__ import annotations

import argparse
import csv
import json
import shlex
from pathlib import Path

from allocator.export import export, portable_source
from allocator.run_directory import RunDirectory, read_run_config
from baselines.results_io import write_file

LOADING = """Load one by name, from any working directory (the files are package data):

```python
from allocator.policy import AllocatorPolicy, FleetController
from allocator.pretrained import available
from uav_fleet_env import uav_fleet_v0

print(available())  # the names below, without .pt
policy = AllocatorPolicy.from_pretrained("uav_fleet_v0-n4")
controller = FleetController.from_pretrained("uav_fleet_v0-n4", uav_fleet_v0.parallel_env(n_uavs=4))
```
"""


def best_score(run: Path) -> float:
    """The best evaluation of a policy the actor learned (what best.pt holds): evaluations
    during the critic burn-in score the untouched initial policy."""
    _, best = RunDirectory(run, read_run_config(run / "config.json")).evaluations()
    if best is None:
        raise ValueError(f"{run} has no evaluation of a learned policy")
    return best[1]


def last_step(run: Path) -> int:
    with (run / "eval.csv").open(newline="") as f:
        return max(int(r["step"]) for r in csv.DictReader(f))


def _suffix(policy: str, action: str) -> str:
    """'' for the default (residual Dirichlet); else the policy and/or '-direct'."""
    return ("" if policy == "dirichlet" else f"-{policy}") + (
        "" if action == "residual" else "-direct"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("--out", type=Path, default=Path("allocator/pretrained"))
    args = parser.parse_args(argv)
    if not args.runs.is_dir():
        parser.error(f"{args.runs} is not a directory of training runs")
    groups: dict[tuple[int, str, str], list[Path]] = {}
    priors: dict[str, list[str]] = {}
    for run in sorted(p for p in args.runs.iterdir() if (p / "best.pt").is_file()):
        try:
            cfg = read_run_config(run / "config.json")
        except ValueError as err:
            parser.error(str(err))
        action = cfg["features"]["action"]
        groups.setdefault((cfg["n_uavs"], cfg["sac"]["policy"], action), []).append(run)
        if action == "residual":
            priors.setdefault(cfg["features"]["prior"], []).append(run.name)
    if not groups:  # never replace the committed checkpoints' README with an empty one
        parser.error(f"no run in {args.runs} has a best.pt")
    if len(priors) > 1:  # the file names do not say the prior: one prior per export
        parser.error(f"{args.runs} holds residual runs on several priors ({priors}); "
                     "select from a directory of one")  # fmt: skip
    lines = [
        "# Pretrained allocators",
        "",
        "Slim checkpoints (actor and scaling only; `torch.load(weights_only=True)`), the best",
        "seed per fleet size and policy family by training-time evaluation. Made by",
        "`bash scripts/train_allocators.sh` (then `python scripts/select_pretrained.py`);",
        "each was trained by the command below (its run directory under `runs/`, which is not",
        "committed), as its run recorded it.",
        "",
        LOADING,
        "| file | trained by | seeds compared | best training eval (missions) |",
        "|---|---|---|---|",
    ]
    for (n, policy, action), runs in sorted(groups.items()):
        best = max(runs, key=best_score)
        name = f"uav_fleet_v0-n{n}{_suffix(policy, action)}.pt"
        export(best / "best.pt", args.out / name, overwrite=True)
        meta = json.loads((best / "config.json").read_text())
        words = shlex.split(meta["command"])
        if "--out" in words:  # the README is committed: no absolute path of this machine
            i = words.index("--out") + 1
            words[i] = portable_source(Path(words[i]))
        command = shlex.join(words)
        trained = last_step(best)
        if trained > meta["config"]["total_steps"]:  # the run was resumed for longer
            out = words[words.index("--out") + 1] if "--out" in words else best.as_posix()
            command += f" && python allocator/train.py --resume {out} --total-steps {trained}"
        lines.append(f"| `{name}` | `{command}` | {len(runs)} | {best_score(best):.2f} |")
        print(f"{name}: {best} ({best_score(best):.2f})")
    write_file(args.out / "README.md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
