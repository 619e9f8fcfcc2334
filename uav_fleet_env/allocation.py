"""Turning share actions into allocations, and checking allocations: one place for every API.

**Action encodings** (the ``action_encoding`` argument of every env): how the share part of an
agent's action becomes its share weight, which the env then normalises over the UAVs that fly.

- ``"weight"`` (default; the paper's task): the action is the share weight ``w_i >= 0`` itself,
  ``Box(0, 1)``; the allocation is ``w / sum(w)``, all weights zero an equal split. Every point
  where all weights are 0 is the same allocation (the equal split).
- ``"logit"``: the action is a logit ``l_i``, ``Box(-LOGIT_BOUND, LOGIT_BOUND)`` (5); the
  allocation is the softmax of the logits over the UAVs that fly (v0: all of them; v1: the up
  UAVs that do not start maintenance), ``a_i = exp(l_i) / sum_j exp(l_j)``, and 0 for the others.
  Logits beyond the bounds are clipped to them (as SB3 clips a Gaussian's sample to the Box), NaN
  and inf are a ``ValueError``. Raising one UAV's logit strictly raises its share and lowers every
  other's, so no region of the Box is flat (the only actions that give the same allocation differ
  by the same constant on every flying UAV: softmax's shift invariance); equal logits are the
  equal split, and the smallest share is ``1 / (1 + (N - 1) e^(2 LOGIT_BOUND))``.

Internally a logit becomes the weight ``exp(clip(l, -L, L) - L)`` in ``[e^(-2L), 1]``
(:func:`logits_to_weights`, one UAV at a time), which the usual normalisation over the flying UAVs
turns into exactly that softmax: the v1 core's masked normalisation needs nothing new.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

_MAX_FLOAT = float(np.finfo(np.float64).max)

SIMPLEX_TOL = 1e-6
"""How far an allocation's sum may stray from 1 before it is rejected."""

ACTION_ENCODINGS = ("weight", "logit")
"""The values of ``action_encoding`` (module docstring); ``"weight"`` is the default."""
LOGIT_BOUND = 5.0
"""``action_encoding="logit"``: every share logit lies in ``[-LOGIT_BOUND, LOGIT_BOUND]``, so one
UAV's share is at most ``e^10`` (about 22 000) times another's."""


def _label(i: int, names: Sequence[str] | None) -> str:
    return names[i] if names is not None else f"entry {i}"


def check_action_encoding(value: Any) -> str:
    """``value`` if it is one of :data:`ACTION_ENCODINGS`: ``TypeError`` for a non-string,
    ``ValueError`` naming the option (with a did-you-mean hint) for an unknown one."""
    if not isinstance(value, str):
        raise TypeError(
            f"action_encoding must be one of {ACTION_ENCODINGS}, got {value!r} "
            f"({type(value).__name__})"
        )
    if value not in ACTION_ENCODINGS:
        hint = difflib.get_close_matches(value, ACTION_ENCODINGS, n=1)
        extra = f"; did you mean {hint[0]!r}?" if hint else ""
        raise ValueError(
            f"action_encoding={value!r} is unknown; choose one of {ACTION_ENCODINGS}{extra}"
        )
    return value


def share_bounds(encoding: str) -> tuple[float, float]:
    """(low, high) of one share action under ``encoding``: ``(0, 1)`` or ``(-5, 5)``."""
    if check_action_encoding(encoding) == "weight":
        return 0.0, 1.0
    return -LOGIT_BOUND, LOGIT_BOUND


def logits_to_weights(logits: Any, names: Sequence[str] | None = None) -> np.ndarray:
    """Share logits ``(..., N)`` (or any shape) as share weights ``exp(clip(l, -L, L) - L)``, each
    in ``[e^(-2L), 1]``: normalised over any subset of the UAVs they are the softmax of the
    clipped logits over that subset (``L`` = :data:`LOGIT_BOUND`; module docstring).

    NaN and inf are a ``ValueError`` naming the entry (``names[i]`` along the last axis) and the
    option; values that are not real numbers a ``TypeError``.
    """
    x = np.asarray(logits)
    if x.dtype.kind not in "iuf":
        raise TypeError(
            f"share logits must be real numbers (an integer or float dtype), got dtype {x.dtype}"
        )
    x = x.astype(float, copy=False)
    if np.count_nonzero(np.isfinite(x)) != x.size:
        where = tuple(np.argwhere(~np.isfinite(x))[0])
        v = float(x[where])
        i = int(where[-1]) if where else 0
        what = "NaN" if np.isnan(v) else "inf"
        raise ValueError(
            f"invalid share logit for {_label(i, names)}: {v!r} is {what}; with "
            f"action_encoding='logit' every share action must be a finite logit (values beyond "
            f"[-{LOGIT_BOUND:g}, {LOGIT_BOUND:g}] are clipped to it)"
        )
    return np.exp(np.clip(x, -LOGIT_BOUND, LOGIT_BOUND) - LOGIT_BOUND)


def actions_to_weights(
    actions: Any, encoding: str = "weight", names: Sequence[str] | None = None
) -> Any:
    """The share weights of share actions under ``encoding``: the actions themselves for
    ``"weight"`` (untouched: :func:`weights_to_allocation` checks them), else
    :func:`logits_to_weights`."""
    if encoding == "weight":
        return actions
    if encoding == "logit":
        return logits_to_weights(actions, names)
    check_action_encoding(encoding)
    raise AssertionError(encoding)  # pragma: no cover


def real_weights(actions: Any, shapes: tuple, what: str) -> np.ndarray:
    """``actions`` as an array of real numbers of one of ``shapes``, as the single envs read
    them: ``TypeError`` for bools, strings, complex numbers or objects, ``ValueError`` for a
    ragged nest or another shape."""
    shapes = shapes if isinstance(shapes[0], tuple) else (shapes,)
    try:
        w = np.asarray(actions)
    except (TypeError, ValueError):  # ragged nests, objects numpy cannot read
        raise ValueError(
            f"actions are {actions!r:.80}; expected {_shapes(shapes)}: {what}"
        ) from None
    if w.dtype.kind not in "iuf":  # np.asarray(..., dtype=float) would read "1.0" or True
        raise TypeError(
            f"actions have dtype {w.dtype}; expected real share weights of shape "
            f"{_shapes(shapes)} (an integer or float dtype; not bools, strings, complex numbers "
            "or objects)"
        )
    if w.shape not in shapes:
        raise ValueError(f"actions have shape {w.shape}; expected {_shapes(shapes)}: {what}")
    return w


def _shapes(shapes: tuple[tuple[int, ...], ...]) -> str:
    # spelt out only for an error: every step of the single envs passes here
    return " or ".join(map(str, shapes))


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


def masked_allocation(weights: Any, fly: Any) -> np.ndarray:
    """Rows of share weights ``(B, N)`` on the simplex over the UAVs ``fly`` (B, N) bool, as
    ``uav_fleet_v1`` flies them: the others' weights dropped, all zero an equal split over
    ``fly``, a row where no UAV flies all zero (:func:`weights_to_allocation`'s checks)."""
    fly = np.asarray(fly, dtype=bool)
    w = np.where(fly, weights, 0.0)
    share = weights_to_allocation(w)
    idle = ~(w > 0).any(axis=-1)  # all zero: weights_to_allocation split over every UAV
    if idle.any():
        n_fly = np.maximum(fly[idle].sum(axis=-1, keepdims=True), 1)
        share[idle] = fly[idle] / n_fly
    return share


def batch_to_allocation(
    weights: np.ndarray,
    names: Sequence[str],
    where: Callable[[int, int], str],
    encoding: str = "weight",
) -> np.ndarray:
    """:func:`weights_to_allocation` of (B, N) rows of share actions under ``encoding``; an
    invalid action in row ``b``, entry ``i`` is named ``where(b, i)`` before the single env's
    message for it."""
    if encoding != "weight":
        try:
            weights = actions_to_weights(weights, encoding)
        except ValueError:
            bad = np.argwhere(~np.isfinite(weights))
            if not bad.size:
                raise
            b, i = (int(x) for x in bad[0])
            try:
                actions_to_weights(weights[b], encoding, names)
            except ValueError as e:
                raise ValueError(f"{where(b, i)}: {e}") from None
            raise  # pragma: no cover  (row b holds the bad logit)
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


def water_fill(shares: Any, cap: Any) -> np.ndarray:
    """Shares ``(..., N)`` with none above its ``cap`` while another is below its own: the
    range cap's water-filling (a UAV flies ``min(a_i D, uav_range)``, so share beyond
    ``uav_range / D`` is distance lost unless another UAV with slack flies it).

    ``cap`` broadcasts against ``shares`` (``(..., 1)``: one cap share per row; ``inf``: no
    cap). A row's excess over the caps goes to the UAVs below their cap in proportion to their
    shares, again until none exceeds its cap: the result is ``min(cap_i, lam * s_i)`` with the
    ``lam >= 1`` that keeps the row's total. Where the caps of the UAVs with a share sum to less
    than that total, every one of them is at its cap (the row sums to those caps). A UAV with
    share 0 (down, or given nothing) keeps 0. A row where no share exceeds its cap comes back
    bit for bit (``shares`` itself when no row does), so results where the cap never binds are
    unchanged.

    Shares must be finite and >= 0 and caps > 0 (``inf`` allowed): a ``ValueError`` names the
    first that is not.
    """
    s = np.asarray(shares, dtype=float)
    c = np.broadcast_to(np.asarray(cap, dtype=float), s.shape)
    for what, ok, rule in (
        ("share", np.isfinite(s) & (s >= 0), "finite and >= 0"),
        ("cap", c > 0, "> 0 (inf: no cap)"),  # NaN too
    ):
        if not ok.all():
            at = tuple(int(i) for i in np.argwhere(~ok)[0])
            v = float((s if what == "share" else c)[at])
            raise ValueError(f"water_fill: {what} {v!r} at index {at} must be {rule}")
    binds = (s > c).any(axis=-1)
    if not binds.any():
        return s
    sr, cr = s[binds], c[binds]  # (R, N): only the rows the cap binds in
    total = sr.sum(axis=-1, keepdims=True)
    capped = sr > cr
    for _ in range(s.shape[-1]):  # each pass caps one UAV more, or is the last
        room = np.maximum(total - np.where(capped, cr, 0.0).sum(axis=-1, keepdims=True), 0.0)
        free = np.where(capped, 0.0, sr).sum(axis=-1, keepdims=True)
        with np.errstate(over="ignore"):
            lam = np.divide(room, free, out=np.zeros_like(free), where=free > 0)
        # the room is never less than the free shares (a capped share exceeds its cap), so
        # lam >= 1 but for rounding, which could leave a tiny share with less than it had
        lam = np.where(free > 0, np.maximum(lam, 1.0), lam)
        # lam overflows where the free shares are tiny (subnormal), and would cap them all:
        # there each UAV's part of the free total first, then of the room
        part = np.divide(sr, free, out=np.zeros_like(sr), where=(free > 0) & ~capped)
        fill = np.where(np.isfinite(lam), lam * sr, room * part)
        more = ~capped & (fill > cr)
        if not more.any():
            break
        capped |= more
    out = s.copy()
    out[binds] = np.where(capped, cr, fill)
    return out


def pair_error(agent: str, w: float, m: float, encoding: str = "weight") -> str | None:
    """The message for the first bad entry of one ``uav_fleet_v1`` agent's action (its share
    action ``w``, then its request ``m``), or None: a weight must be finite and >= 0, a logit
    finite, a request not NaN. Every v1 view raises it (a ``ValueError``), word for word."""
    if encoding != "weight":
        if not math.isfinite(w):
            return (
                f"step(): invalid share logit for {agent}: {w!r} is "
                f"{'NaN' if math.isnan(w) else 'inf'}; with action_encoding='logit' the share "
                "logit must be finite (values beyond the Box's bounds are clipped to them)"
            )
    elif not (math.isfinite(w) and w >= 0):
        what = "NaN" if math.isnan(w) else ("inf" if math.isinf(w) else "negative")
        return (
            f"step(): invalid share weight for {agent}: {w!r} is {what}; weights must be finite "
            "and >= 0"
        )
    if math.isnan(m):
        return f"step(): maintenance request of {agent} is NaN; expected a number (> 0.5: request)"
    return None
