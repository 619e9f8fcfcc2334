"""The uav_fleet_v1 availability notebook runs end to end (small episode count) and ships
stripped."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from notebook_runner import assert_committed_without_outputs, run_notebook

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "availability_comparison.ipynb"
EPISODES = 8
"""Paired episodes per configuration in the test run: enough to fill every table and plot."""
TIMEOUT_SECONDS = 60


def test_notebook_is_committed_without_outputs():
    assert_committed_without_outputs(NOTEBOOK)


def test_notebook_episode_count_is_a_top_cell_parameter():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first_code = next(c for c in nb.cells if c.cell_type == "code")
    assert "EPISODES" in first_code.source and "AVAILABILITY_NOTEBOOK_EPISODES" in first_code.source


@pytest.mark.notebook
def test_notebook_executes():
    env = {"AVAILABILITY_NOTEBOOK_EPISODES": str(EPISODES)}
    outputs = run_notebook(NOTEBOOK, env, timeout=TIMEOUT_SECONDS)
    text = "".join(str(o.get("data", {}).get("text/markdown", "")) for o in outputs)
    # the returns tables of both scenarios, at both fleet sizes
    assert "**maintenance**" in text and "**repair**" in text
    assert text.count("| 4 | 200 |") == 2 and text.count("| 8 | 200 |") == 2
    assert f"{EPISODES} episodes" in text
    # the paired differences, the event totals and the first-failure table
    assert "best − equal+rtf" in text and "| maintenance | 8 |" in text and "| repair | 4 |" in text
    assert "| `wear_aware+life10` |" in text and "maintenance starts (8 UAVs)" in text
    assert "| hover bearing | hover coil | pusher bearing | pusher coil | no failure |" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2, f"expected the availability and the events plots, got {len(images)}"
