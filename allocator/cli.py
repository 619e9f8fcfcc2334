"""Nested config dataclasses as flat, dotted settings: the one layer under every command line.

A config is a dataclass whose fields are settings or nested config dataclasses (``TrainConfig``
holds ``sac: SACConfig``, which holds ``entropy: EntropyScheduleConfig``, and ``features:
FeatureConfig``). Each setting has one dotted name (``seed``, ``sac.lr``,
``sac.entropy.initial_gap``), one default (the dataclass's own) and one help text (the string
written under the field). ``train.py``'s options (``--sac.lr 1e-4``,
``--sac.entropy.initial-gap 1.0``) and the sweep's search spaces (``{"sac.lr": [1e-4, 3e-4]}``)
both go through :func:`settings`, :func:`coerce` and :func:`from_flat`; an unknown name is an
error that suggests the closest one. Fields whose metadata has ``"derived"`` (e.g. the feature
config's fleet size, which is the run's ``n_uavs``) are filled by their owner and are not
settings.

:func:`to_dict` / :func:`from_dict` write and read the nested dict saved in run directories and
checkpoints; :func:`from_dict` requires every field, so a saved config never silently picks up
a default.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import difflib
import inspect
import itertools
import sys
import textwrap
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uav_fleet_env.checks import renamed_hint

DERIVED = {"derived": True}
"""Field metadata of a value its owner fills in (not a setting of its own)."""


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


@dataclass(frozen=True)
class Setting:
    """One leaf of a config tree."""

    name: str
    """Dotted name, e.g. ``sac.entropy.initial_gap``."""
    hint: Any
    """Its type (``int``, ``float | None``, ``tuple[int, ...] | None``, ...)."""
    default: Any
    doc: str

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


def _is_config(hint: Any) -> bool:
    return isinstance(hint, type) and dataclasses.is_dataclass(hint)


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def settings(cls: type, prefix: str = "") -> dict[str, Setting]:
    """Every setting of config class ``cls`` by dotted name, nested configs flattened."""
    out: dict[str, Setting] = {}
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("derived"):
            continue
        hint = hints[f.name]
        if _is_config(hint):
            out.update(settings(hint, f"{prefix}{f.name}."))
        else:
            name = prefix + f.name
            out[name] = Setting(name, hint, _default(f), docs.get(f.name, ""))
    return out


def closest_settings(name: str, known: Mapping[str, Setting]) -> list[str]:
    """The settings ``name`` most likely means: those whose last part it is (``lr`` ->
    ``sac.lr``), else the closest spelling."""
    leaf = [k for k in known if k.rsplit(".", 1)[-1] == name]
    return leaf or difflib.get_close_matches(name, list(known), n=1)


def unknown_setting(name: str, known: Mapping[str, Setting]) -> ValueError:
    """The error for a name that is not a setting, with the closest one(s)."""
    close = closest_settings(name, known)
    hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
    hint = renamed_hint(name) or hint
    return ValueError(f"unknown setting {name!r}{hint}")


def _base(hint: Any) -> tuple[Any, bool]:
    """(the type without None, whether None is allowed)."""
    args = typing.get_args(hint)
    if type(None) in args:
        return next(a for a in args if a is not type(None)), True
    return hint, False


def coerce(setting: Setting, value: Any) -> Any:
    """``value`` as ``setting`` takes it, or ``ValueError`` naming the setting. Strict: a bool is
    no number, a string no number; an integral float (``3e4`` in YAML) is an int; tuples come
    back as tuples."""
    hint, optional = _base(setting.hint)
    if value is None and optional:
        return None
    bad = ValueError(f"{setting.name}={value!r}: expected {_type_name(setting.hint)}")
    if typing.get_origin(hint) is tuple:
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            raise bad
        return tuple(int(v) for v in value)
    if hint is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise bad
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise bad
        return value
    raise bad  # pragma: no cover - every setting type is handled above


def _type_name(hint: Any) -> str:
    base, optional = _base(hint)
    name = "a list of integers" if typing.get_origin(base) is tuple else base.__name__
    return name + (" or None" if optional else "")


def from_flat(cls: type, values: Mapping[str, Any], base: Any = None) -> Any:
    """A ``cls`` from dotted settings (checked and coerced), starting from ``base`` (an instance)
    or from the defaults. Raises ``ValueError`` naming an unknown setting or a bad value."""
    known = settings(cls)
    for name in values:
        if name not in known:
            raise unknown_setting(name, known)
    coerced = {name: coerce(known[name], v) for name, v in values.items()}
    return _build(cls, coerced, base if base is not None else cls(), "")


def _build(cls: type, values: dict[str, Any], base: Any, prefix: str) -> Any:
    changes: dict[str, Any] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        name = prefix + f.name
        if _is_config(hints[f.name]):
            if any(k.startswith(name + ".") for k in values):
                changes[f.name] = _build(hints[f.name], values, getattr(base, f.name), name + ".")
        elif name in values:
            changes[f.name] = values[name]
    return dataclasses.replace(base, **changes) if changes else base


def to_dict(config: Any) -> dict[str, Any]:
    """The nested dict of a config (tuples as lists): JSON and ``torch.load(weights_only)`` safe."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            value = to_dict(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[f.name] = value
    return out


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config dict as ``{dotted name: value}`` (lists kept)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def from_dict(cls: type, tree: Any, where: str = "config") -> Any:
    """Inverse of :func:`to_dict`, strict: every field must be present (derived ones too) and
    no other, each of its type; ``ValueError`` names the first that is not (``where`` says in
    what, e.g. a file)."""
    if not isinstance(tree, Mapping):
        raise ValueError(f"{where} is not a mapping")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    missing = [n for n in names if n not in tree]
    unknown = [k for k in tree if k not in names]
    if missing or unknown:
        parts = [f"missing {', '.join(map(repr, missing))}"] if missing else []
        named = [repr(k) + renamed_hint(k) for k in unknown]  # a retired name says its new one
        parts += [f"unknown {', '.join(named)}"] if unknown else []
        raise ValueError(f"{where} ({cls.__name__}) has {'; '.join(parts)}")
    docs = field_docs(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if _is_config(hint):
            values[f.name] = from_dict(hint, tree[f.name], f"{where}.{f.name}")
        else:
            setting = Setting(f"{where}.{f.name}", hint, None, docs.get(f.name, ""))
            values[f.name] = coerce(setting, tree[f.name])
    return cls(**values)


# -- argparse ---------------------------------------------------------------------------------
def _parse_bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def _parse_optional(parse: Any) -> Any:
    def parse_or_none(text: str) -> Any:
        return None if text.lower() == "none" else parse(text)

    parse_or_none.__name__ = getattr(parse, "__name__", "value")
    return parse_or_none


def _states_default(text: str) -> bool:
    """Whether a help text already gives its default ("default 4", "(default: 4)")."""
    return "default " in text.lower() or "default:" in text.lower()


def console_prog(default: str) -> str:
    """The program name for ``--help``: the console script's (``uav-fleet-train``) when started
    as one, else ``default`` (``python allocator/train.py``, the documented command)."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return name if name.startswith("uav-fleet-") else default


def add_config_arguments(
    parser: argparse.ArgumentParser, cls: type, exclude: tuple[str, ...] = ()
) -> None:
    """An option per setting of ``cls`` (``--n-uavs``, ``--sac.lr``, ...), grouped by
    section, each with its field's docstring and its default stated once; ``exclude``: settings
    given no option (the caller's own flag takes the name). Options not given are absent from
    the namespace (:func:`given_settings`)."""
    groups: dict[str, Any] = {}
    for s in settings(cls).values():
        if s.name in exclude:
            continue
        section = s.name.rsplit(".", 1)[0] if "." in s.name else ""
        if section not in groups:
            groups[section] = (
                parser.add_argument_group(f"{section} settings") if section else parser
            )
        hint, optional = _base(s.hint)
        # argparse %-formats every help text: a docstring's own "%" (in "4-12 %") is a literal
        kwargs: dict[str, Any] = {"help": s.doc.replace("%", "%%"), "default": argparse.SUPPRESS}
        if typing.get_origin(hint) is tuple:
            kwargs.update(nargs="+", type=int, metavar="INT")
        elif hint is bool:
            kwargs.update(type=_parse_bool, metavar="BOOL")
        else:
            kwargs.update(
                type=_parse_optional(hint) if optional else hint, metavar=hint.__name__.upper()
            )
        if s.doc and s.default is not None and not _states_default(s.doc):
            kwargs["help"] += f" (default: {s.default})".replace("%", "%%")
        groups[section].add_argument(s.flag, dest=s.name, **kwargs)


def given_settings(cls: type, namespace: argparse.Namespace) -> dict[str, Any]:
    """The settings of ``cls`` that were given on the command line, by dotted name."""
    return {name: getattr(namespace, name) for name in settings(cls) if hasattr(namespace, name)}


def parse_config_args(
    parser: argparse.ArgumentParser, cls: type, argv: list[str] | None
) -> argparse.Namespace:
    """``parser.parse_args``, but an unknown option that is close to a setting names it
    (``--lr`` -> ``--sac.lr``) instead of argparse's bare "unrecognized arguments"."""
    args, rest = parser.parse_known_args(argv)
    flags = [t.split("=", 1)[0] for t in rest if t.startswith("--")]
    if flags:
        known = settings(cls)
        close = closest_settings(flags[0][2:].replace("-", "_"), known)
        hint = f"; did you mean {' or '.join(known[s].flag for s in close)}?" if close else ""
        parser.error(f"unknown option {flags[0]}{hint}")
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    return args
