"""What a fresh clone has: every file the notebooks read is in git, not only on the machine that
made it (issue 15: ``.gitignore``'s ``runs/`` also ignored ``results/simplex/runs/``, so the
simplex notebook's CSVs were never committed and the notebook failed on a clone), and no committed
text file carries an absolute path of the machine that wrote it."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import nbformat
import pytest

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"


def git(*args: str, check: bool = True) -> list[str]:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git clone: nothing to compare with what a clone has")
    done = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=check)
    return done.stdout.splitlines()


def in_git() -> set[str]:
    """Files a clone gets: tracked ones, and new ones that are not ignored (to be committed
    with the change that made them; a fresh clone, as in CI, has only the tracked ones)."""
    return set(git("ls-files", "--cached", "--others", "--exclude-standard"))


def simplex_files() -> list[str]:
    from allocator.experiments.simplex_regression import RUNS_DIR, RunSpec

    summary = json.loads((REPO / "results" / "simplex" / "summary.json").read_text())
    runs = [f"results/simplex/{RUNS_DIR}/{RunSpec(r['policy'], r['lr'], r['seed']).name}.csv"
            for r in summary["runs"]]  # fmt: skip
    return ["results/simplex/summary.json", *runs]


def allocator_comparison_files() -> list[str]:
    checkpoints = [f"allocator/pretrained/uav_fleet_v0-n{n}{kind}.pt"
                   for n in (4, 8, 12) for kind in ("", "-direct")]  # fmt: skip
    critic = [f"results/critic_resolution-n{n}.json" for n in (4, 8, 12)]
    return [*checkpoints, *critic, "results/training_curves.png"]


READS = {
    "simplex_regression.ipynb": simplex_files,
    "allocator_comparison.ipynb": allocator_comparison_files,
    "baseline_comparison.ipynb": list,  # computes everything it shows
    "availability_comparison.ipynb": list,  # computes everything it shows
    "prescriptive_comparison.ipynb": list,  # computes everything it shows
}
"""The committed files each notebook reads."""


def test_every_notebook_is_listed():
    assert {p.name for p in NOTEBOOKS.glob("*.ipynb")} == set(READS)


@pytest.mark.parametrize("notebook", sorted(READS))
def test_the_files_a_notebook_reads_are_in_git(notebook):
    files = READS[notebook]()
    source = "\n".join(c.source for c in nbformat.read(NOTEBOOKS / notebook, as_version=4).cells)
    for directory in {str(Path(f).parent) for f in files}:  # the list is about this notebook
        assert Path(directory).parts[0] in source, (notebook, directory)
    missing = sorted(set(files) - in_git())
    assert not missing, (
        f"{notebook} reads files a clone does not have (ignored or not committed): {missing[:5]}"
    )


def test_results_runs_are_not_ignored():
    """Only the top-level runs/ (training runs) is ignored, not results/simplex/runs/."""
    probe = ["results/simplex/runs/x.csv", "runs/x/last.pt"]
    ignored = git("check-ignore", "--no-index", *probe, check=False)  # exit 1: none ignored
    assert ignored == ["runs/x/last.pt"]


ABSOLUTE = re.compile(r"(?<![\w.~-])/(work|tmp|home|root|Users)/")


def test_no_committed_text_names_an_absolute_path_of_a_machine():
    """Results, docs and code name run directories relatively (``runs/grid4/...``); tests that
    build temporary paths at run time are not text about a machine."""
    offenders = []
    for name in sorted(in_git()):
        path = REPO / name
        if name.startswith("tests/") or not path.is_file() or path.suffix in {".pt", ".png"}:
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        offenders += [f"{name}:{i}" for i, line in enumerate(text.splitlines(), 1)
                      if ABSOLUTE.search(line)]  # fmt: skip
    assert not offenders, offenders


def test_every_install_line_works_on_a_clone():
    """The package is not on the index: ``pip install "uav-fleet-rl[sb3]"`` would install
    whoever registered that name. Every install line of the docs and every message says
    ``pip install -e ".[extra]"`` (from the root of a clone) instead."""
    from_index = re.compile(r"pip install [^\n]*uav-fleet-rl")
    offenders = []
    for name in sorted(in_git()):
        path = REPO / name
        if name == "tests/test_committed_files.py" or path.suffix not in {".py", ".md", ".sh"}:
            continue
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if from_index.search(line):
                offenders.append(f"{name}:{i}: {line.strip()}")
    assert not offenders, offenders
    extras = re.findall(r"^(\w+) = \[", (REPO / "pyproject.toml").read_text().split(
        "[project.optional-dependencies]")[1].split("\n[")[0], re.M)  # fmt: skip
    assert {"sb3", "torchrl", "ray"} <= set(extras)
