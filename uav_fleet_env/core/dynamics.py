"""Pure, vectorised degradation dynamics. No state, no RNG: randomness comes in as arrays.

Every function works on arrays shaped ``(..., n_uavs, n_components)`` (any leading batch axes).

The wear model in continuous distance ``x`` (1 distance unit = 1 minute of flight):

    dh = -wear_scale * f(x) * (mu dx + sigma dW),   f(x) = f0 * g**x,

with ``g = pre_onset_growth`` while ``h > threshold`` and ``g = severity`` once ``h <= threshold``;
``mu``, ``sigma**2`` are the mean and variance of the paper's per-minute wear draw ``u``. Over a
segment of length ``L`` the wear therefore has mean ``wear_scale * mu * f0 * I_g(L)`` and
variance ``wear_scale**2 * sigma**2 * f0**2 * I_{g**2}(L)`` with ``I_g(L) = (g**L - 1) / ln g``.
A mission is integrated in closed form: one lognormal draw with exactly that mean and variance
(positive, so health never increases) per regime, the onset crossing solved analytically. Because
mean and variance are additive in distance, splitting a flight into pieces costs nothing extra,
and a fractional distance wears exactly its fraction.

A component that crosses 0 has failed however far past it the mission goes. So where the full
distance of a regime would overflow float64 (``g**(2 L)`` past 1e308: 3e4 to 9e4 distance units
after onset at the default severities, 500 at severity 2), only its first stretch is integrated,
up to the distance at which the mean wear reaches ``WEAR_CAP``, far past any health left: health
ends finite and far below 0, the factor finite, and the zero crossing (``progress``) lies on that
stretch. Everywhere the plain formulas stay finite they are used unchanged, bit for bit.
"""

from __future__ import annotations

import numpy as np

MIN_LOG_GROWTH = 1e-12
"""Growth logs are clamped here so ``g == 1`` (constant wear) needs no branch: at this size
``expm1(L eps) / eps == L`` and ``log1p(v eps) / eps == v`` to double precision."""


def growth_integral(length: np.ndarray, log_growth: np.ndarray | float) -> np.ndarray:
    """``I_g(L) = ∫_0^L g**x dx = expm1(L ln g) / ln g`` (``= L`` when ``g == 1``)."""
    lg = np.maximum(log_growth, MIN_LOG_GROWTH)
    return np.expm1(length * lg) / lg


def inverse_growth_integral(value: np.ndarray, log_growth: np.ndarray | float) -> np.ndarray:
    """The distance ``L`` at which ``I_g(L) == value``."""
    lg = np.maximum(log_growth, MIN_LOG_GROWTH)
    return np.log1p(value * lg) / lg


_TINY = np.array(np.finfo(float).tiny)
# Constants as 0-d float64 arrays: numpy combines them with an array faster than a Python number.
# They are "strong" types where a Python number is "weak" (NEP 50), so they are used only where the
# other operand is float64 anyway, and give the very same operation there.
_HALF, _ONE, _TWO = np.array(0.5), np.array(1.0), np.array(2.0)
_F64 = np.dtype(np.float64)

WEAR_CAP = 1e6
"""Mean wear (health units) of the stretch integrated where a regime's full distance overflows.

A million times a new component's whole health: the draw's log-sd is below 0.6 there, so no
standard normal a generator yields brings the wear anywhere near the health that is left, while
``g**L`` stays below 1e18 for every wear rate the parameters allow (see ``DegradationParams``)."""


def lognormal_wear(mean: np.ndarray, var: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A positive draw with the given mean and variance from standard normals ``z``.

    Zero mean (nothing flown, so zero variance too) gives exactly zero wear.
    """
    s2 = np.log1p(var / np.maximum(mean * mean, _TINY))  # float64, whatever the inputs
    return mean * np.exp(np.sqrt(s2) * z - _HALF * s2)


def _regime(
    length: np.ndarray,
    log_growth: np.ndarray | float,
    factor: np.ndarray,
    wear_mean: np.ndarray,
    wear_var: np.ndarray,
    z: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(I_g(L), wear, factor at L, wear variance)`` of one regime over ``length``."""
    # Identities that save transcendental calls on the hot path, with e = expm1(L ln g):
    # I_g(L) = e / ln g,  I_{g^2}(L) = e (e + 2) / (2 ln g),  g**L = 1 + e.
    e = np.expm1(length * log_growth)
    i = e / log_growth
    one, two = (_ONE, _TWO) if e.dtype is _F64 else (1.0, 2)
    two_lg = (
        _TWO * log_growth
        if type(log_growth) is np.ndarray and log_growth.dtype is _F64
        else 2 * log_growth
    )
    var = wear_var * factor * factor * e * (e + two) / two_lg
    w = lognormal_wear(wear_mean * factor * i, var, z)
    return i, w, factor * (one + e), var


def _wear_regime(
    length: np.ndarray,
    log_growth: np.ndarray | float,
    factor: np.ndarray,
    wear_mean: np.ndarray,
    wear_var: np.ndarray,
    z: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(I_g(L), wear, factor at L)``, with ``length`` capped where the full one overflows."""
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is repaired below
        i, w, f, var = _regime(length, log_growth, factor, wear_mean, wear_var, z)
        total = w + var + f  # all three are >= 0: one check covers them
        if np.count_nonzero(np.isfinite(total)) == total.size:
            return i, w, f
        # Rare (a mission tens of thousands of units long): only the overflowing entries change.
        ok = np.isfinite(w) & np.isfinite(var) & np.isfinite(f)
        decided = np.log1p(WEAR_CAP * log_growth / (wear_mean * factor)) / log_growth
        capped = np.where(ok, length, np.minimum(length, decided))
        i, w, f, var = _regime(capped, log_growth, factor, wear_mean, wear_var, z)
    if not np.isfinite(w + var + f).all():
        raise FloatingPointError(
            "wear integration overflowed even over its capped distance: a wear rate or "
            "acceleration factor outside the bounds DegradationParams enforces?"
        )
    return i, w, f


def integrate_mission(
    health: np.ndarray,
    factor: np.ndarray,
    threshold: np.ndarray,
    log_severity: np.ndarray,
    distance: np.ndarray,
    z: np.ndarray,
    wear_mean: np.ndarray,
    wear_var: np.ndarray,
    log_pre_growth: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wear every component over the distance it flies in one mission.

    Args:
        health, factor, threshold, log_severity: ``(..., N, C)`` state and hidden parameters.
        distance: ``(..., N, C)`` distance units each component is driven (>= 0).
        z: ``(..., N, C, 2)`` standard normals: pre-onset and post-onset noise.
        wear_mean, wear_var: ``(C,)`` mean and variance of wear per distance unit at factor 1
            (``wear_scale * mu`` and ``wear_scale**2 * sigma**2``).
        log_pre_growth: ``ln(pre_onset_growth)``.

    Returns:
        ``(health, factor, progress)``: the state after the mission, and for every component the
        fraction of its mission distance flown when its health crossed 0 (``inf`` where it did
        not cross 0 in this mission).

    A component flies the pre-onset regime (over its whole distance if it starts above its
    threshold), then the post-onset regime over the rest. In a mission most components fly one of
    the two only, and a regime of length 0 wears exactly 0 and leaves the factor as it is (the
    old result is ``h - 0`` and ``f * (1 + 0)``, bit for bit). So for float64 state (the
    simulator's) and distances >= 0 every component first flies its whole distance in the regime
    it starts in, all components in one evaluation of the formulas with a growth rate and a noise
    each, and only the few that cross their onset threshold then fly the post-onset rest,
    gathered out of the batch. The formulas are elementwise: this gives the very bits of
    :func:`_integrate_regime_by_regime`, which evaluates both regimes over every component and
    serves every other input.
    """
    shape = np.shape(health)
    if not (
        _float64_arrays((shape,), health, factor, threshold, log_severity, distance)
        and _float64_arrays((shape, shape[-1:]), wear_mean, wear_var)
        and isinstance(log_pre_growth, float)
        and type(z) is np.ndarray
        and z.shape == (*shape, 2)
        and z.dtype.kind == "f"
        and not np.count_nonzero(np.signbit(distance))  # no distance < 0, not even -0.0
    ):
        return _integrate_regime_by_regime(
            health, factor, threshold, log_severity, distance, z, wear_mean, wear_var,
            log_pre_growth,
        )  # fmt: skip
    lg1 = max(log_pre_growth, MIN_LOG_GROWTH)
    lg2 = None
    pre = health > threshold
    # The regime each component starts in, over its whole distance: its growth rate and noise.
    n_pre = np.count_nonzero(pre)
    lg: float | np.ndarray
    if n_pre == pre.size:  # early in an episode
        lg, zz = lg1, z[..., 0]
    else:
        lg2 = np.maximum(log_severity, MIN_LOG_GROWTH)
        if n_pre:
            lg, zz = np.where(pre, np.float64(lg1), lg2), np.where(pre, z[..., 0], z[..., 1])
        else:
            lg, zz = lg2, z[..., 1]
    i, w, f = _wear_regime(distance, lg, factor, wear_mean, wear_var, zz)
    h = health - w
    k = None
    if n_pre:
        margin = health - threshold
        cross = pre & (w >= margin)
    if n_pre and np.count_nonzero(cross):  # rare: at most once per component per episode
        # Where the threshold is reached mid-mission, the realised path is taken proportional
        # to its mean path, so the crossing distance x solves I_g(x) = I_g(L) * margin / w1.
        k = np.flatnonzero(cross)
        y = margin.take(k) * i.take(k) / w.take(k)
        x1 = np.log1p(y * lg1) / lg1
        f1 = factor.take(k) * (1.0 + y * lg1)
        l2 = np.maximum(distance.take(k) - x1, 0.0)
        # The post-onset regime over the rest of the distance, for those components only.
        if lg2 is None:
            lg2 = np.maximum(log_severity, MIN_LOG_GROWTH)
        ix = np.unravel_index(k, shape)
        wm, wv = (a.take(k) if a.shape == shape else a[ix[-1]] for a in (wear_mean, wear_var))
        i2, w2, f2 = _wear_regime(l2, lg2.take(k), f1, wm, wv, z[..., 1][ix])
        np.put(h, k, threshold.take(k) - w2)
        np.put(f, k, f2)

    progress = np.empty_like(h)
    progress.fill(np.inf)
    below = h < 0
    if np.count_nonzero(below):  # a failed component (the failing mission, and frozen fleets)
        # For those components only, the crossing distance as _integrate_regime_by_regime finds
        # it, from their health before the post-onset regime (after the first one, or the
        # threshold where it was crossed), the distance flown before it, its I_g and its wear.
        kb = np.flatnonzero(below)
        pre_b = pre.take(kb)
        h1 = np.where(pre_b, h.take(kb), health.take(kb))
        x1b = np.where(pre_b, distance.take(kb), 0.0)
        i2b = np.where(pre_b, 0.0, i.take(kb))
        w2b = np.where(pre_b, 0.0, w.take(kb))
        if k is not None:
            at = np.searchsorted(k, kb)  # both sorted: where each of kb is in k, if it is
            hit = at < k.size
            hit[hit] = k[at[hit]] == kb[hit]
            h1[hit] = threshold.take(kb[hit])
            for a, v in ((x1b, x1), (i2b, i2), (w2b, w2)):
                a[hit] = v[at[hit]]
        crossed = h1 >= 0  # and below 0 after the post-onset regime
        if np.count_nonzero(crossed):
            kz = kb[crossed]
            y0 = h1[crossed] * i2b[crossed] / w2b[crossed]
            x0 = inverse_growth_integral(y0, log_severity.take(kz))
            np.put(progress, kz, (x1b[crossed] + x0) / distance.take(kz))
    return h, f, progress


def _float64_arrays(shapes: tuple[tuple[int, ...], ...], *arrays: object) -> bool:
    """Whether every one of ``arrays`` is a float64 ndarray of one of ``shapes``."""
    for a in arrays:
        if type(a) is not np.ndarray or a.dtype is not _F64 or a.shape not in shapes:
            return False
    return True


def _integrate_regime_by_regime(
    health: np.ndarray,
    factor: np.ndarray,
    threshold: np.ndarray,
    log_severity: np.ndarray,
    distance: np.ndarray,
    z: np.ndarray,
    wear_mean: np.ndarray,
    wear_var: np.ndarray,
    log_pre_growth: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`integrate_mission` as it stood before issue 14: each regime evaluated over every
    component (one not in it flies it over length 0), every crossing over the whole batch. It
    takes any shapes and dtypes that broadcast."""
    lg1 = max(log_pre_growth, MIN_LOG_GROWTH)
    lg2 = np.maximum(log_severity, MIN_LOG_GROWTH)

    # Pre-onset regime, over the whole distance for components above their threshold.
    pre = health > threshold
    l1 = np.where(pre, distance, 0.0)
    i1, w1, f1 = _wear_regime(l1, lg1, factor, wear_mean, wear_var, z[..., 0])
    margin = health - threshold
    cross = pre & (w1 >= margin)
    h1 = health - w1
    x1 = l1
    if cross.any():  # rare: at most once per component per episode
        # Where the threshold is reached mid-mission, the realised path is taken proportional
        # to its mean path, so the crossing distance x solves I_g(x) = I_g(L) * margin / w1.
        y = np.where(cross, margin * i1 / np.where(cross, w1, 1.0), 0.0)
        x1 = np.where(cross, np.log1p(y * lg1) / lg1, l1)
        h1 = np.where(cross, threshold, h1)
        f1 = np.where(cross, factor * (1.0 + y * lg1), f1)

    # Post-onset regime over the rest (the whole distance for components already past onset).
    l2 = np.maximum(distance - x1, 0.0)
    if not l2.any():  # early in an episode nothing is past onset yet
        return h1, f1, np.full_like(h1, np.inf)
    i2, w2, f2 = _wear_regime(l2, lg2, f1, wear_mean, wear_var, z[..., 1])
    h2 = h1 - w2

    progress = np.full_like(h2, np.inf)
    crossed_zero = (h2 < 0) & (h1 >= 0)
    if crossed_zero.any():
        y0 = np.where(crossed_zero, h1 * i2 / np.where(crossed_zero, w2, 1.0), 0.0)
        x0 = inverse_growth_integral(y0, log_severity)
        frac = (x1 + x0) / np.where(crossed_zero, distance, 1.0)
        progress = np.where(crossed_zero, frac, np.inf)
    return h2, f2, progress
