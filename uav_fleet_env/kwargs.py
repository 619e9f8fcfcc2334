"""Reject unknown keyword arguments with a did-you-mean hint (``n_uav=8`` must not run 4 UAVs)."""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable
from typing import Any

RENAMED = {
    "fleet_size": "n_uavs",
    "fleet_sizes": "n_uavs_list",
    "horizon": "max_cycles",
    "max_missions": "max_cycles",
}
"""Names given up for one name per thing (issue 28): refused with the new name, never aliased."""


def renamed_hint(key: str) -> str:
    """``"; it is now called 'n_uavs'"`` for a retired name, else ``""``."""
    new = RENAMED.get(key)
    return f"; it is now called {new!r} (renamed in 0.2)" if new else ""


def check_kwargs(target: Callable[..., Any], kwargs: dict[str, Any]) -> None:
    params = inspect.signature(target).parameters
    valid = [
        n
        for n, p in params.items()
        if n != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    for key in kwargs:
        if key not in valid:
            hint = difflib.get_close_matches(key, valid, n=1)
            extra = renamed_hint(key) or (f"; did you mean {hint[0]!r}?" if hint else "")
            raise TypeError(f"unknown keyword argument {key!r}{extra} (valid: {', '.join(valid)})")
