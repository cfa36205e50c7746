"""The eigenvalue gate: decide when the estimate σ̂ has settled (paper sections 6-7).

The individual estimates fluctuate with noise (the paper's Fig. 8), so the paper watches the
eigenvalues of the estimated model A(σ̂) of (9) instead (Figs. 9-10) and redesigns once they
converge. A(σ) has a zero first column (θ1 does not enter the dynamics), so one eigenvalue is
always 0 and the other three are the roots of the characteristic polynomial of the lower-right
3 × 3 block,

    p(λ) = λ³ − (a22 + a44) λ² + (a22 a44 − a43 − a24 a42) λ + (a22 a43 − a23 a42),

solved in closed form (``model_eigenvalues``; about 0.1 µs against several µs for a general
eigenvalue routine, so the gate can run every few samples).

Convergence rule: every ``every`` samples the three non-trivial eigenvalues, sorted by real
part then imaginary part, are stored in a ring buffer covering ``window`` samples; the gate is
converged when the buffer is full, every stored model was plausible, and every stored
eigenvalue vector λⱼ satisfies ‖λⱼ − λ_now‖ ≤ tol·‖λ_now‖.

Buffer layout ``buf`` (n_slots, 7): [Re λ1, Im λ1, Re λ2, Im λ2, Re λ3, Im λ3, valid].
State ``st`` (4,): [samples since reset, slots written, converged flag, last relative change].
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env.errors import InvalidOptionError

G_COUNT, G_WRITTEN, G_CONVERGED, G_CHANGE = range(4)
N_GATE_STATE = 4


@numba.njit(cache=True, nogil=True)
def model_eigenvalues(sig: NDArray[np.float64], l1: float, g: float, out: NDArray[np.float64]) -> bool:
    """Non-trivial eigenvalues of A(σ) of (9), written as [Re, Im] × 3 into ``out`` (6,).

    Sorted by real part, then imaginary part. Returns False (``out`` untouched) if det ≤ 0 or
    σ is not finite.
    """
    s1, s2, s3, s4, s5 = sig[0], sig[1], sig[2], sig[3], sig[4]
    det = s1 * s2 - s3 * s3 * l1 * l1 / 4.0
    if not (det > 0.0 and math.isfinite(det)):
        return False
    a22 = -s2 * s4 / det
    a23 = l1 * g * s3 * s3 / (2.0 * det)
    a24 = -l1 * s3 * s5 / (2.0 * det)
    a42 = -l1 * s3 * s4 / (2.0 * det)
    a43 = g * s1 * s3 / det
    a44 = -s1 * s5 / det
    c2 = -(a22 + a44)
    c1 = a22 * a44 - a43 - a24 * a42
    c0 = a22 * a43 - a23 * a42
    # one real root of λ³ + c2λ² + c1λ + c0 by Cardano / the trigonometric form
    p = c1 - c2 * c2 / 3.0
    q = 2.0 * c2 * c2 * c2 / 27.0 - c2 * c1 / 3.0 + c0
    disc = q * q / 4.0 + p * p * p / 27.0
    if disc >= 0.0:
        sq = math.sqrt(disc)
        t = np.cbrt(-q / 2.0 + sq) + np.cbrt(-q / 2.0 - sq)
    else:
        rr = math.sqrt(-p / 3.0)
        arg = max(-1.0, min(1.0, -q / (2.0 * rr * rr * rr)))
        t = 2.0 * rr * math.cos(math.acos(arg) / 3.0)
    r = t - c2 / 3.0
    # polish the root (Cardano loses digits when terms cancel)
    for _ in range(3):
        f = ((r + c2) * r + c1) * r + c0
        df = (3.0 * r + 2.0 * c2) * r + c1
        if df == 0.0:
            break
        r -= f / df
    # deflate: λ² + bλ + c
    b = c2 + r
    c = c1 + r * b
    dq = b * b - 4.0 * c
    if dq >= 0.0:
        sq = math.sqrt(dq)
        # numerically stable quadratic roots
        qq = -0.5 * (b + math.copysign(sq, b))
        re0, re1, re2 = r, qq, (c / qq if qq != 0.0 else 0.0)
        im0, im1, im2 = 0.0, 0.0, 0.0
    else:
        sq = math.sqrt(-dq)
        re0, re1, re2 = r, -0.5 * b, -0.5 * b
        im0, im1, im2 = 0.0, -0.5 * sq, 0.5 * sq
    # sort the three by (re, im): three compare-exchanges
    if re1 < re0 or (re1 == re0 and im1 < im0):
        re0, re1, im0, im1 = re1, re0, im1, im0
    if re2 < re1 or (re2 == re1 and im2 < im1):
        re1, re2, im1, im2 = re2, re1, im2, im1
        if re1 < re0 or (re1 == re0 and im1 < im0):
            re0, re1, im0, im1 = re1, re0, im1, im0
    out[0], out[1], out[2], out[3], out[4], out[5] = re0, im0, re1, im1, re2, im2
    return True


@numba.njit(cache=True, nogil=True)
def gate_update(
    sig: NDArray[np.float64], l1: float, g: float, every: int, tol: float,
    buf: NDArray[np.float64], st: NDArray[np.float64], now: NDArray[np.float64],
) -> bool:
    """Advance the gate by one sample; returns the converged flag. ``now`` (6,) is scratch
    that receives the latest eigenvalues when they are computed."""
    st[G_COUNT] += 1.0
    if int(st[G_COUNT]) % every != 0:
        return st[G_CONVERGED] > 0.0
    n = buf.shape[0]
    slot = int(st[G_WRITTEN]) % n
    ok = model_eigenvalues(sig, l1, g, now)
    for k in range(6):
        buf[slot, k] = now[k] if ok else math.nan
    buf[slot, 6] = 1.0 if ok else 0.0
    st[G_WRITTEN] += 1.0
    if st[G_WRITTEN] < n or not ok:
        st[G_CONVERGED] = 0.0
        st[G_CHANGE] = math.inf
        return False
    norm = 0.0
    for k in range(6):
        norm += now[k] * now[k]
    norm = math.sqrt(norm)
    worst = 0.0
    valid = True
    for j in range(n):
        if buf[j, 6] < 0.5:
            valid = False
            break
        d = 0.0
        for k in range(6):
            e = buf[j, k] - now[k]
            d += e * e
        worst = max(worst, math.sqrt(d))
    change = worst / max(norm, 1e-300) if valid else math.inf
    st[G_CHANGE] = change
    st[G_CONVERGED] = 1.0 if (valid and change <= tol) else 0.0
    return st[G_CONVERGED] > 0.0


class EigenvalueGate:
    """Tracks the eigenvalues of A(σ̂) and reports convergence (module docstring).

    Parameters
    ----------
    l1, g
        Arm length [m] and gravity [m/s²] of (9).
    window
        Convergence window [samples].
    every
        Evaluate the eigenvalues every this many samples.
    tol
        Relative tolerance on the eigenvalue vector over the window.
    """

    def __init__(self, l1: float, g: float, *, window: int = 500, every: int = 10, tol: float = 0.02) -> None:
        if not (isinstance(every, int) and every >= 1):
            raise InvalidOptionError(f"gate every: expected an integer >= 1, found {every!r}")
        if not (isinstance(window, int) and window >= 2 * every):
            raise InvalidOptionError(f"gate window: expected an integer >= 2·every = {2 * every}, found {window!r}")
        if not (isinstance(tol, (int, float)) and 0 < tol < 1):
            raise InvalidOptionError(f"gate tol: expected a number in (0, 1), found {tol!r}")
        self.l1, self.g = float(l1), float(g)
        self.window, self.every, self.tol = window, every, float(tol)
        self.buf = np.full((window // every, 7), math.nan)
        self.st = np.zeros(N_GATE_STATE)
        self.now = np.full(6, math.nan)
        self.reset()

    def reset(self) -> None:
        self.buf[:] = math.nan
        self.buf[:, 6] = 0.0
        self.st[:] = (0.0, 0.0, 0.0, math.inf)
        self.now[:] = math.nan

    def update(self, sig: NDArray[np.float64]) -> bool:
        """One sample with the current estimate σ̂ (6,); returns whether the gate is converged."""
        return bool(gate_update(sig, self.l1, self.g, self.every, self.tol, self.buf, self.st, self.now))

    @property
    def converged(self) -> bool:
        return bool(self.st[G_CONVERGED] > 0.0)

    @property
    def change(self) -> float:
        """Largest relative eigenvalue change over the window at the last evaluation."""
        return float(self.st[G_CHANGE])

    def eigenvalues(self) -> NDArray[np.complex128]:
        """The latest non-trivial eigenvalues (3,) (NaN before the first evaluation)."""
        return self.now[0::2] + 1j * self.now[1::2]
