"""Interval estimates and paired tests for the benchmark tables (issue 14, item 4).

- ``wilson``: the Wilson score interval of a success rate k/n (Wilson 1927). Unlike the normal
  approximation it stays inside [0, 1] and is not empty at k = 0 or k = n: 10/10 gives
  [0.72, 1], 5/10 gives [0.24, 0.76] (95 %).
- ``newcombe_difference``: the interval of a difference of two independent rates p1 − p2 from
  their Wilson intervals (Newcombe 1998, method 10), used by ``benchmarks/compare.py`` to
  compare two results files (runs on different code are independent samples).
- ``bootstrap_mean``: the percentile bootstrap interval of a mean (``scipy.stats.bootstrap``,
  fixed generator, so a table is reproducible).
- ``mcnemar_exact``: the exact McNemar test of two agents on paired episodes (same seed, same
  condition): under H0 each discordant pair (one agent up, the other down) goes either way with
  probability 1/2, so the two-sided p-value is the binomial test of b successes in b + c.

All levels are 95 % unless ``confidence`` says otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats as _st

from rip_env.errors import InvalidOptionError

CONFIDENCE = 0.95
"""Level of every interval of the benchmark tables."""
BOOTSTRAP_RESAMPLES = 2000
"""Resamples of ``bootstrap_mean`` (the percentile's Monte-Carlo error is then ~1 % of the width)."""


def _z(confidence: float) -> float:
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise InvalidOptionError(f"confidence: expected a number in (0, 1), found {confidence!r}")
    return float(_st.norm.ppf(0.5 + confidence / 2.0))


def _counts(k: int, n: int) -> tuple[int, int]:
    if isinstance(k, bool) or isinstance(n, bool) or not (isinstance(k, (int, np.integer)) and isinstance(n, (int, np.integer))):
        raise InvalidOptionError(f"counts: expected integers k, n, found {k!r}, {n!r}")
    if not (0 <= k <= n):
        raise InvalidOptionError(f"counts: expected 0 <= k <= n, found k = {k}, n = {n}")
    return int(k), int(n)


def wilson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval (lo, hi) of the rate k/n; (nan, nan) for n = 0.

    lo, hi = (p̂ + z²/2n ∓ z·sqrt(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n), p̂ = k/n.
    """
    k, n = _counts(k, n)
    z = _z(confidence)
    if n == 0:
        return math.nan, math.nan
    p = k / n
    denom = 1.0 + z * z / n
    centre = p + z * z / (2 * n)
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    lo = (centre - half) / denom
    hi = (centre + half) / denom
    # exact ends at k = 0 and k = n (the formula gives them up to rounding)
    return (0.0 if k == 0 else max(0.0, lo)), (1.0 if k == n else min(1.0, hi))


def newcombe_difference(
    k1: int, n1: int, k2: int, n2: int, confidence: float = CONFIDENCE
) -> tuple[float, float, float]:
    """(p1 − p2, lo, hi): Newcombe's hybrid score interval of a difference of independent rates.

    With (l1, u1), (l2, u2) the Wilson intervals: lo = d − sqrt((p1 − l1)² + (u2 − p2)²),
    hi = d + sqrt((u1 − p1)² + (p2 − l2)²).
    """
    k1, n1 = _counts(k1, n1)
    k2, n2 = _counts(k2, n2)
    if n1 == 0 or n2 == 0:
        return math.nan, math.nan, math.nan
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson(k1, n1, confidence)
    l2, u2 = wilson(k2, n2, confidence)
    d = p1 - p2
    return d, d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2), d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)


def bootstrap_mean(
    values: Sequence[float], confidence: float = CONFIDENCE, seed: int = 0
) -> tuple[float, float, float]:
    """(mean, lo, hi) of the finite ``values``: percentile bootstrap (``scipy.stats.bootstrap``).

    NaN values are left out. No value gives (nan, nan, nan); one value, or values that are all
    equal, give a zero-width interval (every resample has the same mean).
    """
    _z(confidence)
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    m = float(a.mean())
    if a.size == 1 or float(np.ptp(a)) == 0.0:
        return m, m, m
    res = _st.bootstrap((a,), np.mean, confidence_level=confidence, n_resamples=BOOTSTRAP_RESAMPLES,
                        method="percentile", rng=np.random.default_rng(seed))
    return m, float(res.confidence_interval.low), float(res.confidence_interval.high)


def bootstrap_difference(
    a: Sequence[float], b: Sequence[float], confidence: float = CONFIDENCE, seed: int = 0
) -> tuple[float, float, float]:
    """(mean(a) − mean(b), lo, hi): percentile bootstrap of a difference of independent means."""
    _z(confidence)
    x = np.asarray([v for v in a if v is not None and math.isfinite(v)], dtype=float)
    y = np.asarray([v for v in b if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0 or y.size == 0:
        return math.nan, math.nan, math.nan
    d = float(x.mean() - y.mean())
    if (x.size == 1 or np.ptp(x) == 0.0) and (y.size == 1 or np.ptp(y) == 0.0):
        return d, d, d

    def diff(u: np.ndarray, v: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.mean(u, axis=axis) - np.mean(v, axis=axis)

    res = _st.bootstrap((x, y), diff, confidence_level=confidence, n_resamples=BOOTSTRAP_RESAMPLES,
                        method="percentile", rng=np.random.default_rng(seed))
    return d, float(res.confidence_interval.low), float(res.confidence_interval.high)


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for b pairs where only the first agent succeeded and c
    where only the second did (the concordant pairs carry no information); 1.0 when b = c = 0."""
    b, _ = _counts(b, b + c)
    if b + c == 0:
        return 1.0
    return float(_st.binomtest(b, b + c, 0.5, alternative="two-sided").pvalue)


def paired_counts(first: Sequence[bool], second: Sequence[bool]) -> tuple[int, int]:
    """(b, c) of two paired outcome lists: b = first up and second down, c = the reverse."""
    if len(first) != len(second):
        raise InvalidOptionError(f"paired outcomes: expected lists of one length, found {len(first)} and {len(second)}")
    b = sum(1 for x, y in zip(first, second) if x and not y)
    c = sum(1 for x, y in zip(first, second) if y and not x)
    return b, c


def overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether the closed intervals a = (lo, hi) and b overlap."""
    return not (a[1] < b[0] or b[1] < a[0])
