"""The pictures at the top of docs/environment.md: an animation of one uav_fleet_v1 episode and
the headline comparison of the v0 baselines.

    python scripts/make_animation.py --overwrite

writes ``docs/img/uav_fleet_v1.gif``: one seeded ``maintenance`` episode at 4 UAVs flown through
the v1 ``ParallelEnv`` by ``wear_aware+life10`` (the tuned baseline of
:mod:`baselines.availability`), one ``rgb_array`` frame a mission from mission ``--first`` to
``--missions`` (healths, each UAV's status and last share, the hangar: the first preventive
maintenance visits of seed 0 fall in missions 42 to 53); and ``docs/img/headline.png``:
successful missions per episode of each baseline of ``results/baselines.json`` at 4/8/12 UAVs
(max distance 200), mean with its 95 % CI over the file's episodes. ``--what`` makes one of the
two. An existing file is replaced only with ``--overwrite``.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from baselines.availability import AvailabilityObservation
from baselines.registry import make_fleet_policy
from baselines.results_io import output_problem, write_file
from uav_fleet_env import uav_fleet_v1

ROOT = Path(__file__).resolve().parents[1]
POLICY = "wear_aware+life10"
HEADLINE_DISTANCE = 200.0


def episode_frames(
    missions: int, every: int, seed: int, first: int = 0, n_uavs: int = 4
) -> list[np.ndarray]:
    """Frames of the first ``missions`` missions of a seeded ``maintenance`` episode flown by
    :data:`POLICY`: after mission ``first`` (0: after reset) and every ``every``-th after it."""
    env = uav_fleet_v1.parallel_env(scenario="maintenance", n_uavs=n_uavs, render_mode="rgb_array")
    env.reset(seed=seed)
    policy = make_fleet_policy(POLICY)
    policy.reset(1, n_uavs)
    frames = [env.render()] if first == 0 else []
    index = {a: i for i, a in enumerate(env.possible_agents)}
    for mission in range(1, missions + 1):
        if not env.agents:
            break
        shares, maintain = policy.act(AvailabilityObservation.of(env.sim))
        env.step({
            a: np.array([shares[0, index[a]], float(maintain[0, index[a]])], np.float32)
            for a in env.agents
        })  # fmt: skip
        if mission >= first and (mission - first) % every == 0:
            frames.append(env.render())
    env.close()
    return frames


def write_gif(path: Path, frames: list[np.ndarray], fps: int) -> None:
    """``frames`` as a looping GIF through :func:`write_file` (Pillow, shipped with matplotlib)."""
    from PIL import Image

    images = [Image.fromarray(f).quantize(colors=128) for f in frames]

    def save(f) -> None:
        buffer = io.BytesIO()  # Pillow seeks in the file it writes
        images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0, optimize=True)  # fmt: skip
        f.write(buffer.getvalue())

    write_file(path, save)


def headline_figure(results: Path) -> Figure:
    """Missions per episode of each baseline at each fleet size of ``results`` (a
    ``baselines.evaluate`` JSON), max distance 200, with 95 % CI bars."""
    try:
        doc = json.loads(results.read_text())
        rows = [r for r in doc["results"] if r["max_distance"] == HEADLINE_DISTANCE]
        policies = list(dict.fromkeys(r["policy"] for r in rows))
        sizes = sorted({r["n_uavs"] for r in rows})
        cell = {(r["policy"], r["n_uavs"]): r for r in rows}
        episodes = rows[0]["episodes"] if rows else 0
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{results}: not a baselines.evaluate result ({err!r})") from err
    if not rows:
        raise ValueError(f"{results} has no result at max_distance {HEADLINE_DISTANCE:g}")
    # one panel per fleet size, each on its own scale: the baselines differ by a few missions
    fig = Figure(figsize=(7.2, 2.4), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(sizes), sharey=True, squeeze=False)[0]
    y = np.arange(len(policies))[::-1]
    for ax, n in zip(axes, sizes, strict=True):
        for k, name in enumerate(policies):
            r = cell.get((name, n))
            if r is None:
                continue
            low, high = r["missions_ci95"]
            colour = "tab:grey" if r["privileged"] else "tab:blue"
            mean = r["missions_mean"]
            ax.errorbar(mean, y[k], xerr=[[mean - low], [high - mean]], fmt="o", color=colour,
                        capsize=3, ms=4)  # fmt: skip
        ax.set_title(f"{n} UAVs", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
        ax.tick_params(labelsize=7)
        ax.margins(x=0.15)
    names = [p + (" (privileged)" if any(cell[p, n]["privileged"] for n in sizes if (p, n) in cell)
                  else "") for p in policies]  # fmt: skip
    axes[0].set_yticks(y, names, fontsize=8)
    axes[len(axes) // 2].set_xlabel(
        f"successful missions per episode (uav_fleet_v0, max distance {HEADLINE_DISTANCE:g}; "
        f"mean, 95 % CI over {episodes} episodes)", fontsize=8,
    )  # fmt: skip
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--what", choices=("both", "animation", "headline"), default="both",
                        help="which picture to make (default: both)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=ROOT / "docs/img/uav_fleet_v1.gif",
                        help="the GIF (default: docs/img/uav_fleet_v1.gif)")  # fmt: skip
    parser.add_argument("--headline-out", type=Path, default=ROOT / "docs/img/headline.png",
                        help="the plot (default: docs/img/headline.png)")  # fmt: skip
    parser.add_argument("--results", type=Path, default=ROOT / "results/baselines.json",
                        help="the plot's baselines (default: results/baselines.json)")  # fmt: skip
    parser.add_argument("--missions", type=int, default=64,
                        help="missions of the episode flown (default: 64)")  # fmt: skip
    parser.add_argument("--first", type=int, default=36,
                        help="the first mission shown, 0: from reset (default: 36)")  # fmt: skip
    parser.add_argument("--every", type=int, default=1,
                        help="a frame every this many missions (default: 1)")  # fmt: skip
    parser.add_argument("--fps", type=int, default=4, help="frames per second (default: 4)")
    parser.add_argument("--seed", type=int, default=0, help="the episode's seed (default: 0)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing files")
    args = parser.parse_args(argv)
    for name in ("missions", "every", "fps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not 0 <= args.first <= args.missions:
        parser.error(f"--first must be in [0, --missions {args.missions}], got {args.first}")
    outputs = {"animation": [args.out], "headline": [args.headline_out]}
    outputs["both"] = outputs["animation"] + outputs["headline"]
    for path in outputs[args.what]:
        if problem := output_problem(path, args.overwrite):
            parser.error(problem)
    if args.what != "animation":
        try:
            fig = headline_figure(args.results)
        except ValueError as err:
            parser.error(str(err))
    if args.what != "headline":
        frames = episode_frames(args.missions, args.every, args.seed, args.first)
        write_gif(args.out, frames, args.fps)
        print(f"wrote {args.out} ({len(frames)} frames)")
    if args.what != "animation":
        write_file(args.headline_out, lambda f: fig.savefig(f, format="png"))
        print(f"wrote {args.headline_out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
