"""benchmarks/bench_env.py --against: the side-by-side with another tree of this repository."""

from __future__ import annotations

import importlib.util
import math
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("bench_env", ROOT / "benchmarks" / "bench_env.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _in_git() -> bool:
    done = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True)
    return done.returncode == 0


@pytest.mark.skipif(not _in_git(), reason="needs the git repository")
def test_a_revision_is_timed_on_its_own_package(tmp_path):
    bench = _bench()
    tree = bench.export_tree("HEAD", str(tmp_path))
    assert (tree / "uav_fleet_env" / "__init__.py").is_file()
    # The child asserts that it imported the tree's package, not the installed one.
    seconds = bench.time_in(tree, "1 / parallel_env_rate(4, 20)")
    assert 0 < seconds < 1
    # An expression that tree cannot evaluate is NaN (a path it does not have), not a crash.
    assert math.isnan(bench.time_in(tree, "no_such_path()"))


@pytest.mark.skipif(not _in_git(), reason="needs the git repository")
def test_an_unknown_revision_is_refused_by_name(tmp_path):
    bench = _bench()
    with pytest.raises(SystemExit, match="no-such-revision"):
        bench.export_tree("no-such-revision", str(tmp_path))


def test_every_path_names_a_function_of_the_script():
    bench = _bench()
    for name, expression in bench.AGAINST_PATHS.items():
        function = expression.split("/ ", 1)[1].split("(", 1)[0]
        assert callable(getattr(bench, function)), name


def test_every_counted_path_names_a_function_of_the_script():
    bench = _bench()
    for name, (expression, short, long) in bench.INSTRUCTION_PATHS.items():
        function = expression.split("(", 1)[0]
        assert callable(getattr(bench, function)), name
        assert 0 < short < long, name
        assert "{m}" in expression, name


def test_instructions_without_a_revision_is_refused(monkeypatch, capsys):
    bench = _bench()
    monkeypatch.setattr("sys.argv", ["bench_env.py", "--instructions"])
    with pytest.raises(SystemExit):
        bench.main()
    assert "give --against REV" in capsys.readouterr().err
