"""Training curves of the allocator runs in the paper's Figure 3 style, one panel per fleet size.

    python scripts/plot_training_curves.py runs/allocators --out results/training_curves.png

Each run's missions per training episode, rolling mean over 10 episodes with a std band.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from allocator.plots import read_episodes, rolling


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("--out", type=Path, default=Path("results/training_curves.png"))
    args = parser.parse_args()
    groups: dict[int, list[tuple[str, Path]]] = {}
    for run in sorted(p for p in args.runs.iterdir() if (p / "episodes.csv").is_file()):
        cfg = json.loads((run / "config.json").read_text())["config"]
        label = f"{cfg['policy']} seed {cfg['seed']}"
        groups.setdefault(cfg["fleet_size"], []).append((label, run / "episodes.csv"))
    fig = Figure(figsize=(4.2 * len(groups), 3.6))
    FigureCanvasAgg(fig)
    for k, (n, runs) in enumerate(sorted(groups.items())):
        ax = fig.add_subplot(1, len(groups), k + 1)
        for label, path in runs:
            steps, missions = read_episodes(path)
            mean, std = rolling(missions)
            (line,) = ax.plot(steps, mean, lw=1, label=label)
            ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.15)
        ax.set_title(f"{n} UAVs")
        ax.set_xlabel("training step")
        ax.set_ylabel("missions per episode (rolling 10)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
