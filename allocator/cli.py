"""Command lines from config dataclasses: each field's docstring becomes its ``--help``.

Every option's help states its default once: ``(default: ...)`` is appended unless the field's
docstring already says what the default is (``default ...``, e.g. a ``None`` resolved later).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import sys
import textwrap
import typing
from pathlib import Path
from typing import Any


def field_docs(cls: type) -> dict[str, str]:
    """The string literal written under each field of a dataclass (its attribute docstring)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, nxt in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _parse_bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def _states_default(text: str) -> bool:
    """Whether a help text already gives its default ("default 4", "(default: 4)")."""
    return "default " in text.lower() or "default:" in text.lower()


def console_prog(default: str) -> str:
    """The program name for ``--help``: the console script's (``uav-fleet-train``) when started
    as one, else ``default`` (``python allocator/train.py``, the documented command)."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return name if name.startswith("uav-fleet-") else default


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """``--field-name`` options for every field of ``cls`` (defaults: the dataclass's own)."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        args = typing.get_args(hint)
        optional = type(None) in args
        base = next((a for a in args if a is not type(None)), hint) if optional else hint
        kwargs: dict[str, Any] = {"help": docs.get(f.name, ""), "default": argparse.SUPPRESS}
        if typing.get_origin(base) is tuple or base is tuple:
            inner = typing.get_args(base)[0] if typing.get_args(base) else int
            kwargs.update(nargs="+", type=inner)
        elif base is bool:
            kwargs.update(type=_parse_bool, metavar="BOOL")
        elif base in (int, float, str):
            kwargs.update(type=base)
        else:
            kwargs.update(type=str)
        default = f.default if f.default is not dataclasses.MISSING else None
        if kwargs["help"] and default is not None and not _states_default(kwargs["help"]):
            kwargs["help"] += f" (default: {default})"
        parser.add_argument("--" + f.name.replace("_", "-"), dest=f.name, **kwargs)


def dataclass_from_args(cls: type, namespace: argparse.Namespace, base: Any = None) -> Any:
    """Build ``cls`` from parsed options, starting from ``base`` (an instance) if given."""
    given = {
        f.name: getattr(namespace, f.name)
        for f in dataclasses.fields(cls)
        if hasattr(namespace, f.name)
    }
    for name, value in given.items():
        if isinstance(value, list):
            given[name] = tuple(value)
    if base is None:
        return cls(**given)
    return dataclasses.replace(base, **given)
