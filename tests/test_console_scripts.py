"""The console entry points of pyproject.toml (``uav-fleet-train``, ``uav-fleet-evaluate``,
``uav-fleet-baselines``) and the ``notebooks`` extra."""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

PYPROJECT = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
SCRIPTS = {
    "uav-fleet-train": "allocator.train:main",
    "uav-fleet-evaluate": "allocator.evaluate:main",
    "uav-fleet-baselines": "baselines.evaluate:main",
}


def test_pyproject_declares_the_scripts_and_they_point_at_main():
    assert PYPROJECT["project"]["scripts"] == SCRIPTS
    for target in SCRIPTS.values():
        module, name = target.split(":")
        assert callable(getattr(importlib.import_module(module), name))


def test_the_notebooks_extra_has_a_jupyter_frontend_and_a_kernel():
    extra = " ".join(PYPROJECT["project"]["optional-dependencies"]["notebooks"])
    assert "jupyterlab" in extra and "ipykernel" in extra and "matplotlib" in extra


def test_the_pretrained_checkpoints_are_package_data():
    data = PYPROJECT["tool"]["setuptools"]["package-data"]["allocator.pretrained"]
    assert "*.pt" in data and "*.md" in data


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_installed_script_prints_its_help(script, tmp_path):
    exe = shutil.which(script)
    if exe is None:
        pytest.skip(f"{script} is not installed: pip install -e . (again after a pyproject change)")
    done = subprocess.run(
        [exe, "--help"], capture_output=True, text=True, cwd=tmp_path, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith(f"usage: {script} "), done.stdout[:200]  # its own name
    assert "--out" in done.stdout


@pytest.mark.parametrize(
    ("module", "prog"),
    [("allocator.train", "python allocator/train.py"),
     ("allocator.evaluate", "python -m allocator.evaluate"),
     ("baselines.evaluate", "python -m baselines.evaluate")],
)  # fmt: skip
def test_module_help_names_the_documented_command(module, prog, tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", module, "--help"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith(f"usage: {prog} ")
