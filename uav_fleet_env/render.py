"""Rendering of a fleet's health: a text table (``ansi``) and a headless picture (``rgb_array``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .core.maintenance import LOST, MAINTENANCE, QUEUED, REPAIR, UP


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


STATUS_COLOURS = {
    "up": "#ffffff",
    "maint": "#9ecae1",
    "repair": "#fdae6b",
    "queued": "#fdd0a2",
    "lost": "#636363",
}
"""Fill of a UAV's status cell by the first word of its label (the ``ansi`` view's words)."""


def rgb_array(
    health: np.ndarray,
    component_names: Sequence[str],
    title: str = "",
    status: Sequence[str] | None = None,
    shares: Sequence[float] | None = None,
) -> np.ndarray:
    """A heat map of health (UAVs x components) as an (H, W, 3) uint8 array, drawn off-screen.

    With ``status`` (one label per UAV, e.g. ``"repair 3"``, first word a key of
    :data:`STATUS_COLOURS`), a column right of the map shows each label in its colour (with the
    UAV's last share, when ``shares`` is given) and the rows of UAVs that are not up are hatched;
    the frame keeps its size. Without it the frame is v0's, unchanged.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n_uavs = health.shape[0]
    fig = Figure(figsize=(6.4, 1.2 + 0.3 * n_uavs), dpi=80)
    canvas = FigureCanvasAgg(fig)
    if status is None:
        ax = fig.add_subplot()
    else:  # placed by hand: tight_layout would squeeze the map for the colour bar
        height = fig.get_figheight()  # margins in inches: the names below, the title above
        bottom, top = 0.85 / height, 1 - (0.3 + 0.15 * title.count("\n")) / height
        ax = fig.add_axes((0.1, bottom, 0.56, top - bottom))
        side = fig.add_axes((0.77, bottom, 0.21, top - bottom), sharey=ax)
    im = ax.imshow(np.clip(health, 0, 1), vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(component_names)), component_names, rotation=60, fontsize=6)
    ax.set_yticks(range(n_uavs), [f"uav_{i}" for i in range(n_uavs)], fontsize=6)
    ax.set_title(title, fontsize=8)
    if status is None:
        fig.colorbar(im, ax=ax, label="health")
        fig.tight_layout()
    else:
        bar = fig.colorbar(im, cax=fig.add_axes((0.68, bottom, 0.015, top - bottom)))
        bar.set_label("health", fontsize=6)
        bar.ax.tick_params(labelsize=6)
        _status_column(ax, side, status, shares, len(component_names))
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _status_column(ax, side, status: Sequence[str], shares, n_components: int) -> None:
    from matplotlib.patches import Rectangle

    for i, label in enumerate(status):
        state = label.split()[0]
        side.add_patch(Rectangle((0, i - 0.5), 1, 1, facecolor=STATUS_COLOURS[state], lw=0.5))
        text = label if shares is None or state != "up" else f"up  {shares[i]:.2f}"
        side.text(
            0.5,
            i,
            text,
            ha="center",
            va="center",
            fontsize=6,
            color="white" if state == "lost" else "black",
        )
        if state != "up":  # a UAV that cannot fly: its healths greyed and hatched
            ax.add_patch(
                Rectangle(
                    (-0.5, i - 0.5),
                    n_components,
                    1,
                    facecolor=(0.5, 0.5, 0.5, 0.55),
                    hatch="///",
                    edgecolor="black",
                    lw=0,
                )
            )
    side.set_xlim(0, 1)
    side.set_xticks([0.5], ["status" if shares is None else "status, share"], fontsize=6)
    side.tick_params(left=False, labelleft=False)


_STATUS_WORDS = {UP: "up", REPAIR: "repair", MAINTENANCE: "maint", QUEUED: "queued", LOST: "lost"}


def demand_line(sim: Any, j: int) -> str:
    """Fleet ``j``'s demand in one line: whether the upcoming mission is a surge's (its distance
    above ``demand.surge_threshold``) and how many missions until the next surge the forecast
    shows (as the policy sees it: noisy, if the forecast is); ``""`` without a demand process."""
    demand = sim.params.demand
    if demand is None:
        return ""
    threshold = demand.surge_threshold
    now = "surge" if sim.mission_distance[j] > threshold else "lull"
    line = f"demand: upcoming {now} (surge: D > {threshold:g}); "
    if not demand.forecast:
        return line + "no forecast"
    ahead = np.flatnonzero(sim.forecast()[j] > threshold)
    if not ahead.size:
        return line + f"no surge in the {demand.forecast}-mission forecast"
    k = int(ahead[0]) + 1  # forecast entry i is the mission i + 1 after the upcoming one
    return line + f"next forecast surge {k} mission{'s' if k > 1 else ''} later"


def maintained_frame(
    sim: Any, j: int, mission: int, down_for: Sequence[int], shares: Sequence[float],
    mode: str | None,
    prefix: str = "",
) -> Any:  # fmt: skip
    """Fleet ``j`` of a ``MaintainedFleets`` batch as every ``uav_fleet_v1`` view draws it: the
    health table with each UAV's status (``"ansi"``/``"human"``: text; ``"rgb_array"``: a
    picture with the shares), titled ``prefix`` + its mission count, next distance, hangar and
    queue, and with a demand process a second title line, :func:`demand_line`. ``mission``:
    the missions the view counts (the ParallelEnv's ``num_moves``)."""
    p = sim.params
    slots = "unlimited" if p.hangar_slots is None else str(sim.hangar_capacity)
    title = (
        f"{prefix}mission {mission}/{p.max_cycles}: next D={sim.mission_distance[j]:.1f}, "
        f"hangar {int(sim.hangar_occupancy[j])}/{slots}, queued {int(sim.queue_length[j])}"
    )
    demand = demand_line(sim, j)
    if demand:
        title += "\n" + demand
    status = [
        _STATUS_WORDS[st] + (f" {d}" if st in (REPAIR, MAINTENANCE, QUEUED) else "")
        for st, d in zip(sim.status[j].tolist(), list(down_for), strict=True)
    ]
    health, names = sim.health[j], sim.layout.names
    if mode == "rgb_array":
        return rgb_array(health, names, title, status, list(shares))
    lines = ansi_table(health, names, title).splitlines()
    header = title.count("\n") + 1  # the table's header follows the title's lines
    lines[header] += "  status"
    for i, label in enumerate(status):
        lines[header + 1 + i] += f"  {label}"
    return "\n".join(lines) + "\n"
