"""The allocator comparison notebook runs end to end on the committed checkpoints."""

from __future__ import annotations

from pathlib import Path

import pytest
from notebook_runner import assert_committed_without_outputs, run_notebook

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "allocator_comparison.ipynb"
EPISODES = 6
TIMEOUT_SECONDS = 300


def test_notebook_is_committed_without_outputs():
    assert_committed_without_outputs(NOTEBOOK)


@pytest.mark.notebook
def test_notebook_executes():
    env = {"ALLOCATOR_NOTEBOOK_EPISODES": str(EPISODES)}
    outputs = run_notebook(NOTEBOOK, env, timeout=TIMEOUT_SECONDS)
    text = "".join(str(o.get("data", {}).get("text/markdown", "")) for o in outputs)
    assert "| 12 | 200 |" in text and "allocator (residual) − wear_aware" in text
    assert "| 12 | 95% |" in text  # the critic-resolution table
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2, (
        f"expected the difference plot and the training curves, got {len(images)}"
    )
