"""The figures of ``baselines.plots`` (the notebook's and ``baselines.evaluate --plots``'):
legends off the data, health-trace titles that say what the trace shows."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from baselines import plots
from baselines.harness import HealthTrace, evaluate, trace_episode
from baselines.plots import crossing_titles, plot_failure_shares, plot_health_trace
from baselines.registry import make_policy

POLICIES = ("equal", "proportional", "wear_aware")
NAMES = ("hover_bearing_1", "hover_coil_1", "pusher_coil")


@pytest.fixture(scope="module")
def results():
    return [evaluate(list(POLICIES), n, 200.0, episodes=4, seed=0) for n in (2, 4, 3)]


def trace(policy: str, n_uavs: int, episode: int = 0, **kwargs) -> HealthTrace:
    return trace_episode(make_policy(policy), n_uavs, 200.0, seed=0, episode=episode, **kwargs)


def crossed_uavs(tr: HealthTrace) -> list[int]:
    return [int(i) for i in np.flatnonzero((tr.health[-1] < 0).any(axis=1))]


def suptitle(fig: Figure) -> str:
    """The figure's title (and any other figure text), line breaks of the wrapping undone."""
    return " ".join(" ".join(t.get_text() for t in fig.texts).split())


def panel_titles(fig: Figure) -> list[str]:
    return [ax.get_title() for ax in fig.axes if ax.get_ylabel() == "health"]


def assert_legend_off_the_panels(fig: Figure, labels) -> None:
    """One figure legend, with ``labels``, inside the figure and clear of the figure's title and
    of every panel (its data area, ticks, tick labels and titles); no legend inside any axes."""
    assert all(ax.get_legend() is None for ax in fig.axes)
    assert len(fig.legends) == 1
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == list(labels)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = legend.get_window_extent(renderer)
    assert fig.bbox.containsx(box.x0) and fig.bbox.containsx(box.x1), "legend cut off"
    assert fig.bbox.containsy(box.y0) and fig.bbox.containsy(box.y1), "legend cut off"
    areas = [t.get_window_extent(renderer) for t in fig.texts]  # the figure's title
    for ax in fig.axes:
        if ax.get_visible():
            areas += [ax.bbox, ax.get_tightbbox(renderer)]
    for area in areas:
        overlap = Bbox.intersection(box, area)
        assert overlap is None or overlap.width * overlap.height == 0, f"{box} overlaps {area}"


# ------------------------------------------------------------------------------------------------
# legends


@pytest.mark.parametrize("panels", [1, 3])
def test_failure_shares_legend_is_below_the_bars(results, panels):
    fig = plot_failure_shares(results[:panels])
    bars = [p for ax in fig.axes for p in ax.patches]
    assert len(bars) == panels * len(POLICIES) * len(results[0].component_names)
    assert_legend_off_the_panels(fig, POLICIES)


@pytest.mark.parametrize("n_uavs", [1, 4])
def test_health_trace_legend_is_below_the_curves(n_uavs):
    tr = trace("wear_aware", n_uavs)
    assert_legend_off_the_panels(plot_health_trace(tr, "t"), tr.component_names)


def test_save_all_draws_the_same_figures(results, tmp_path, monkeypatch):
    """``baselines.evaluate --plots`` writes through save_all: the figures it writes are these."""
    figures = {}
    monkeypatch.setattr(
        plots, "write_file", lambda path, write: figures.update({path.name: write.func.__self__})
    )
    plots.save_all(results[1:2], tmp_path)
    assert_legend_off_the_panels(figures["first_failures.png"], POLICIES)
    health = figures["health_trace.png"]
    assert_legend_off_the_panels(health, trace("wear_aware", 4).component_names)
    assert "crossed 0" in suptitle(health) and "(failed first)" not in suptitle(health)


# ------------------------------------------------------------------------------------------------
# health-trace titles, on real episodes


def test_title_when_every_uav_crosses_0_in_the_last_mission():
    tr = trace("wear_aware", 4)  # the notebook's episode
    assert crossed_uavs(tr) == [0, 1, 2, 3], "precondition: a balanced fleet failing together"
    first, name, last = tr.failed_uav, tr.component_names[tr.failed_component], tr.missions
    fig = plot_health_trace(tr, "wear_aware, N = 4")
    assert suptitle(fig) == (
        f"wear_aware, N = 4 all 4 UAVs crossed 0 in mission {last}, the last; "
        f"UAV {first}'s {name} crossed first and ended the episode"
    )
    titles = panel_titles(fig)
    assert titles[first] == f"UAV {first}: {name} crossed 0 first"
    assert all(
        t == f"UAV {i}: also crossed 0 in mission {last}"
        for i, t in enumerate(titles)
        if i != first
    )
    assert not any("failed first" in t for t in titles)


def test_title_when_some_uavs_cross_0():
    tr = trace("proportional", 4)
    crossed = crossed_uavs(tr)
    assert 1 < len(crossed) < 4, "precondition: several, not all, UAVs crossed 0"
    fig = plot_health_trace(tr)
    listed = ", ".join(map(str, crossed[:-1])) + f" and {crossed[-1]}"
    assert f"UAVs {listed} crossed 0 in mission {tr.missions}, the last" in suptitle(fig)
    assert suptitle(fig).startswith(f"Health trajectories, {tr.missions} missions")
    for i, t in enumerate(panel_titles(fig)):
        if i == tr.failed_uav:
            assert t == f"UAV {i}: {tr.component_names[tr.failed_component]} crossed 0 first"
        elif i in crossed:
            assert t == f"UAV {i}: also crossed 0 in mission {tr.missions}"
        else:
            assert t == f"UAV {i}"


def test_title_when_one_uav_crosses_0():
    tr = trace("equal", 4)
    assert crossed_uavs(tr) == [tr.failed_uav], "precondition: only one UAV crossed 0"
    assert (tr.health[-1] < 0).sum() == 1, "precondition: only one component crossed 0"
    name = tr.component_names[tr.failed_component]
    fig = plot_health_trace(tr, "equal")
    assert suptitle(fig) == (
        f"equal only UAV {tr.failed_uav}'s {name} crossed 0, in mission {tr.missions}, "
        "and ended the episode"
    )
    titles = panel_titles(fig)
    assert titles[tr.failed_uav] == f"UAV {tr.failed_uav}: {name} crossed 0"
    assert all(t == f"UAV {i}" for i, t in enumerate(titles) if i != tr.failed_uav)


def test_title_names_the_envs_first_failure_not_the_lowest_health():
    """The env orders the last mission's crossings on its timeline (hover legs first): the
    component that ended the episode need not be the one that ends lowest."""
    tr = trace("wear_aware", 3)
    r = evaluate(["wear_aware"], 3, 200.0, episodes=1, seed=0).metrics["wear_aware"]
    assert (tr.failed_uav, tr.failed_component) == (r.failed_uav[0], r.failed_component[0])
    lowest = np.unravel_index(tr.health[-1].argmin(), tr.health[-1].shape)
    assert lowest != (tr.failed_uav, tr.failed_component), "precondition: they differ here"
    summary, titles = crossing_titles(tr)
    name = tr.component_names[tr.failed_component]
    assert f"UAV {tr.failed_uav}'s {name} crossed first" in summary
    assert titles[tr.failed_uav] == f"UAV {tr.failed_uav}: {name} crossed 0 first"
    assert tr.component_names[lowest[1]] not in titles[lowest[0]]


def test_title_of_a_truncated_episode():
    tr = trace("equal", 4, max_cycles=5)
    assert tr.failed_uav == -1 and not (tr.health < 0).any()
    fig = plot_health_trace(tr, "cut")
    assert suptitle(fig) == "cut no component crossed 0 in 5 missions (truncated)"
    assert panel_titles(fig) == [f"UAV {i}" for i in range(4)]


# ------------------------------------------------------------------------------------------------
# health-trace titles, on small arrays


def small_trace(last_health, failed_uav: int, failed_component: int) -> HealthTrace:
    """Two missions of a fleet: full health, then ``last_health`` (N, 3)."""
    last = np.asarray(last_health, dtype=float)
    return HealthTrace(
        health=np.stack([np.ones_like(last), np.full_like(last, 0.5), last]),
        allocation=np.full((2, last.shape[0]), 1 / last.shape[0]),
        failed_uav=failed_uav,
        failed_component=failed_component,
        component_names=NAMES,
    )


def test_small_all_uavs_cross():
    summary, titles = crossing_titles(small_trace([[-0.1, 0.2, 0.3], [0.4, -0.2, 0.1]], 1, 1))
    assert summary == (
        "all 2 UAVs crossed 0 in mission 2, the last; "
        "UAV 1's hover_coil_1 crossed first and ended the episode"
    )
    assert titles == ["UAV 0: also crossed 0 in mission 2", "UAV 1: hover_coil_1 crossed 0 first"]


def test_small_two_of_three_uavs_cross():
    tr = small_trace([[0.1, 0.2, 0.3], [-0.1, 0.2, 0.1], [0.3, 0.2, -0.01]], 2, 2)
    summary, titles = crossing_titles(tr)
    assert summary.startswith("UAVs 1 and 2 crossed 0 in mission 2, the last; ")
    assert summary.endswith("UAV 2's pusher_coil crossed first and ended the episode")
    assert titles == [
        "UAV 0",
        "UAV 1: also crossed 0 in mission 2",
        "UAV 2: pusher_coil crossed 0 first",
    ]


def test_small_one_uav_several_components_cross():
    summary, titles = crossing_titles(small_trace([[0.1, 0.2, 0.3], [-0.3, 0.2, -0.1]], 1, 2))
    assert summary == (
        "only UAV 1 crossed 0, in mission 2: 2 of its components; "
        "its pusher_coil crossed first and ended the episode"
    )
    assert titles == ["UAV 0", "UAV 1: pusher_coil crossed 0 first"]


def test_small_single_uav_fleet():
    summary, titles = crossing_titles(small_trace([[0.1, -0.2, 0.3]], 0, 1))
    assert summary == "UAV 0's hover_coil_1 crossed 0, in mission 2, and ended the episode"
    assert titles == ["UAV 0: hover_coil_1 crossed 0"]
