"""The baseline comparison notebook runs end to end (small episode count) and ships stripped."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from notebook_runner import assert_committed_without_outputs, run_notebook

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "baseline_comparison.ipynb"
EPISODES = 8
"""Paired episodes per configuration in the test run: enough to fill every table and plot."""
TIMEOUT_SECONDS = 120


def test_notebook_is_committed_without_outputs():
    assert_committed_without_outputs(NOTEBOOK)


def test_notebook_episode_count_is_a_top_cell_parameter():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    first_code = next(c for c in nb.cells if c.cell_type == "code")
    assert "EPISODES" in first_code.source and "BASELINE_NOTEBOOK_EPISODES" in first_code.source


@pytest.mark.notebook
def test_notebook_executes():
    env = {"BASELINE_NOTEBOOK_EPISODES": str(EPISODES)}
    outputs = run_notebook(NOTEBOOK, env, timeout=TIMEOUT_SECONDS)
    text = "".join(str(o.get("data", {}).get("text/markdown", "")) for o in outputs)
    assert "| 4 | 200 |" in text and "wear_aware − proportional" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 3, f"expected 3 figures, got {len(images)}"
