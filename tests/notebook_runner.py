"""Execute a repository notebook in a kernel, as a user would, and hand back its outputs."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]


def run_notebook(path: Path, env: dict[str, str], timeout: int = 120) -> list[Any]:
    """Run every cell of ``path`` from the repository root with ``env`` set; returns the code
    cells' outputs. Fails the test on any error output; skips without nbformat/nbclient."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    # The kernel inherits the environment: make the repository importable from it.
    python_path = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    changes = {**env, "PYTHONPATH": python_path}
    before = {k: os.environ.get(k) for k in changes}
    os.environ.update(changes)
    try:
        nb = nbformat.read(path, as_version=4)
        nbclient.NotebookClient(
            nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": REPO}}
        ).execute()
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    errors = [o for o in outputs if o.output_type == "error"]
    assert not errors, errors
    return outputs


def assert_committed_without_outputs(path: Path) -> None:
    """Notebooks ship stripped: outputs belong to a run, not to the repository."""
    nbformat = pytest.importorskip("nbformat")
    code = [c for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code"]
    assert code, f"{path.name} has no code cells"
    assert all(not c.outputs and c.execution_count is None for c in code), "strip the outputs"
