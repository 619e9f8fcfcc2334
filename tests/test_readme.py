"""The README's Python snippets run as written (those whose libraries are installed)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_snippet_runs(code, monkeypatch, tmp_path):
    for lib in ("stable_baselines3", "torchrl", "tianshou", "ray"):
        used = f"import {lib}" in code or f"from {lib}" in code
        if used and importlib.util.find_spec(lib) is None:
            pytest.skip(f"{lib} is not installed (see docs/integrations.md)")
    # Snippets that load the committed checkpoints run from the repository, like a user's
    # checkout; the others in a scratch directory.
    monkeypatch.chdir(README.parent if "allocator/pretrained/" in code else tmp_path)
    # The budget, not the API, is shortened.
    code = code.replace("seed=0).learn(10_000)", "seed=0, n_steps=16).learn(256)")
    exec(compile(code, str(README), "exec"), {"__name__": "readme"})


def test_readme_has_snippets():
    assert len(BLOCKS) >= 2


def test_readme_tables_are_the_committed_results(monkeypatch, capsys):
    """Every row of the README's baseline and allocator tables is what the scripts print from
    results/*.json: a figure edited by hand, or results re-run without the README, fails."""
    import json

    from script_modules import load_script

    from baselines.evaluate import markdown_table

    text = README.read_text()
    doc = json.loads((README.parent / "results" / "baselines.json").read_text())
    table = markdown_table(doc, [("wear_aware", "proportional"),
                                 ("wear_aware_tuned", "wear_aware"),
                                 ("oracle", "wear_aware_tuned")])  # fmt: skip
    monkeypatch.chdir(README.parent)
    load_script("allocator_table").main()
    out = table + "\n" + capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ")]
    assert len(rows) > 20
    missing = [row for row in rows if row not in text]
    assert not missing, f"README rows that the results do not reproduce: {missing[:3]}"
