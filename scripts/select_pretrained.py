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
from pathlib import Path

from allocator.export import export


def best_score(run: Path) -> float:
    """The best evaluation of a policy the actor learned (what best.pt holds): evaluations
    during the critic burn-in score the untouched initial policy."""
    cfg = json.loads((run / "config.json").read_text())["config"]
    delay = cfg.get("actor_delay", 0)  # runs from before the burn-in had none

    def learned(step: int) -> bool:
        return (step - cfg["warmup_steps"]) * cfg["updates_per_step"] > delay

    with (run / "eval.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if learned(int(r["step"]))]
    return max(float(r["allocator_missions_mean"]) for r in rows)


def last_step(run: Path) -> int:
    with (run / "eval.csv").open(newline="") as f:
        return max(int(r["step"]) for r in csv.DictReader(f))


PAPER_DEFAULTS = "--action direct --lr 1e-4 --actor-lr 1e-4 --warmup-policy random --actor-delay 0"
LEGACY_PRIOR = "wear_aware"
"""The prior of residual runs whose config predates ``prior`` (training now defaults to the
tuned one, so their commands need it spelled out)."""
"""The defaults of train.py before residual actions: runs without ``action`` in their config
were trained with them, and their commands need them spelled out today."""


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
        command = meta["command"]
        if not command.startswith("python"):
            command = f"python {command}"
        if "action" not in meta["config"]:  # trained when these were the defaults
            if " --out " not in command:
                raise ValueError(f"{best}: cannot spell out the old defaults in {command!r}")
            command = command.replace(" --out ", f" {PAPER_DEFAULTS} --out ")
        elif action == "residual" and "prior" not in meta["config"]:
            command = command.replace(" --out ", f" --prior {LEGACY_PRIOR} --out ")
        trained, planned = last_step(best), json.loads((best / "config.json").read_text())
        if trained > planned["config"]["total_steps"]:  # the run was resumed for longer
            resumed = best.resolve()  # the directory the command's --out made
            command += f" && python allocator/train.py --resume {resumed} --total-steps {trained}"
        lines.append(f"| `{name}` | `{command}` | {len(runs)} | {best_score(best):.2f} |")
        print(f"{name}: {best} ({best_score(best):.2f})")
    (args.out / "README.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
