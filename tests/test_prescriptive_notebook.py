"""The uav_fleet_v1 prescriptive notebook (demand and forecast, maintenance visits against the
regimes, the cost breakdown next to the bound) runs end to end on a few episodes and ships
stripped."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest
from notebook_runner import assert_committed_without_outputs, run_notebook

from baselines.registry import default_policies

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "prescriptive_comparison.ipynb"
EPISODES = 8
"""Paired episodes per fleet size in the test run: enough to fill every table and plot."""
TIMEOUT_SECONDS = 90
"""Per cell (nbclient's timeout); the whole notebook runs in well under a minute at 8 episodes."""


def test_notebook_is_committed_without_outputs():
    assert_committed_without_outputs(NOTEBOOK)


def test_notebook_episode_count_is_a_top_cell_parameter():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first_code = next(c for c in nb.cells if c.cell_type == "code")
    assert "EPISODES" in first_code.source
    assert "PRESCRIPTIVE_NOTEBOOK_EPISODES" in first_code.source


def table_rows(markdown: str) -> dict[str, list[str]]:
    """``{policy: cells after the name}`` of a markdown table whose rows start with `name`."""
    rows = {}
    for line in markdown.splitlines():
        m = re.match(r"^\| `([^`]+)` \|(.*)\|$", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in m.group(2).split("|")]
    return rows


@pytest.mark.notebook
def test_notebook_executes():
    env = {"PRESCRIPTIVE_NOTEBOOK_EPISODES": str(EPISODES)}
    outputs = run_notebook(NOTEBOOK, env, timeout=TIMEOUT_SECONDS)
    tables = [str(o["data"]["text/markdown"]) for o in outputs
              if "text/markdown" in o.get("data", {})]  # fmt: skip
    by_title = {t.split("\n", 1)[0]: t for t in tables}
    # 1. the demand: the noisy forecast is off, the exact one is not
    assert any("the noisy forecast's entries are off by" in t and "the exact one by 0" in t
               for t in tables)  # fmt: skip
    # 2. the visits and failures of equal+rtf, the best rule, the planner and its oracle
    (events,) = [t for t in tables if "| visits / episode | visits in surges |" in t]
    assert f"{EPISODES} episodes" in events and "of the missions are surge missions" in events
    shown = table_rows(events)
    assert len(shown) == 4 and next(iter(shown)) == "equal+rtf", list(shown)
    assert shown["equal+rtf"][:2] == ["0.0", "–"]  # run to failure: no visit
    assert any(p.startswith("lookahead+margin") for p in shown)
    assert any(p.startswith("oracle_lookahead+margin") for p in shown)
    # 3. the cost breakdown at 8 UAVs: every default policy and the bound, scores 0 and 1 at
    # the ends of the scale, the bound losing no distance and paying no repair
    (costs,) = [t for title, t in by_title.items() if title.startswith("**prescriptive, 8 UAVs**")]
    assert f"{EPISODES} episodes" in costs and "| distance lost | repair | maintenance |" in costs
    rows = table_rows(costs)
    assert set(default_policies("prescriptive", True)) <= set(rows)
    assert len(rows) >= len(default_policies("prescriptive", True))
    assert rows["equal+rtf"][-1] == "0.00" and rows["bound"][-1] == "1.00"
    assert rows["bound"][:3] == ["yes", "0", "0"], rows["bound"]
    assert re.fullmatch(r"\d+ \[\d+, \d+\]", rows["bound"][4]), rows["bound"]
    # ... and at every fleet size
    (sizes,) = [t for t in tables if "| cost (4 UAVs) | score (4 UAVs) | cost (8 UAVs) |" in t]
    assert "| cost (12 UAVs) | score (12 UAVs) |" in sizes
    assert set(table_rows(sizes)) == set(rows)
    assert all(len(cells) == 6 for cells in table_rows(sizes).values())
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 3, f"expected the demand, events and cost plots, got {len(images)}"
