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
import dataclasses
import json
import shlex
from pathlib import Path

from allocator.checkpoint import LEGACY_CONFIG_DEFAULTS
from allocator.export import export
from allocator.run_directory import RunDirectory
from allocator.train import TrainConfig


def best_score(run: Path) -> float:
    """The best evaluation of a policy the actor learned (what best.pt holds): evaluations
    during the critic burn-in score the untouched initial policy."""
    config = json.loads((run / "config.json").read_text())["config"]
    _, best = RunDirectory(run, config).evaluations()
    if best is None:
        raise ValueError(f"{run} has no evaluation of a learned policy")
    return best[1]


def last_step(run: Path) -> int:
    with (run / "eval.csv").open(newline="") as f:
        return max(int(r["step"]) for r in csv.DictReader(f))


LEGACY_PRIOR = LEGACY_CONFIG_DEFAULTS["prior"]
"""The prior of residual runs whose config predates ``prior``."""


def reproducing_command(meta: dict) -> str:
    """The run's command with every setting it relied on spelled out: a value the command left
    to a default that has changed since (or to a field that did not exist yet, whose value is
    in ``LEGACY_CONFIG_DEFAULTS``) is appended, so the command still trains this run today."""
    command = meta["command"]
    if not command.startswith("python"):
        command = f"python {command}"
    given = {t.split("=")[0] for t in shlex.split(command) if t.startswith("--")}
    values = {**LEGACY_CONFIG_DEFAULTS, **meta["config"]}
    # today's defaults, with those that follow from other fields (hidden sizes, reward scale)
    # resolved as they would be for this run
    today = TrainConfig(fleet_size=values["fleet_size"], max_distance=values["max_distance"])
    today = today.resolved()
    missing = []
    for f in dataclasses.fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        if f.name not in values:
            raise ValueError(f"the config of {command!r} has no {f.name} and no legacy default")
        value, default = values[f.name], getattr(today, f.name)
        if isinstance(value, list):
            value = tuple(value)
        if flag in given or value == default:
            continue
        if f.name == "prior" and values["action"] == "direct":
            continue  # unused: a direct action is the allocation
        if value is None and f.name == "actor_lr":  # None: the actor learned at lr
            value = values["lr"]
        if value is None:
            raise ValueError(f"cannot spell out {f.name}=None in {command!r}")
        missing += [flag, *(map(str, value) if isinstance(value, tuple) else [str(value)])]
    # argparse does not mind the order: appended, the recorded command stays as it was typed
    return " ".join([command, *map(shlex.quote, missing)])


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
        cfg = json.loads((run / "config.json").read_text())["config"]
        action = cfg.get("action", "direct")  # runs from before residual actions were direct
        groups.setdefault((cfg["fleet_size"], cfg["policy"], action), []).append(run)
        if action == "residual":
            priors.setdefault(cfg.get("prior", LEGACY_PRIOR), []).append(run.name)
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
        "each was trained by the command below.",
        "",
        "| file | trained by | seeds compared | best training eval (missions) |",
        "|---|---|---|---|",
    ]
    for (n, policy, action), runs in sorted(groups.items()):
        best = max(runs, key=best_score)
        name = f"uav_fleet_v0-n{n}{_suffix(policy, action)}.pt"
        export(best / "best.pt", args.out / name, overwrite=True)
        meta = json.loads((best / "config.json").read_text())
        command = reproducing_command(meta)
        trained = last_step(best)
        if trained > meta["config"]["total_steps"]:  # the run was resumed for longer
            resumed = best.resolve()  # the directory the command's --out made
            command += f" && python allocator/train.py --resume {resumed} --total-steps {trained}"
        lines.append(f"| `{name}` | `{command}` | {len(runs)} | {best_score(best):.2f} |")
        print(f"{name}: {best} ({best_score(best):.2f})")
    (args.out / "README.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
