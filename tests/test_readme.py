"""The README and docs/*.md say what the code does and what results/ holds.

- Their Python snippets run as written (those whose libraries are installed); a block whose
  first line is ``# not executed`` is shown only. The blocks of docs/integrations.md and
  docs/ray.md are cut from examples/ and the sweep CLI, which their own tests run.
- Every table row the scripts print from results/ appears in the README or a docs page, and every
  row of a table with those columns (or a subset of them) is one of those rows.
- The README is a front door: at most 200 lines. Every relative link points at a file that
  exists (and at one of its headings), no page cites a path outside the repository, and every
  command that rewrites a committed result says ``--overwrite``.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [README, *DOCS]
NOT_RUN_PAGES = {"integrations.md", "ray.md"}
"""Their snippets are cut from examples/ (tests/test_integrations.py) and the sweep CLI."""
NOT_EXECUTED = "# not executed"
MAX_README_LINES = 200


def _rel(page: Path) -> str:
    return page.relative_to(ROOT).as_posix()


def python_blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


SNIPPETS, SNIPPET_IDS = [], []
for _page in PAGES:
    if _page.name in NOT_RUN_PAGES:
        continue
    for _i, _code in enumerate(python_blocks(_page)):
        if not _code.lstrip().startswith(NOT_EXECUTED):
            SNIPPETS.append((_page, _code))
            SNIPPET_IDS.append(f"{_rel(_page)}-block{_i}")


@pytest.mark.parametrize(("page", "code"), SNIPPETS, ids=SNIPPET_IDS)
def test_snippet_runs(page, code, monkeypatch, tmp_path):
    for lib in ("stable_baselines3", "torchrl", "tianshou", "ray"):
        used = f"import {lib}" in code or f"from {lib}" in code
        if used and importlib.util.find_spec(lib) is None:
            pytest.skip(f"{lib} is not installed (see docs/integrations.md)")
    # Snippets that load the committed checkpoints run from the repository, like a user's
    # checkout; the others in a scratch directory.
    monkeypatch.chdir(ROOT if "allocator/pretrained/" in code else tmp_path)
    exec(compile(code, str(page), "exec"), {"__name__": "readme"})


def test_readme_has_snippets():
    assert len(python_blocks(README)) >= 2


def test_readme_is_a_front_door():
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_README_LINES, (
        f"README.md has {len(lines)} lines (at most {MAX_README_LINES}): move details to docs/"
    )


# --- tables against results/ ---------------------------------------------------------------


def split_row(line: str) -> tuple[str, ...]:
    return tuple(cell.strip() for cell in line.strip().strip("|").split("|"))


def markdown_tables(text: str) -> list[tuple[tuple[str, ...], list[str]]]:
    """Every markdown table of ``text``: (header cells, its body rows as written)."""
    tables, block = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            block.append(line)
            continue
        if len(block) >= 2 and re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", block[1].strip()):
            tables.append((split_row(block[0]), block[2:]))
        block = []
    return tables


def committed_tables(monkeypatch, capsys) -> str:
    """What the scripts print from results/ (and the failure-spread script), as markdown."""
    import json

    from script_modules import load_script

    from allocator.experiments.simplex_regression import format_table, load_summary
    from baselines.evaluate import markdown_table

    doc = json.loads((ROOT / "results" / "baselines.json").read_text())
    baselines = markdown_table(doc, [("wear_aware", "proportional"),
                                     ("wear_aware_tuned", "wear_aware"),
                                     ("oracle", "wear_aware_tuned")])  # fmt: skip
    simplex = format_table(load_summary(ROOT / "results" / "simplex"))
    monkeypatch.chdir(ROOT)
    capsys.readouterr()
    load_script("allocator_table").main()
    allocators = capsys.readouterr().out
    monkeypatch.setattr(sys, "argv", ["failure_spread.py", "--runs", "1000", "--seed", "0"])
    load_script("failure_spread").main()
    failures = capsys.readouterr().out
    from baselines.evaluate import availability_table

    headroom = load_script("calibrate_v1").headroom_table(
        json.loads((ROOT / "results" / "v1_calibration.json").read_text())
    )
    v1 = [
        availability_table(json.loads(path.read_text()))
        for path in sorted((ROOT / "results").glob("baselines-v1-*.json"))
    ]
    set_table = load_script("set_allocator_table")
    set_doc = json.loads((ROOT / "results" / "set-allocator.json").read_text())
    sets = [set_table.table(set_doc), set_table.v1_table(set_doc)]
    gs_doc = json.loads((ROOT / "results" / "set-allocator-gaussian-softmax.json").read_text())
    sets += [set_table.table(gs_doc), set_table.v1_table(gs_doc)]
    gs15 = json.loads((ROOT / "results" / "set-allocator-gaussian-softmax-15k.json").read_text())
    sets.append(set_table.table(gs15))
    for name in (
        "residual",
        "fixed-alpha",
        "actor-lr3e-5",
        "actor-lr3e-5-peak",
    ):  # the stabilisers tried
        doc = json.loads((ROOT / "results" / f"set-allocator-{name}.json").read_text())
        sets += [set_table.table(doc), set_table.v1_table(doc)]
    sampling = json.loads((ROOT / "results" / "set-policy-sampling.json").read_text())
    sets.append(load_script("set_policy_sampling").table(sampling))
    v1_doc = json.loads((ROOT / "results" / "set-allocator-v1.json").read_text())
    sets.append(load_script("v1_allocator_table").table(v1_doc))
    speed = json.loads((ROOT / "results" / "allocator-speed.json").read_text())
    sets.append(load_script("training_speed_table").table(speed))
    from benchmarks.marl import run_table

    marl = []
    for name in ("marl_learners.json", "marl_learners-prescriptive.json"):
        marl_doc = json.loads((ROOT / "results" / name).read_text())
        marl += [run_table.markdown(marl_doc), run_table.costs_markdown(marl_doc),
                 run_table.upkeep_markdown(marl_doc)]  # fmt: skip
    return "\n\n".join([baselines, simplex, allocators, failures, headroom, *v1, *sets, *marl])


def test_tables_are_the_committed_results(monkeypatch, capsys):
    """Every row of the baseline, allocator, critic, simplex and failure-spread tables is what
    the scripts print from results/*.json: a figure edited by hand, or results re-run without
    the docs, fails."""
    made = committed_tables(monkeypatch, capsys)
    rows = [line for line in made.splitlines() if line.startswith("| ")]
    assert len(rows) > 40
    text = "\n".join(page.read_text() for page in PAGES)
    missing = [row for row in rows if row not in text]
    assert not missing, f"rows of the results that no page shows: {missing[:3]}"

    # header -> every body row (as cells) of the printed tables with that header
    known: dict[tuple[str, ...], set[tuple[str, ...]]] = {}
    for header, body in markdown_tables(made):
        known.setdefault(header, set()).update(split_row(row) for row in body)
    checked = {page: 0 for page in PAGES}
    wrong = []
    for page in PAGES:
        for header, body in markdown_tables(page.read_text()):
            sources = [h for h in known if len(header) >= 3 and set(header) <= set(h)]
            if not sources:
                continue
            checked[page] += 1
            allowed = {tuple(row[h.index(c)] for c in header) for h in sources for row in known[h]}
            wrong += [f"{_rel(page)}: {row}" for row in body if split_row(row) not in allowed]
    assert not wrong, f"table rows that the committed results do not reproduce: {wrong[:3]}"
    assert checked[README] >= 1, "the README's headline table is not one of the results' tables"


# --- links and paths -------------------------------------------------------------------------

LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def github_anchor(heading: str) -> str:
    """GitHub's id of a markdown heading."""
    text = re.sub(r"[`*]|\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip()).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    return {github_anchor(m) for m in re.findall(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, flags=re.M)}


def prose(page: Path) -> str:
    """The text outside code blocks and inline code (where links are links)."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    return re.sub(r"`[^`\n]*`", "", text)


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_relative_links_resolve(page):
    broken = []
    for target in LINK.findall(prose(page)):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            broken.append(f"{target} (no such file)")
        elif not dest.is_relative_to(ROOT):
            broken.append(f"{target} (outside the repository)")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target} (no such heading in {_rel(dest)})")
    assert not broken, f"{_rel(page)}: broken links: {broken}"


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_no_paths_outside_the_repository(page):
    """Absolute paths of one machine and files that are not in the repository are not cited."""
    bad = []
    for n, line in enumerate(page.read_text().splitlines(), 1):
        for pattern in (r"(?<![\w$.])/(work|tmp|home|root)/", r"\.\./shared", r"REFERENCE\.md"):
            if re.search(pattern, line):
                bad.append(f"line {n}: {line.strip()[:80]}")
                break
    assert not bad, f"{_rel(page)} cites paths outside the repository: {bad}"


def commands(page: Path) -> list[str]:
    """Shell commands of the page: bash blocks (with continuation lines joined) and inline code."""
    text = page.read_text()
    found = []
    for block in re.findall(r"```(?:bash|sh)\n(.*?)```", text, flags=re.S):
        found += block.replace("\\\n", " ").splitlines()
    found += re.findall(r"`([^`\n]+)`", re.sub(r"```.*?```", "", text, flags=re.S))
    return [c.split(" #")[0] for c in found if "--out" in c]


REWRITES_ITSELF = ("plot_training_curves.py",)
"""Commands whose outputs are figures they always replace (they have no --overwrite)."""


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_commands_that_rewrite_committed_results_say_overwrite(page):
    bad = []
    for command in commands(page):
        for out in re.findall(r"--out\s+(\S+)", command):
            committed = out.startswith("results/") and (ROOT / out).exists()
            exempt = any(name in command for name in REWRITES_ITSELF)
            if committed and not exempt and "--overwrite" not in command:
                bad.append(command.strip())
    assert not bad, f"{_rel(page)}: commands that would refuse to replace a committed result: {bad}"
