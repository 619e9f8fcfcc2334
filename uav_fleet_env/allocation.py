"""Turning share weights into allocations, and checking allocations: one place for every API."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

_MAX_FLOAT = float(np.finfo(np.float64).max)

SIMPLEX_TOL = 1e-6
"""How far an allocation's sum may stray from 1 before it is rejected."""


def _label(i: int, names: Sequence[str] | None) -> str:
    return names[i] if names is not None else f"entry {i}"


def real_weights(actions: Any, shapes: tuple, what: str) -> np.ndarray:
    """``actions`` as an array of real numbers of one of ``shapes``, as the single envs read
    them: ``TypeError`` for bools, strings, complex numbers or objects, ``ValueError`` for a
    ragged nest or another shape."""
    shapes = shapes if isinstance(shapes[0], tuple) else (shapes,)
    expected = " or ".join(map(str, shapes))
    try:
        w = np.asarray(actions)
    except (TypeError, ValueError):  # ragged nests, objects numpy cannot read
        raise ValueError(f"actions are {actions!r:.80}; expected {expected}: {what}") from None
    if w.dtype.kind not in "iuf":  # np.asarray(..., dtype=float) would read "1.0" or True
        raise TypeError(
            f"actions have dtype {w.dtype}; expected real share weights of shape {expected} (an "
            "integer or float dtype; not bools, strings, complex numbers or objects)"
        )
    if w.shape not in shapes:
        raise ValueError(f"actions have shape {w.shape}; expected {expected}: {what}")
    return w


def weights_to_allocation(weights: np.ndarray, names: Sequence[str] | None = None) -> np.ndarray:
    """Normalise non-negative share weights ``(..., N)`` to the simplex; all zero: equal split.

    NaN, inf and negative weights are errors (they must not silently become an equal split), and
    so are weights that are not real numbers (``TypeError``: bools, strings, complex, objects).
    A row whose sum overflows float64 (weights near 1e308) is divided by its largest weight
    first, so its allocation keeps the weights' ratios; every other row is ``w / w.sum()``.
    """
    w = np.asarray(weights)
    if w.dtype.kind not in "iuf":  # np.asarray(..., dtype=float) would read "1.0" or True
        raise TypeError(
            f"share weights must be real numbers (an integer or float dtype), got dtype {w.dtype}"
        )
    if w.ndim == 0 or w.shape[-1] == 0:
        raise ValueError(f"share weights must have shape (..., N) with N >= 1, got {w.shape}")
    w = w.astype(float, copy=False)
    n = w.shape[-1]
    # The usual weights (finite, >= 0, too small for their sum to overflow): one check, and the
    # very operations of the general path below without the work that changes nothing there.
    if np.count_nonzero((w >= 0) & (w <= _MAX_FLOAT / (2 * n))) == w.size:
        total = np.add.reduce(w, axis=-1, keepdims=True)  # w.sum(), without its wrapper
        if np.count_nonzero(total) == total.size:  # no all-zero row (total > 0 everywhere)
            return w / total
        return np.divide(w, total, out=np.full_like(w, 1.0 / n), where=total > 0)
    bad = ~np.isfinite(w) | (w < 0)
    if bad.any():
        i = int(np.argwhere(bad)[0][-1])
        v = w[tuple(np.argwhere(bad)[0])]
        what = "NaN" if np.isnan(v) else ("inf" if np.isinf(v) else "negative")
        raise ValueError(
            f"invalid share weight for {_label(i, names)}: {v!r} is {what}; weights must be "
            "finite and >= 0"
        )
    with np.errstate(over="ignore"):
        total = w.sum(axis=-1, keepdims=True)
    if np.isinf(total).any():  # finite weights whose sum overflows: 1/total would be 0
        big = np.isinf(total)
        w = np.where(big, w / np.where(big, w.max(axis=-1, keepdims=True), 1.0), w)
        total = np.where(big, w.sum(axis=-1, keepdims=True), total)
    return np.divide(w, total, out=np.full_like(w, 1.0 / n), where=total > 0)


def batch_to_allocation(
    weights: np.ndarray, names: Sequence[str], where: Callable[[int, int], str]
) -> np.ndarray:
    """:func:`weights_to_allocation` of (B, N) rows; an invalid weight in row ``b``, entry ``i``
    is named ``where(b, i)`` before the single env's message for it."""
    try:
        return weights_to_allocation(weights)
    except ValueError:
        bad = np.argwhere(~np.isfinite(weights) | (weights < 0))
        if not bad.size:
            raise
        b, i = (int(x) for x in bad[0])
        try:
            weights_to_allocation(weights[b], names)
        except ValueError as e:
            raise ValueError(f"{where(b, i)}: {e}") from None
        raise  # pragma: no cover  (row b holds the bad weight)


def check_allocation(allocation: np.ndarray, n_uavs: int, who: str = "policy") -> np.ndarray:
    """Validate an allocation ``(..., n_uavs)`` on the simplex; return it as float64.

    Raises ``ValueError`` naming what is wrong: shape, NaN/inf, negative entries, or a sum off 1.
    """
    a = np.asarray(allocation, dtype=float)
    if a.ndim == 0 or a.shape[-1] != n_uavs:
        raise ValueError(
            f"{who} returned an allocation of shape {a.shape}; expected (..., {n_uavs})"
        )
    if not np.isfinite(a).all():
        raise ValueError(
            f"{who} returned an allocation with NaN or inf entries: {a.tolist()!r:.200}"
        )
    if (a < 0).any():
        raise ValueError(f"{who} returned an allocation with negative entries (min {a.min():.3g})")
    err = np.abs(a.sum(axis=-1) - 1.0)
    if (err > SIMPLEX_TOL).any():
        raise ValueError(
            f"{who} returned an allocation that does not sum to 1 (off by up to {err.max():.3g})"
        )
    return a
