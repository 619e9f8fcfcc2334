"""Training curves of the allocator runs in the paper's Figure 3 style, one panel per fleet size.

    python scripts/plot_training_curves.py runs/allocators --out results/training_curves.png

Each run's missions per training episode, rolling mean over 10 episodes with a std band; one row
per action mode (residual, the default, and the paper's direct actions). Training episodes fly
the stochastic policy, so they sit below the deterministic evaluations.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from allocator.plots import read_episodes, rolling
from allocator.run_directory import read_run_config
from baselines.results_io import write_file


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path)
    parser.add_argument("--out", type=Path, default=Path("results/training_curves.png"))
    args = parser.parse_args()
    groups: dict[tuple[str, int], list[tuple[str, Path]]] = {}
    for run in sorted(p for p in args.runs.iterdir() if (p / "episodes.csv").is_file()):
        try:
            cfg = read_run_config(run / "config.json")
        except ValueError as err:
            parser.error(str(err))
        label = f"{cfg['sac']['policy']} seed {cfg['seed']}"
        features = cfg["features"]
        action = ("direct actions" if features["action"] == "direct"
                  else f"residual actions on {features['prior']}")  # fmt: skip
        groups.setdefault((action, cfg["fleet_size"]), []).append((label, run / "episodes.csv"))
    actions = sorted({a for a, _ in groups}, reverse=True)  # residual (the default) on top
    sizes = sorted({n for _, n in groups})
    fig = Figure(figsize=(4.2 * len(sizes), 3.4 * len(actions)))
    FigureCanvasAgg(fig)
    for (action, n), runs in sorted(groups.items()):
        ax = fig.add_subplot(len(actions), len(sizes), actions.index(action) * len(sizes)
                             + sizes.index(n) + 1)  # fmt: skip
        for label, path in runs:
            steps, missions = read_episodes(path)
            mean, std = rolling(missions)
            (line,) = ax.plot(steps, mean, lw=1, label=label)
            ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.15)
        ax.set_title(f"{n} UAVs, {action}")
        ax.set_xlabel("training step")
        ax.set_ylabel("missions per episode (rolling 10)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    write_file(args.out, lambda f: fig.savefig(f, format="png", dpi=110))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
