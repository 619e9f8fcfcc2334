"""Rendering of a fleet's health: a text table (``ansi``) and a headless picture (``rgb_array``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def ansi_table(health: np.ndarray, component_names: Sequence[str], mission: str = "") -> str:
    """One row per UAV, one column per component; failed components marked ``!``."""
    short = [
        n.replace("hover_", "h")
        .replace("pusher_", "p")
        .replace("bearing", "B")
        .replace("coil", "C")
        for n in component_names
    ]
    width = max(7, *(len(s) for s in short))
    lines = [mission] if mission else []
    lines.append("uav   " + " ".join(f"{s:>{width}}" for s in short))
    for i, row in enumerate(health):
        cells = " ".join(f"{v:>{width - 1}.3f}{'!' if v < 0 else ' '}" for v in row)
        lines.append(f"{i:<5} {cells}")
    return "\n".join(lines) + "\n"


def rgb_array(health: np.ndarray, component_names: Sequence[str], title: str = "") -> np.ndarray:
    """A heat map of health (UAVs x components) as an (H, W, 3) uint8 array, drawn off-screen."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n_uavs = health.shape[0]
    fig = Figure(figsize=(6.4, 1.2 + 0.3 * n_uavs), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    im = ax.imshow(np.clip(health, 0, 1), vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(component_names)), component_names, rotation=60, fontsize=6)
    ax.set_yticks(range(n_uavs), [f"uav_{i}" for i in range(n_uavs)], fontsize=6)
    ax.set_title(title, fontsize=8)
    fig.colorbar(im, ax=ax, label="health")
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
