"""The house as docs/development.md draws it ("The house"): the import graph of the package,
read from the source (every import, deferred ones inside functions included), has no circle;
the engine (``uav_fleet_env/core``, ``uav_fleet_env/batched``) imports none of the views; each
floor imports only the floors below it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("uav_fleet_env", "baselines", "allocator")
FLOORS = {"uav_fleet_env": 1, "baselines": 2, "allocator": 3, "benchmarks": 4, "scripts": 4}
ENGINE = ("uav_fleet_env.core", "uav_fleet_env.batched")
VIEWS = (
    "uav_fleet_env.parallel_env",
    "uav_fleet_env.uav_fleet_v0",
    "uav_fleet_env.uav_fleet_v1",
    "uav_fleet_env.allocation_env",
    "uav_fleet_env.maintained_allocation_env",
    "uav_fleet_env.simplex_regression",
    "uav_fleet_env.wrappers",
    "uav_fleet_env.integrations",
)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    found = {}
    for top in (*PACKAGES, "benchmarks"):
        for path in sorted((REPO / top).rglob("*.py")):
            found[module_name(path)] = path
    return found


def imports_of(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports (``from . import x`` resolved to a module if ``x``
    is one, else to the package)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                       for a in node.names]  # fmt: skip
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.add(target)
    return out


GRAPH = {n: imports_of(n, p, modules()) for n, p in modules().items()}


def test_the_import_graph_has_no_circle():
    # a package's __init__ re-exporting its modules is a face, not a room: leave its edges out
    graph = {n: {t for t in ts if not (n.startswith(t + ".") or t.startswith(n + "."))}
             for n, ts in GRAPH.items()}  # fmt: skip
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycle = [*stack[stack.index(nxt) :], nxt]
                pytest.fail("import circle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_the_engine_imports_no_view():
    offenders = [f"{n} -> {t}" for n, ts in GRAPH.items() if n.startswith(ENGINE)
                 for t in ts if t.startswith(VIEWS)]  # fmt: skip
    assert not offenders, offenders


def test_each_floor_imports_only_the_floors_below():
    offenders = [f"{n} -> {t}" for n, ts in GRAPH.items() for t in ts
                 if FLOORS[t.split(".")[0]] > FLOORS[n.split(".")[0]]]  # fmt: skip
    assert not offenders, offenders


def test_the_graph_sees_the_imports():
    """A check that reads nothing passes everything: the graph holds known edges."""
    assert "uav_fleet_env.checks" in GRAPH["uav_fleet_env.batched.fleets"]
    assert "baselines.availability" in GRAPH["baselines.planner"]
    assert "allocator.checkpoint_file" in GRAPH["allocator.sac"]
