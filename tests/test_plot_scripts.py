"""The training-curve figures (issue 28) are readable at a glance, on small synthetic run
directories laid out as ``allocator/train.py`` writes them: one line per policy family whose
y-range the warm-up does not set (scripts/plot_training_curves.py), and set-allocator panels whose
y-range neither one seed's dip nor the untrained start sets, what lies beyond it drawn at the
edge and annotated (scripts/plot_set_curves.py)."""

from __future__ import annotations

import csv
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from script_modules import load_script

from allocator.run_directory import RUN_FORMAT
from allocator.train import TrainConfig
from uav_fleet_env.checks import RENAMED

REPO = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def training_curves():
    return load_script("plot_training_curves")


@pytest.fixture(scope="module")
def set_curves():
    return load_script("plot_set_curves")


def write_config(run: Path, n_uavs: int, sizes: list[int] | None = None, **changes) -> None:
    """``run/config.json`` as ``RunDirectory.create`` writes it, from today's ``TrainConfig``."""
    cfg = TrainConfig().to_dict()
    cfg["sac"]["policy"] = changes.pop("policy", cfg["sac"]["policy"])
    cfg["features"]["action"] = changes.pop("action", cfg["features"]["action"])
    cfg["n_uavs"], cfg["n_uavs_list"], cfg["features"]["n_uavs"] = n_uavs, sizes, n_uavs
    cfg.update(changes)
    run.mkdir(parents=True)
    meta = {"format": RUN_FORMAT, "config": cfg, "command": "test", "version": "test"}
    (run / "config.json").write_text(json.dumps(meta, indent=2) + "\n")


def as_before_the_rename(run: Path) -> None:
    """Rewrite ``run/config.json`` as format 4 wrote it: the fleet size under its old names."""
    meta = json.loads((run / "config.json").read_text())
    old = {new: old for old, new in RENAMED.items() if old.startswith("fleet")}
    meta["config"] = {old.get(k, k): v for k, v in meta["config"].items()}
    meta["format"] = "uav-fleet-rl/run/4"
    (run / "config.json").write_text(json.dumps(meta, indent=2) + "\n")


def write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(rows)


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


# --- scripts/plot_training_curves.py --------------------------------------------------------

FAMILIES = ("dirichlet", "gaussian-softmax", "logistic-normal")
TOTAL = 2000
WARMUP = 200


def episodes(rng: np.random.Generator, level: float, warmup_level: float) -> list[list]:
    """Episodes of 8 fleets ending every ~10 steps, the warm-up ones far below the rest."""
    rows = []
    for step in range(5, TOTAL + 1, 5):
        for _ in range(2):
            m = rng.normal(warmup_level if step < WARMUP else level, 1.0)
            rows.append([step, len(rows) + 1, -m, round(m)])
    return rows


@pytest.fixture(scope="module")
def allocator_runs(tmp_path_factory):
    """3 families x 3 seeds at 4 UAVs (the panel that piled 9 series into one band) and one
    family at 8, residual; one family at 4 UAVs, direct."""
    root = tmp_path_factory.mktemp("allocators")
    rng = np.random.default_rng(0)
    specs = [("residual", 4, f, s) for f in FAMILIES for s in range(3)]
    specs += [("residual", 8, "dirichlet", s) for s in range(3)]
    specs += [("direct", 4, "dirichlet", s) for s in range(2)]
    for action, n, family, seed in specs:
        run = root / f"{action}-n{n}-{family}-s{seed}"
        write_config(run, n, seed=seed, total_steps=TOTAL, warmup_steps=WARMUP, actor_delay=300,
                     policy=family, action=action)  # fmt: skip
        level = 12.5 * n + FAMILIES.index(family)
        write_csv(run / "episodes.csv", ["step", "episode", "return", "missions"],
                  episodes(rng, level, warmup_level=2.0))  # fmt: skip
    return root


def panel_axes(fig):
    """The visible panels by the first line of their title."""
    return {ax.get_title().split("\n")[0]: ax for ax in fig.axes if ax.get_visible()}


def test_training_curves_main_writes_a_png(training_curves, allocator_runs, tmp_path, capsys):
    out = tmp_path / "curves.png"
    assert training_curves.main([str(allocator_runs), "--out", str(out)]) == 0
    width, height = png_size(out)
    assert width > 800 and height > 500  # two panels wide
    assert str(out) in capsys.readouterr().out


def test_training_curves_one_line_and_colour_per_family(training_curves, allocator_runs):
    fig = training_curves.figure(training_curves.read_panels(allocator_runs))
    axes = panel_axes(fig)
    assert set(axes) == {
        "4 UAVs, residual actions on wear_aware_tuned",
        "8 UAVs, residual actions on wear_aware_tuned",
        "4 UAVs, direct actions",
    }
    crowded = axes["4 UAVs, residual actions on wear_aware_tuned"]
    assert len(crowded.get_lines()) == len(FAMILIES)  # a median per family, not one per seed
    assert "3 seeds per family" in crowded.get_title()
    # one legend for the figure, one entry per family, none inside the panels
    assert all(ax.get_legend() is None for ax in fig.axes)
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert [label for label in labels if label in FAMILIES] == list(FAMILIES)
    # the Dirichlet has the same colour in every panel
    colours = {ax.get_lines()[0].get_color() for ax in axes.values()}
    assert len(colours) == 1


def test_training_curves_y_range_is_not_set_by_the_warm_up(training_curves, allocator_runs):
    fig = training_curves.figure(training_curves.read_panels(allocator_runs))
    crowded = panel_axes(fig)["4 UAVs, residual actions on wear_aware_tuned"]
    lo, hi = crowded.get_ylim()
    assert 45 < lo < 50 and 52 < hi < 56, (lo, hi)  # the families at 50-52; the warm-up at 2
    median = crowded.get_lines()[0].get_ydata()
    assert np.nanmin(median) < lo  # the warm-up is drawn, below the axis


def test_training_curves_median_and_band_over_seeds(training_curves):
    edges = np.array([0.0, 10.0, 20.0])
    runs = [training_curves.Run("dirichlet", s, np.array([1, 2, 11, 12] * 5), np.full(20, v))
            for s, v in enumerate([1.0, 5.0, 2.0])]  # fmt: skip
    median, low, high = training_curves.family_curve(runs, edges)
    assert median.tolist() == [2.0, 2.0] and low.tolist() == [1.0, 1.0]
    assert high.tolist() == [5.0, 5.0]


# --- scripts/plot_set_curves.py -------------------------------------------------------------

SET_STEPS = [2000, 4000, 6000, 8000, 10000, 12000, 14000, 15000]
"""Evaluations of runs/set-gs15's runs; the first is the critic burn-in's (left out)."""


def write_set_runs(root: Path, env: str, values) -> None:
    """Five seeds' eval.csv; ``values(seed, n, step)`` the difference to the baseline."""
    v1 = env == "uav_fleet_v1"
    steps = [1500, 3000, 4500, 6000, 7500, 9000] if v1 else SET_STEPS
    for seed in range(5):
        run = root / f"s{seed}"
        write_config(run, 12, [4, 8, 12], env=env, arch="set", seed=seed, warmup_steps=1000,
                     actor_delay=1000 if v1 else 2000, updates_per_step=1)  # fmt: skip
        header = ["step"] + [f"n{n}_{k}" for n in (4, 8, 12) for k in ("diff_mean", "diff_ci95_lo")]
        rows = [[t] + [x for n in (4, 8, 12) for x in (values(seed, n, t), values(seed, n, t) - 1)]
                for t in steps]  # fmt: skip
        write_csv(run / "eval.csv", header, rows)


def gs15_shape(seed: int, n: int, step: int) -> float:
    """Seeds at +1..+2 by the end, seed 0's single dip at step 6000 (-33 at N = 12)."""
    if seed == 0 and step == 6000:
        return {4: -3.07, 8: -15.2, 12: -33.4}[n]
    return (1.0 + 0.2 * seed) * min(1.0, step / 8000)


def v1_shape(seed: int, n: int, step: int) -> float:
    """The untrained start near -60000, then the seeds end near 0 (-3000 to -500)."""
    return -60_000.0 + 1000 * seed if step <= 4500 else -3000.0 + 600 * seed


@pytest.fixture(scope="module")
def set_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("set")
    write_set_runs(root / "set-gs15", "uav_fleet_v0", gs15_shape)
    write_set_runs(root / "v1", "uav_fleet_v1", v1_shape)
    return root


def test_set_curves_main_writes_a_png(set_curves, set_runs, tmp_path):
    out = tmp_path / "set.png"
    assert (
        set_curves.main([str(set_runs / "set-gs15"), str(set_runs / "v1"), "--out", str(out)]) == 0
    )
    width, height = png_size(out)
    assert width > 1000 and height > 500


def annotations(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_one_seeds_dip_does_not_set_the_y_range_and_is_annotated(set_curves, set_runs):
    fig = set_curves.figure([set_curves.curves(set_runs / "set-gs15")])
    assert len(fig.axes) == 3
    for ax, dip in zip(fig.axes, ("−3.1", "−15", "−33"), strict=True):
        lo, hi = ax.get_ylim()
        assert -1 < lo <= 0 <= hi < 3, (ax.get_title(), lo, hi)  # the seeds' +1..+2 readable
        assert annotations(ax) == [f"seed 0: {dip}"], ax.get_title()
        # the median over the five seeds (not a seed) is the thick line
        median = max(ax.get_lines(), key=lambda line: line.get_linewidth())
        assert np.all(np.asarray(median.get_ydata()) >= 0)
    # the 0 line (the baseline) is kept
    assert any(np.all(np.asarray(line.get_ydata()) == 0) for line in fig.axes[0].get_lines())


def test_the_untrained_start_does_not_hide_where_the_curves_end(set_curves, set_runs):
    fig = set_curves.figure([set_curves.curves(set_runs / "v1")])
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        assert -4000 < lo < -3000 and 0 <= hi < 500, (lo, hi)
        # the burn-in evaluation (1500) is left out; 3000 and 4500 are beyond the axis
        assert annotations(ax) == ["5 seeds: −60k…−56k"] * 2
        edge = [line for line in ax.get_lines() if line.get_marker() == "v"]
        assert len(edge) == 10 and all(line.get_ydata()[0] == lo for line in edge)


def test_y_limits_keep_near_earlier_values_and_a_persistent_seed(set_curves):
    steps = np.array([1, 1, 1, 2, 2, 2, 3, 3, 3])
    values = np.array([-0.3, 0.1, -30.0, 0.5, 0.6, 0.7, 0.6, 0.8, 0.7])
    lo, hi = set_curves.y_limits(steps, values)
    assert -0.5 < lo < -0.3 and 0.8 < hi < 1.0  # -0.3 within reach, -30 not
    lo, _ = set_curves.y_limits(np.repeat([1, 2, 3], 3), [-9, 1, 2, -8, 1, 2, -9, 2, 2])
    assert lo < -9  # one seed far below all along is not an outlier of the later steps


def test_a_run_of_an_earlier_format_is_refused_by_name(set_curves, tmp_path, capsys):
    """Runs made before fleet_size and fleet_sizes became n_uavs and n_uavs_list (format 4)
    are refused, not guessed at: the plot names the file and the format."""
    write_set_runs(tmp_path / "set", "uav_fleet_v0", gs15_shape)
    for run in (tmp_path / "set").iterdir():
        as_before_the_rename(run)
    with pytest.raises(SystemExit):
        set_curves.main([str(tmp_path / "set"), "--out", str(tmp_path / "x.png")])
    assert "uav-fleet-rl/run/4" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
