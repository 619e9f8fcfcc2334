"""Pick the best seed per (fleet size, policy) from training runs and export it, slim.

    python scripts/select_pretrained.py runs/allocators --out allocator/pretrained

"Best" is the highest evaluation score during training, measured on the training evaluation
episodes (``eval_seed``), which are disjoint from the seed-0 episodes the README reports: the
selection does not leak into the reported numbers. Writes ``uav_fleet_v0-n{N}.pt`` for the
Dirichlet policy, ``uav_fleet_v0-n{N}-{policy}.pt`` for the others, and a README with the exact
command that trained each one.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from allocator.export import export


def best_score(run: Path) -> float:
    with (run / "eval.csv").open(newline="") as f:
        return max(float(r["allocator_missions_mean"]) for r in csv.DictReader(f))


def last_step(run: Path) -> int:
    with (run / "eval.csv").open(newline="") as f:
        return max(int(r["step"]) for r in csv.DictReader(f))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("--out", type=Path, default=Path("allocator/pretrained"))
    args = parser.parse_args()
    groups: dict[tuple[int, str], list[Path]] = {}
    for run in sorted(p for p in args.runs.iterdir() if (p / "best.pt").is_file()):
        cfg = json.loads((run / "config.json").read_text())["config"]
        groups.setdefault((cfg["fleet_size"], cfg["policy"]), []).append(run)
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
    for (n, policy), runs in sorted(groups.items()):
        best = max(runs, key=best_score)
        name = (
            f"uav_fleet_v0-n{n}.pt" if policy == "dirichlet" else f"uav_fleet_v0-n{n}-{policy}.pt"
        )
        export(best / "best.pt", args.out / name, overwrite=True)
        command = json.loads((best / "config.json").read_text())["command"]
        if not command.startswith("python"):
            command = f"python {command}"
        trained, planned = last_step(best), json.loads((best / "config.json").read_text())
        if trained > planned["config"]["total_steps"]:  # the run was resumed for longer
            command += f" && python allocator/train.py --resume {best} --total-steps {trained}"
        lines.append(f"| `{name}` | `{command}` | {len(runs)} | {best_score(best):.2f} |")
        print(f"{name}: {best} ({best_score(best):.2f})")
    (args.out / "README.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
