"""Student-t confidence intervals for means and paired differences (pure Python + numpy).

The t quantile is computed exactly for integer degrees of freedom: Hill's (1970, ACM Algorithm
396) approximation as a start, polished by Newton steps on the closed-form t distribution
function (Abramowitz & Stegun 26.7.3-4). No scipy needed.

>>> round(t_quantile(0.975, 9), 6)
2.262157
>>> s = mean_ci([1, 2, 3, 4, 5, 6, 7, 8, 9, 10])
>>> round(s.mean, 2), [round(v, 5) for v in s.ci95]
(5.5, [3.33415, 7.66585])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

CONFIDENCE = 0.95
NEWTON_STEPS = 8
NEWTON_TOL = 1e-14
"""Relative step size at which the Newton polish of the t quantile stops."""
LARGE_DF = 10**6
"""Beyond this many degrees of freedom the t quantile equals the normal's to ~1e-6 relative;
the closed-form distribution function (a sum of df/2 terms) is skipped."""


def _t_sf2(t: float, df: int) -> float:
    """Two-sided tail probability P(|T| > t) of Student's t with integer ``df``, t >= 0."""
    theta = math.atan(t / math.sqrt(df))
    c2, s = math.cos(theta) ** 2, math.sin(theta)
    if df % 2 == 1:
        term, total = 1.0, 1.0 if df > 1 else 0.0
        for k in range(1, (df - 1) // 2):
            term *= c2 * (2 * k) / (2 * k + 1)
            total += term
        inside = 2.0 / math.pi * (theta + s * math.cos(theta) * total)
    else:
        term, total = 1.0, 1.0
        for k in range(1, df // 2):
            term *= c2 * (2 * k - 1) / (2 * k)
            total += term
        inside = s * total
    return 1.0 - inside


def _t_pdf(t: float, df: int) -> float:
    log_norm = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    return math.exp(log_norm - (df + 1) / 2 * math.log1p(t * t / df))


def _hill_start(p2: float, df: int) -> float:
    """Hill's approximation of t with P(|T| > t) = p2 (two-sided)."""
    if df == 1:
        return math.cos(p2 * math.pi / 2) / math.sin(p2 * math.pi / 2)
    if df == 2:
        return math.sqrt(2.0 / (p2 * (2.0 - p2)) - 2.0)
    a = 1.0 / (df - 0.5)
    b = 48.0 / (a * a)
    c = ((20700.0 * a / b - 98.0) * a - 16.0) * a + 96.36
    d = ((94.5 / (b + c) - 3.0) / b + 1.0) * math.sqrt(a * math.pi / 2) * df
    y = (d * p2) ** (2.0 / df)
    if y > 0.05 + a:
        x = NormalDist().inv_cdf(0.5 * p2)
        y = x * x
        if df < 5:
            c += 0.3 * (df - 4.5) * (x + 0.6)
        c = (((0.05 * d * x - 5.0) * x - 7.0) * x - 2.0) * x + b + c
        y = (((((0.4 * y + 6.3) * y + 36.0) * y + 94.5) / c - y - 3.0) / b + 1.0) * x
        y = math.expm1(a * y * y)
    else:
        y = ((1.0 / (((df + 6.0) / (df * y) - 0.089 * d - 0.822) * (df + 2.0) * 3.0)
              + 0.5 / (df + 4.0)) * y - 1.0) * (df + 1.0) / (df + 2.0) + 1.0 / y  # fmt: skip
    return math.sqrt(df * y)


def t_quantile(q: float, df: int) -> float:
    """The ``q`` quantile (0 < q < 1) of Student's t with ``df >= 1`` degrees of freedom."""
    if not 0.0 < q < 1.0:
        raise ValueError(f"quantile level q={q!r} must lie in (0, 1)")
    if int(df) != df or df < 1:
        raise ValueError(f"degrees of freedom df={df!r} must be an integer >= 1")
    df = int(df)
    if q == 0.5:
        return 0.0
    p2 = 2.0 * min(q, 1.0 - q)  # two-sided tail probability
    if df > LARGE_DF:
        t = -NormalDist().inv_cdf(p2 / 2)
    else:
        t = _hill_start(p2, df)
        for _ in range(NEWTON_STEPS):
            step = (_t_sf2(t, df) - p2) / (2.0 * _t_pdf(t, df))
            t += step
            if abs(step) <= NEWTON_TOL * abs(t):
                break
    return t if q > 0.5 else -t


@dataclass(frozen=True)
class Summary:
    """Mean, sample standard deviation (ddof=1) and a two-sided t confidence interval."""

    n: int
    mean: float
    std: float
    ci95: tuple[float, float]
    """(low, high); NaN for fewer than 2 values (no spread to estimate)."""

    @property
    def half_width(self) -> float:
        return (self.ci95[1] - self.ci95[0]) / 2


def mean_ci(values: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE) -> Summary:
    """Mean of ``values`` with its t interval: ``mean ± t_{(1+c)/2, n-1} * std / sqrt(n)``."""
    x = np.asarray(values, dtype=float).ravel()
    if x.size == 0:
        raise ValueError("mean_ci needs at least one value")
    if not np.isfinite(x).all():
        raise ValueError("mean_ci got NaN or inf values")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence={confidence!r} must lie in (0, 1)")
    mean = float(x.mean())
    if x.size < 2:
        return Summary(1, mean, math.nan, (math.nan, math.nan))
    std = float(x.std(ddof=1))
    half = t_quantile(0.5 + confidence / 2, x.size - 1) * std / math.sqrt(x.size)
    return Summary(int(x.size), mean, std, (mean - half, mean + half))


def paired_ci(
    a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE
) -> Summary:
    """Mean of the paired differences ``a - b`` (same episodes) with its t interval."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"paired samples differ in shape: {x.shape} vs {y.shape}")
    return mean_ci(x - y, confidence)
