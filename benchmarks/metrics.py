"""Benchmark metrics: pure functions over one episode's trajectory, and their aggregation.

Every function takes arrays sampled at the control period, in the order time first:

- ``t``: sample times [s], shape (n,), increasing;
- ``theta1``, ``theta2``: true arm and pendulum angles [rad], shape (n,);
- ``current``: true motor current [A], shape (n,);
- ``sigma_hat``, ``sigma``: estimated and true basic parameters, shape (n, 6), in the order
  [σ1 A s², σ2 A s², σ3 A s²/m, σ4 A s, σ5 A s, σ6 A];
- ``gain``: the agent's feedback gain F, shape (n, 4), for u = −F x with
  x = [θ1, θ̇1, θ2, θ̇2].

Integrals are left Riemann sums with the sample period ``dt`` [s] (a sample stands for the
control period that follows it), so that a constant signal c over n samples integrates to
exactly n·dt·c. Nothing here reads a clock or a file: the functions are tested on hand-made
trajectories whose answers are known (``tests/test_metrics.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rip_env.errors import InvalidOptionError

LENGTH_PARAMETERS: tuple[int, ...] = (1, 2)
"""Indices of σ2 and σ3 in σ: the parameters the extension changes (the others stay put)."""

LATENCY_EDGES_US: NDArray[np.float64] = np.logspace(-1.0, 6.0, 701)
"""Bin edges of the predict-latency histogram [µs]: 0.1 µs to 1 s, 100 bins per decade
(a bin spans 2.3 %, so a quantile read from it is within 2.3 % of the exact one)."""


def _vector(x: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise InvalidOptionError(f"{name}: expected a 1-D array, found shape {a.shape}")
    return a


def _positive_dt(dt: float) -> float:
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
        raise InvalidOptionError(f"dt: expected a positive sample period [s], found {dt!r}")
    return float(dt)


def integral_square(x: ArrayLike, dt: float) -> float:
    """ISE = Σ x_k² · dt  [unit² s]; 0 for an empty signal.

    Parameters
    ----------
    x
        Samples, shape (n,) (for θ2: [rad], giving rad² s).
    dt
        Sample period [s].
    """
    a = _vector(x, "x")
    return float(np.dot(a, a) * _positive_dt(dt))


def rms(x: ArrayLike) -> float:
    """Root mean square of the samples, shape (n,); NaN for an empty signal."""
    a = _vector(x, "x")
    if a.size == 0:
        return math.nan
    return float(math.sqrt(np.dot(a, a) / a.size))


def peak_abs(x: ArrayLike) -> float:
    """max |x_k|; NaN for an empty signal."""
    a = _vector(x, "x")
    if a.size == 0:
        return math.nan
    return float(np.max(np.abs(a)))


def time_upright(n_steps: int, dt: float) -> float:
    """Time the pendulum stayed up [s]: ``n_steps`` control periods of ``dt`` [s] each.

    An episode that ends by termination after its k-th step was up for k·dt; one that ran its
    whole horizon was up for the horizon.
    """
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
        raise InvalidOptionError(f"n_steps: expected a non-negative integer, found {n_steps!r}")
    return float(n_steps) * _positive_dt(dt)


def relative_error(
    sigma_hat: ArrayLike, sigma: ArrayLike, indices: Sequence[int] = LENGTH_PARAMETERS
) -> NDArray[np.float64]:
    """max over ``indices`` of |σ̂_j − σ_j| / |σ_j| at every sample, shape (n,) [fraction].

    ``sigma_hat`` and ``sigma`` have shape (n, 6) (or (6,) for one sample, giving shape (1,)).
    A NaN estimate gives NaN at that sample.
    """
    sh = np.atleast_2d(np.asarray(sigma_hat, dtype=float))
    s = np.atleast_2d(np.asarray(sigma, dtype=float))
    if sh.shape != s.shape or sh.shape[1] != 6:
        raise InvalidOptionError(
            f"sigma_hat, sigma: expected two arrays of shape (n, 6), found {sh.shape} and {s.shape}"
        )
    idx = list(indices)
    return np.max(np.abs(sh[:, idx] - s[:, idx]) / np.abs(s[:, idx]), axis=1)


def final_estimation_error(
    sigma_hat: ArrayLike, sigma: ArrayLike, indices: Sequence[int] = LENGTH_PARAMETERS
) -> float:
    """Relative error of σ̂ at the last sample (``relative_error``) [fraction]; NaN if none."""
    e = relative_error(sigma_hat, sigma, indices)
    return float(e[-1]) if e.size else math.nan


def settle_time(t: ArrayLike, x: ArrayLike, tol: float) -> float:
    """First time [s] from which ``x`` stays within ``tol`` of its final value.

    Used on the true extension d [m] to find when the last extension move ended. Returns
    ``t[0]`` for a signal that never leaves the band, NaN for an empty signal.
    """
    ta, xa = _vector(t, "t"), _vector(x, "x")
    if ta.shape != xa.shape:
        raise InvalidOptionError(f"t, x: expected equal shapes, found {ta.shape} and {xa.shape}")
    if ta.size == 0:
        return math.nan
    outside = np.flatnonzero(np.abs(xa - xa[-1]) > tol)
    if outside.size == 0:
        return float(ta[0])
    k = int(outside[-1]) + 1
    return float(ta[k]) if k < ta.size else math.nan


def time_to_converge(
    t: ArrayLike,
    error: ArrayLike,
    tol: float,
    start: float,
) -> float:
    """Time [s] after ``start`` [s] from which ``error`` stays at or below ``tol`` to the end.

    Parameters
    ----------
    t
        Sample times [s], shape (n,).
    error
        An error signal (for example ``relative_error``), shape (n,); NaN counts as not
        converged.
    tol
        Tolerance, in the unit of ``error``.
    start
        Time [s] the clock starts from (for example the end of the last extension move).

    Returns
    -------
    The delay [s] (0 if already converged at ``start``), or NaN if the error is above ``tol``
    at the last sample, or ``start`` is NaN.
    """
    ta, ea = _vector(t, "t"), _vector(error, "error")
    if ta.shape != ea.shape:
        raise InvalidOptionError(f"t, error: expected equal shapes, found {ta.shape} and {ea.shape}")
    if ta.size == 0 or math.isnan(start):
        return math.nan
    bad = ~(ea <= tol)
    if bad[-1]:
        return math.nan
    window = ta >= start
    bad_after = np.flatnonzero(bad & window)
    if bad_after.size == 0:
        return 0.0
    k = int(bad_after[-1]) + 1
    return float(ta[k] - start)


def count_redesigns(gain: ArrayLike) -> int:
    """Number of samples at which the gain differs from the previous sample's, shape (n, m).

    Rows that are entirely NaN (no gain yet) are skipped, so the first gain an agent sets
    does not count; a gain that changes twice counts twice.
    """
    g = np.asarray(gain, dtype=float)
    if g.ndim != 2:
        raise InvalidOptionError(f"gain: expected a 2-D array (n, m), found shape {g.shape}")
    g = g[~np.all(np.isnan(g), axis=1)]
    if g.shape[0] < 2:
        return 0
    changed = np.any(g[1:] != g[:-1], axis=1)
    return int(np.count_nonzero(changed))


def latency_histogram(samples_us: ArrayLike) -> NDArray[np.int64]:
    """Counts of latency samples [µs] in the bins of ``LATENCY_EDGES_US``, shape (700,).

    Samples below the first edge go into the first bin and above the last into the last, so
    every sample is counted. Histograms of several episodes add.
    """
    s = _vector(samples_us, "samples_us")
    clipped = np.clip(s, LATENCY_EDGES_US[0], LATENCY_EDGES_US[-1] * (1 - 1e-12))
    counts, _ = np.histogram(clipped, bins=LATENCY_EDGES_US)
    return counts.astype(np.int64)


def histogram_quantile(counts: ArrayLike, q: float) -> float:
    """The ``q``-quantile [µs] of a ``latency_histogram`` (geometric centre of its bin).

    NaN for an empty histogram.
    """
    c = np.asarray(counts, dtype=np.int64)
    if c.shape != (LATENCY_EDGES_US.size - 1,):
        raise InvalidOptionError(
            f"counts: expected shape ({LATENCY_EDGES_US.size - 1},), found {c.shape}"
        )
    if not 0.0 <= q <= 1.0:
        raise InvalidOptionError(f"q: expected a quantile in [0, 1], found {q!r}")
    total = int(c.sum())
    if total == 0:
        return math.nan
    # The smallest bin whose cumulative count reaches q·total (at least one sample).
    rank = max(1, math.ceil(q * total))
    k = int(np.searchsorted(np.cumsum(c), rank))
    return float(math.sqrt(LATENCY_EDGES_US[k] * LATENCY_EDGES_US[k + 1]))


def nanmean(values: Sequence[float]) -> float:
    """Mean of the finite values; NaN when there are none (no warning)."""
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else math.nan


def nanmedian(values: Sequence[float]) -> float:
    """Median of the finite values; NaN when there are none (no warning)."""
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else math.nan
