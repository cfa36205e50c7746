"""Multi-output recursive least squares with a variable forgetting factor (paper eq. 16-19).

Model: y(k) = Φᵀ(k) σ + noise, with σ (p,), Φ (p, m), y (m,) (the paper: p = 6 parameters,
m = 2 outputs, y = [i, 0]). The printed (16) has a minus sign and a trace; the consistent
multi-output form (NOTES.md) is

    e = y − Φᵀσ̂,   S = λI + ΦᵀPΦ,   K = PΦS⁻¹,   σ̂ ← σ̂ + K e,   P ← (P − KΦᵀP)/λ,

and the forgetting factor follows (19) read as λ(k) = (1 − μ)λ(k−1) + μ λ∞ (λ∞ = 1 is the
paper's: λ rises from λ0 towards 1, forgetting the start-up transient and then averaging).

Safeguards, so that P cannot wind up when the data carry no excitation (P grows as λ⁻ᵏ along
unexcited directions):

- Bounded trace: after each update, if tr P > ``trace_max``, P is scaled by trace_max / tr P.
  Scaling keeps P's shape (the directions stay as informative as the data made them) and the
  estimate unchanged.
- Reset policy: ``reset()`` puts P back to p0·I and λ to λ0 and keeps σ̂ as the prior; the
  self-tuning agent calls it at the start of each estimation window. A non-finite update
  (NaN in Φ or y) is refused and counted, the state unchanged.
- Fixed parameters: ``free`` selects the estimated entries; the others stay at their
  ``sigma0`` values, their contribution Φ_fixedᵀσ_fixed is moved to the output side, and P only
  spans the free entries (section 7 fixes σ1 and σ6).

The per-sample update is a compiled kernel (``rls_update``) working in place on
preallocated arrays; ``rls_update.py_func`` is the uncompiled reference.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rip_env.errors import InvalidOptionError

# layout of the scalar state vector of the kernel
LAM, N_UPDATES, N_REFUSED, TRACE = range(4)
N_SCALARS = 4


@numba.njit(cache=True, nogil=True)
def rls_update(
    theta: NDArray[np.float64],
    p: NDArray[np.float64],
    free: NDArray[np.int64],
    phi: NDArray[np.float64],
    y: NDArray[np.float64],
    scal: NDArray[np.float64],
    mu: float,
    lam_inf: float,
    trace_max: float,
    work: NDArray[np.float64],
    err_out: NDArray[np.float64],
) -> int:
    """One RLS step in place; returns 0 on success, 1 if the data were not finite (refused).

    Parameters
    ----------
    theta
        σ̂ (p_all,), all parameters; only ``theta[free]`` change.
    p
        Covariance (nf, nf) over the free parameters, nf = len(free).
    free
        Indices of the estimated parameters (nf,).
    phi
        Regressor Φ (p_all, m).
    y
        Output (m,), m ≤ 4.
    scal
        [λ, number of updates, number of refused samples, tr P]; λ is advanced by (19) first.
    work
        Scratch of at least 2·nf·m + nf + 16 floats.
    err_out
        Receives the a-priori error e = y − Φᵀσ̂ (m,).
    """
    pa = phi.shape[0]
    m = phi.shape[1]
    nf = free.shape[0]
    for i in range(pa):
        for j in range(m):
            if not math.isfinite(phi[i, j]):
                scal[N_REFUSED] += 1.0
                return 1
    for j in range(m):
        if not math.isfinite(y[j]):
            scal[N_REFUSED] += 1.0
            return 1
    lam = (1.0 - mu) * scal[LAM] + mu * lam_inf
    scal[LAM] = lam
    # a-priori error over all parameters (fixed ones included)
    for j in range(m):
        s = y[j]
        for i in range(pa):
            s -= phi[i, j] * theta[i]
        err_out[j] = s
    # PΦf (nf, m) in work[0 : nf*m]; ΦfᵀPΦf + λI (m, m) in a local 4x4
    off = 0
    for r in range(nf):
        for c in range(m):
            s = 0.0
            for k in range(nf):
                s += p[r, k] * phi[free[k], c]
            work[off + r * m + c] = s
    smat = np.empty((4, 4))
    for r in range(m):
        for c in range(m):
            s = 0.0
            for k in range(nf):
                s += phi[free[k], r] * work[off + k * m + c]
            smat[r, c] = s
        smat[r, r] += lam
    # invert the small symmetric positive-definite S (m ≤ 4) by Gauss-Jordan
    sinv = np.zeros((4, 4))
    for r in range(m):
        sinv[r, r] = 1.0
    for col in range(m):
        piv = smat[col, col]
        if not piv > 0.0:
            scal[N_REFUSED] += 1.0
            return 1
        for c in range(m):
            smat[col, c] /= piv
            sinv[col, c] /= piv
        for r in range(m):
            if r != col:
                fct = smat[r, col]
                for c in range(m):
                    smat[r, c] -= fct * smat[col, c]
                    sinv[r, c] -= fct * sinv[col, c]
    # K = PΦ S⁻¹ (nf, m) in work[nf*m : 2*nf*m]
    koff = nf * m
    for r in range(nf):
        for c in range(m):
            s = 0.0
            for k in range(m):
                s += work[off + r * m + k] * sinv[k, c]
            work[koff + r * m + c] = s
    for r in range(nf):
        s = 0.0
        for c in range(m):
            s += work[koff + r * m + c] * err_out[c]
        theta[free[r]] += s
    # P ← (P − K (PΦ)ᵀ)/λ  (ΦᵀP = (PΦ)ᵀ by symmetry), symmetrized against rounding drift
    tr = 0.0
    inv_lam = 1.0 / lam
    for r in range(nf):
        for c in range(r, nf):
            s = 0.0
            for k in range(m):
                s += work[koff + r * m + k] * work[off + c * m + k]
            s2 = 0.0
            for k in range(m):
                s2 += work[koff + c * m + k] * work[off + r * m + k]
            v = (p[r, c] - 0.5 * (s + s2)) * inv_lam
            p[r, c] = v
            p[c, r] = v
        tr += p[r, r]
    if tr > trace_max:
        f = trace_max / tr
        for r in range(nf):
            for c in range(nf):
                p[r, c] *= f
        tr = trace_max
    scal[TRACE] = tr
    scal[N_UPDATES] += 1.0
    return 0


class RLS:
    """Recursive least squares over ``n_params`` parameters and ``n_outputs`` outputs.

    Parameters
    ----------
    sigma0
        Initial estimate (n_params,); fixed parameters keep these values.
    free
        Indices of the estimated parameters (default: all).
    p0
        Initial covariance p0·I over the free parameters.
    lambda0, mu, lambda_inf
        Forgetting factor λ(0) and its recursion λ ← (1 − μ)λ + μ λ∞ (eq. 19).
    trace_max
        Cap on tr P (default 10·nf·p0).
    n_outputs
        m, rows of y (at most 4).
    """

    def __init__(
        self,
        sigma0: ArrayLike,
        *,
        free: ArrayLike | None = None,
        p0: float = 1e3,
        lambda0: float = 0.98,
        mu: float = 1e-3,
        lambda_inf: float = 1.0,
        trace_max: float | None = None,
        n_outputs: int = 2,
    ) -> None:
        s0 = np.asarray(sigma0, dtype=np.float64).copy()
        if s0.ndim != 1 or s0.size == 0 or not np.all(np.isfinite(s0)):
            raise InvalidOptionError(f"sigma0: expected a finite 1-D array, found {sigma0!r}")
        n = s0.size
        fr = np.arange(n) if free is None else np.asarray(free, dtype=np.int64).reshape(-1)
        if fr.size == 0 or len(set(fr.tolist())) != fr.size or fr.min() < 0 or fr.max() >= n:
            raise InvalidOptionError(
                f"free: expected distinct indices in [0, {n}), found {None if free is None else list(free)!r}"
            )
        for name, v, lo, hi in (
            ("lambda0", lambda0, 0.0, 1.0),
            ("mu", mu, 0.0, 1.0),
            ("lambda_inf", lambda_inf, 0.0, 1.0),
        ):
            if not (isinstance(v, (int, float)) and lo < v <= hi):
                raise InvalidOptionError(f"{name}: expected a number in ({lo}, {hi}], found {v!r}")
        if not (isinstance(p0, (int, float)) and math.isfinite(p0) and p0 > 0):
            raise InvalidOptionError(f"p0: expected a positive number, found {p0!r}")
        if not (isinstance(n_outputs, int) and 1 <= n_outputs <= 4):
            raise InvalidOptionError(f"n_outputs: expected an integer in [1, 4], found {n_outputs!r}")
        self.free = np.sort(fr)
        self.sigma0 = s0
        self.p0 = float(p0)
        self.lambda0 = float(lambda0)
        self.mu = float(mu)
        self.lambda_inf = float(lambda_inf)
        nf = self.free.size
        tm = 10.0 * nf * self.p0 if trace_max is None else float(trace_max)
        if not (math.isfinite(tm) and tm > 0):
            raise InvalidOptionError(f"trace_max: expected a positive number, found {trace_max!r}")
        self.trace_max = tm
        self.n_outputs = n_outputs
        self.theta = s0.copy()
        self.p = np.eye(nf) * self.p0
        self.scal = np.zeros(N_SCALARS)
        self.work = np.zeros(2 * nf * n_outputs + nf + 16)
        self.err = np.zeros(n_outputs)
        self.reset(s0)

    def reset(self, sigma: ArrayLike | None = None) -> None:
        """P ← p0·I, λ ← λ0; σ̂ ← ``sigma`` if given (fixed entries keep ``sigma0``)."""
        if sigma is not None:
            s = np.asarray(sigma, dtype=np.float64)
            if s.shape != self.theta.shape or not np.all(np.isfinite(s)):
                raise InvalidOptionError(
                    f"sigma: expected {self.theta.shape[0]} finite values, found {sigma!r}"
                )
            self.theta[self.free] = s[self.free]
        self.p[:] = np.eye(self.free.size) * self.p0
        self.scal[:] = (self.lambda0, 0.0, 0.0, self.p0 * self.free.size)

    def update(self, phi: NDArray[np.float64], y: NDArray[np.float64]) -> bool:
        """One step with regressor Φ (n_params, n_outputs) and output y (n_outputs,).

        Returns False (state unchanged) if Φ or y is not finite.
        """
        return rls_update(
            self.theta, self.p, self.free, phi, y, self.scal, self.mu, self.lambda_inf,
            self.trace_max, self.work, self.err,
        ) == 0

    @property
    def forgetting(self) -> float:
        """Current λ."""
        return float(self.scal[LAM])

    @property
    def trace(self) -> float:
        """Current tr P."""
        return float(self.scal[TRACE])

    @property
    def n_updates(self) -> int:
        return int(self.scal[N_UPDATES])

    @property
    def n_refused(self) -> int:
        return int(self.scal[N_REFUSED])
