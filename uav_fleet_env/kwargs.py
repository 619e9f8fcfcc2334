"""Reject unknown keyword arguments with a did-you-mean hint (``n_uav=8`` must not run 4 UAVs)."""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable
from typing import Any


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
            extra = f"; did you mean {hint[0]!r}?" if hint else ""
            raise TypeError(f"unknown keyword argument {key!r}{extra} (valid: {', '.join(valid)})")
