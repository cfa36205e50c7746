"""Is a candidate model credible on the data? The guards in front of every redesign.

A ratio against the nominal model says nothing on a plant that differs from it, so a
candidate σ̂ is weighed against the samples of the window that produced it:

1. **Plausible**: finite, σ1, σ2, σ3 > 0, det = σ1σ2 − σ3²l1²/4 > 0, σ1..3 within a factor
   ``plausible_ratio`` of the nominal (a loose sanity bound, not the guard).
2. **Fit**: on the recent samples (the last ``recent_time`` of the window), the candidate
   explains at least ``fit_min`` of the filtered current's power, 1 − ‖y − Φᵀσ̂‖²/‖y‖² ≥ fit_min.
3. **Better than the model in use**: its prediction error on those samples is at most
   ``error_ratio_max`` times that of the model behind the current gain.
4. **Halves agree**: least squares on the first and on the second half of those samples
   (the free parameters, the fixed ones at their values) give σ2 and σ3 within
   ``agreement_tol`` (relative) of each other.
5. **Stability margin**: the new gain F makes A(σ) − B(σ)F stable with every eigenvalue's real
   part ≤ −``margin`` [1/s] for σ̂ *and* for both half-window fits, so that the gain is not
   tuned to one noisy estimate. The margin of the old gain on A(σ̂) is reported alongside.

Sufficient statistics instead of a sample buffer: the kernel ``accumulate`` adds each sample's
ΦΦᵀ (6 × 6), Φy (6), yᵀy and a count into one row of ``stats`` (n_segments, ``N_STAT``); the
agent switches rows every ``segment_time`` s (a ring), so that the squared error of any σ on
any run of segments is yᵀy − 2σᵀΦy + σᵀΦΦᵀσ, and a half-window fit is a 6 × 6 solve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from agents import validate as v
from rip_env.linear import linear_matrices

N_P = 6
ST_R, ST_B, ST_YY, ST_N = 0, N_P * N_P, N_P * N_P + N_P, N_P * N_P + N_P + 1
N_STAT = N_P * N_P + N_P + 2
"""Row layout of ``stats``: ΦΦᵀ (36, row-major), Φy (6), yᵀy, number of samples."""


@dataclass(frozen=True)
class CredibilityConfig:
    """Thresholds of the credibility checks (module docstring)."""

    plausible_ratio: float = 10.0
    """Accepted factor between σ̂1..3 and the nominal (> 1)."""
    fit_min: float = 0.5
    """Share of the filtered current's power the candidate must explain on recent samples, [0, 1)."""
    error_ratio_max: float = 1.05
    """Candidate's prediction error over the current model's, at most (> 0)."""
    agreement_tol: float = 0.15
    """Relative difference of σ2, σ3 between the half-window fits, at most (> 0)."""
    margin: float = 0.1
    """Required closed-loop stability margin −max Re λ of A(σ) − B(σ)F [1/s] (>= 0)."""
    recent_time: float = 2.0
    """Span of the recent samples the checks use [s] (> 0)."""
    segment_time: float = 0.25
    """Length of one statistics segment [s] (> 0, at most recent_time / 2)."""

    def __post_init__(self) -> None:
        v.real("credibility.plausible_ratio", self.plausible_ratio, lo=1.0, lo_open=True)
        v.real("credibility.fit_min", self.fit_min, lo=0.0, hi=1.0, hi_open=True)
        v.positive("credibility.error_ratio_max", self.error_ratio_max)
        v.positive("credibility.agreement_tol", self.agreement_tol)
        v.non_negative("credibility.margin", self.margin, "1/s")
        v.positive("credibility.recent_time", self.recent_time, "s")
        v.real("credibility.segment_time", self.segment_time, lo=0.0, hi=self.recent_time / 2, lo_open=True,
               unit="s")

    @property
    def n_segments(self) -> int:
        """Rows of the statistics ring: the recent span plus the segment being filled."""
        return int(math.ceil(self.recent_time / self.segment_time)) + 1


@numba.njit(cache=True, nogil=True)
def accumulate(stats: NDArray[np.float64], row: int, phi: NDArray[np.float64], y: NDArray[np.float64]) -> None:
    """Add one sample (Φ (6, m), y (m,)) to row ``row`` of ``stats`` (module docstring)."""
    m = phi.shape[1]
    for i in range(N_P):
        for j in range(N_P):
            s = 0.0
            for c in range(m):
                s += phi[i, c] * phi[j, c]
            stats[row, ST_R + i * N_P + j] += s
        s = 0.0
        for c in range(m):
            s += phi[i, c] * y[c]
        stats[row, ST_B + i] += s
    s = 0.0
    for c in range(m):
        s += y[c] * y[c]
    stats[row, ST_YY] += s
    stats[row, ST_N] += 1.0


def _parts(total: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], float, float]:
    return (total[ST_R:ST_B].reshape(N_P, N_P), total[ST_B:ST_YY], float(total[ST_YY]), float(total[ST_N]))


def squared_error(total: NDArray[np.float64], sig: NDArray[np.float64]) -> float:
    """Σ‖y − Φᵀσ‖² over the samples summed in ``total`` (N_STAT,)."""
    r, b, yy, _ = _parts(total)
    return float(max(yy - 2.0 * sig @ b + sig @ r @ sig, 0.0))


def least_squares(total: NDArray[np.float64], sig: NDArray[np.float64], free: NDArray[np.int64]) -> NDArray[np.float64] | None:
    """σ minimizing Σ‖y − Φᵀσ‖² over ``free`` entries (the others at ``sig``); None if singular."""
    r, b, _, n = _parts(total)
    if n < 1:
        return None
    fixed = np.array([i for i in range(N_P) if i not in set(free.tolist())], dtype=np.int64)
    rff = r[np.ix_(free, free)]
    rhs = b[free] - (r[np.ix_(free, fixed)] @ sig[fixed] if fixed.size else 0.0)
    scale = max(float(np.trace(rff)) / max(free.size, 1), 1e-300)
    try:
        sol = np.linalg.solve(rff + 1e-9 * scale * np.eye(free.size), rhs)
    except np.linalg.LinAlgError:
        return None
    out = sig.astype(np.float64).copy()
    out[free] = sol
    return out if np.all(np.isfinite(out)) else None


def window_fit(stats: NDArray[np.float64], order: list[int], sig: NDArray[np.float64],
               free: NDArray[np.int64]) -> NDArray[np.float64] | None:
    """Least-squares σ over the rows ``order`` of ``stats`` (the free entries; the others at
    ``sig``), or None with fewer than two segments or a singular fit."""
    if len(order) < 2:
        return None
    return least_squares(stats[order].sum(axis=0), np.asarray(sig, dtype=np.float64), free)


def closed_loop_margin(sig: NDArray[np.float64], gain: NDArray[np.float64], l1: float, g: float) -> float:
    """−max Re λ(A(σ) − B(σ)F) [1/s]: > 0 when u = −F x stabilizes the model σ."""
    s = np.asarray(sig, dtype=np.float64).copy()
    s[3:] = np.maximum(s[3:], 0.0)
    det = s[0] * s[1] - s[2] ** 2 * l1 * l1 / 4.0
    if not (np.all(np.isfinite(s)) and det > 0):
        return -math.inf
    a, b = linear_matrices(s, l1, g)
    lam = np.linalg.eigvals(a - b @ np.asarray(gain, dtype=np.float64).reshape(1, 4))
    return float(-np.max(lam.real))


@dataclass(frozen=True)
class Verdict:
    """Outcome of ``assess``: ``ok`` and a one-line ``reason`` with the figures."""

    ok: bool
    reason: str
    fit: float = math.nan
    """1 − ‖e‖²/‖y‖² of the candidate on the recent samples."""
    error_ratio: float = math.nan
    """Candidate's squared error over the current model's."""
    halves: tuple[float, float] = (math.nan, math.nan)
    """Relative differences of σ2 and σ3 between the half-window fits."""
    margin_new: float = math.nan
    """Worst −max Re λ of A(σ) − B(σ)F_new over σ̂ and the half fits [1/s]."""
    margin_old: float = math.nan
    """−max Re λ of A(σ̂) − B(σ̂)F_old [1/s] (information: < 0 means the old gain is failing)."""


def plausible(sig: NDArray[np.float64], nominal: NDArray[np.float64], l1: float, ratio: float) -> tuple[bool, str]:
    """Check 1 of the module docstring; (ok, reason)."""
    if not np.all(np.isfinite(sig)):
        return False, f"σ̂ not finite: {np.asarray(sig).tolist()}"
    s1, s2, s3 = float(sig[0]), float(sig[1]), float(sig[2])
    if not (s1 > 0 and s2 > 0 and s3 > 0):
        return False, f"expected σ1, σ2, σ3 > 0, found {s1:.4g}, {s2:.4g}, {s3:.4g}"
    det = s1 * s2 - s3 * s3 * l1 * l1 / 4.0
    if not det > 0:
        return False, f"expected det = σ1σ2 − σ3²l1²/4 > 0, found {det:.4g}"
    for j in range(3):
        q = float(sig[j]) / float(nominal[j])
        if not 1.0 / ratio <= q <= ratio:
            return False, f"σ̂{j + 1}/nominal = {q:.3g}, expected within [1/{ratio:g}, {ratio:g}]"
    return True, "plausible"


def assess(
    cfg: CredibilityConfig, candidate: NDArray[np.float64], gain_new: NDArray[np.float64],
    current: NDArray[np.float64], gain_old: NDArray[np.float64], stats: NDArray[np.float64],
    order: list[int], free: NDArray[np.int64], l1: float, g: float, halves: bool = True,
) -> Verdict:
    """Checks 2-5 of the module docstring on the rows ``order`` of ``stats`` (oldest first).

    ``candidate`` is σ̂ with its gain ``gain_new``; ``current`` is the model behind the gain in
    use ``gain_old``. Check 1 (``plausible``) comes first, in the agent. ``halves=False``
    skips check 4 and checks the margin on σ̂ alone (the agent's emergency redesign, when the
    old gain is visibly failing and the halves hold too few samples to mean anything).
    """
    rows = stats[order]
    total = rows.sum(axis=0)
    yy = float(total[ST_YY])
    margin_old = closed_loop_margin(candidate, gain_old, l1, g)
    if len(order) < 2 or yy <= 0.0:
        return Verdict(False, "not enough recent samples to judge the model", margin_old=margin_old)
    e_new = squared_error(total, candidate)
    e_cur = squared_error(total, current)
    fit = 1.0 - e_new / yy
    ratio = e_new / max(e_cur, 1e-300)
    half = len(order) // 2
    first = least_squares(rows[:half].sum(axis=0), candidate, free)
    second = least_squares(rows[half:].sum(axis=0), candidate, free)
    if first is None or second is None:
        return Verdict(False, "a half-window fit is singular", fit, ratio, margin_old=margin_old)
    diff = tuple(float(abs(first[j] - second[j]) / max(abs(candidate[j]), 1e-300)) for j in (1, 2))
    models = (candidate, first, second) if halves else (candidate,)
    margins = [closed_loop_margin(s, gain_new, l1, g) for s in models]
    m_new = float(min(margins))
    figs = dict(fit=fit, error_ratio=ratio, halves=(diff[0], diff[1]), margin_new=m_new, margin_old=margin_old)
    if fit < cfg.fit_min:
        return Verdict(False, f"the model explains {100 * fit:.0f} % of the current, expected >= "
                              f"{100 * cfg.fit_min:.0f} %", **figs)
    if ratio > cfg.error_ratio_max:
        return Verdict(False, f"prediction error {ratio:.3g} × that of the model in use, expected <= "
                              f"{cfg.error_ratio_max:g}", **figs)
    if halves and max(diff) > cfg.agreement_tol:
        return Verdict(False, f"half-window fits differ by {100 * diff[0]:.0f} % (σ2), {100 * diff[1]:.0f} % "
                              f"(σ3), expected <= {100 * cfg.agreement_tol:.0f} %", **figs)
    if m_new < cfg.margin:
        return Verdict(False, f"closed-loop margin {m_new:.3g} 1/s over σ̂ and the half fits, expected >= "
                              f"{cfg.margin:g}", **figs)
    return Verdict(True, f"credible: fit {100 * fit:.0f} %, error ratio {ratio:.2f}, halves "
                         f"{100 * diff[0]:.1f}/{100 * diff[1]:.1f} %, margin {m_new:.2f} 1/s", **figs)
