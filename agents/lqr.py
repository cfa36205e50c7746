"""Linear-quadratic regulator design: continuous Riccati by the Hamiltonian, and sampled data.

The paper (section 4.1) solves the Riccati equation "by the eigenvector method using the
Hamilton matrix". For ẋ = A x + B u with cost ∫ xᵀQx + uᵀRu dt the Hamiltonian is

    H = [[ A, -G ],
         [-Q, -Aᵀ]],      G = B R⁻¹ Bᵀ,

and if the columns of [U1; U2] (2n × n) span its stable invariant subspace, the stabilizing
solution of AᵀX + XA − XGX + Q = 0 is X = U2 U1⁻¹, the gain is F = R⁻¹BᵀX and the control
u = −F x (the paper's sign convention: Table 2 gives F = [−0.98, −1.5, 35.9, 6.61]).

Two ways to get the subspace are offered:

- ``method="eigen"`` (default, the paper's): the n eigenvectors of H with negative real part,
  computed by LAPACK's real dgeev called from compiled code (``_lqr_kernel``). A complex pair's
  eigenvectors v, v̄ enter as Re v, Im v, which span the same real subspace, so U1, U2 and X are
  real and no complex arithmetic is compiled. Eigenvectors of a non-normal matrix can be nearly
  parallel, so the condition number of U1 is checked (cond∞, within a factor n of cond₂); a
  redesign costs a few tens of microseconds, which is what the self-tuning agent needs.
- ``method="schur"``: the ordered real Schur form of H (``scipy.linalg.schur(sort="lhp")``),
  the numerically sound reference, orthonormal basis of the same subspace.

Every result is verified before it is returned: X finite, symmetric, the relative Riccati
residual small, and the closed loop A − BF strictly stable. Nothing returns a silently wrong
gain; failures raise the exceptions of this module.

Sampled-data design: ``zoh`` discretizes (A, B) with a zero-order hold (``zoh_kernel``: the
same, compiled, for the redesigns); ``dlqr`` solves the discrete Riccati equation by the ordered
QZ decomposition of the symplectic pencil (``dare(method="qz")``), or by the eigenvector method
on the symplectic matrix (``method="eigen"``, compiled ``_dare_eigen``: the discrete counterpart
of the paper's method, used by the Kalman observer's redesigns in ``agents.observer``);
``sampled_lqr`` designs the digital controller that minimizes the *continuous* cost over a
ZOH input (the weights are integrated over one period, Van Loan's method), so that its gain
tends to the continuous one as the period goes to zero.

Matrix orders everywhere: A (n, n), B (n, m), Q (n, n), R (m, m), F (m, n), X (n, n).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import scipy.linalg
import scipy.linalg.lapack
from numba.extending import overload
from numba.np.linalg import _LAPACK
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LQRError",
    "DesignInputError",
    "NotStabilizableError",
    "IllConditionedError",
    "care",
    "lqr",
    "zoh",
    "zoh_kernel",
    "expm_kernel",
    "dare",
    "dlqr",
    "sampled_lqr",
    "sampled_weights",
    "riccati_residual",
    "RESIDUAL_TOL",
    "raise_for_status",
    "COND_MAX",
]

RESIDUAL_TOL = 1e-8
"""Largest accepted relative Riccati residual ‖AᵀX + XA − XGX + Q‖ / (‖AᵀX‖ + ‖XA‖ + ‖XGX‖ + ‖Q‖)."""
COND_MAX = 1e10
"""Largest accepted condition number of U1 (the top block of the stable-subspace basis)."""
IMAG_AXIS_TOL = 1e-9
"""A Hamiltonian eigenvalue with |Re λ| ≤ IMAG_AXIS_TOL·‖H‖ counts as on the imaginary axis."""


class LQRError(ArithmeticError):
    """Base class of the design failures of this module (not raised itself)."""


class DesignInputError(ValueError):
    """A design input has the wrong shape, is not finite, or Q/R are not valid weights."""


class NotStabilizableError(LQRError):
    """(A, B) is not stabilizable, or (A, Q) has unobservable modes on the stability boundary.

    The Hamiltonian then has eigenvalues on the imaginary axis (or the discrete pencil on the
    unit circle) and no stabilizing Riccati solution exists.
    """


class IllConditionedError(LQRError):
    """The stable subspace is numerically ill-conditioned or the Riccati residual is too large."""


# ---------------------------------------------------------------------------- validation
def _matrix(name: str, value: ArrayLike, shape: tuple[int, int]) -> NDArray[np.float64]:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise DesignInputError(f"{name}: expected a real array of shape {shape}, found {value!r}") from e
    if m.ndim == 0 and shape == (1, 1):
        m = m.reshape(1, 1)
    if m.shape != shape:
        raise DesignInputError(f"{name}: expected shape {shape}, found shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise DesignInputError(f"{name}: expected finite entries, found {m.tolist()!r}")
    return m


def _check_inputs(
    a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    a_arr = np.asarray(a, dtype=np.float64) if not isinstance(a, np.ndarray) else a
    if a_arr.ndim != 2 or a_arr.shape[0] != a_arr.shape[1] or a_arr.shape[0] == 0:
        raise DesignInputError(f"A: expected a square (n, n) matrix, found shape {np.shape(a)}")
    n = a_arr.shape[0]
    b_arr = np.asarray(b, dtype=np.float64)
    if b_arr.ndim == 1 and b_arr.shape[0] == n:
        b_arr = b_arr.reshape(n, 1)
    if b_arr.ndim != 2 or b_arr.shape[0] != n or b_arr.shape[1] == 0:
        raise DesignInputError(f"B: expected shape ({n}, m), found shape {b_arr.shape}")
    m = b_arr.shape[1]
    a_m = _matrix("A", a_arr, (n, n))
    b_m = _matrix("B", b_arr, (n, m))
    q_m = _matrix("Q", q, (n, n))
    r_m = _matrix("R", r, (m, m))
    for name, w in (("Q", q_m), ("R", r_m)):
        if not np.allclose(w, w.T, rtol=1e-12, atol=1e-14 * max(1.0, float(np.abs(w).max()))):
            raise DesignInputError(f"{name}: expected a symmetric matrix, found {w.tolist()!r}")
    qe = np.linalg.eigvalsh(0.5 * (q_m + q_m.T))
    if qe.min() < -1e-12 * max(1.0, float(np.abs(qe).max())):
        raise DesignInputError(f"Q: expected positive semidefinite, found eigenvalues {qe.tolist()}")
    re = np.linalg.eigvalsh(0.5 * (r_m + r_m.T))
    if re.min() <= 0.0:
        raise DesignInputError(f"R: expected positive definite, found eigenvalues {re.tolist()}")
    return a_m, b_m, 0.5 * (q_m + q_m.T), 0.5 * (r_m + r_m.T)


# ---------------------------------------------------------------------------- small dense algebra
# The compiled designs use these loops instead of numba's ``@`` (BLAS), ``np.linalg.solve`` /
# ``inv`` / ``det`` and whole-array expressions: on matrices of order 1 to 8 the redesign is as
# fast with them (``benchmarks/perf_agents.py``), and they compile in a fraction of a second,
# where numba's ``solve`` alone took about 4 s of a cold start and the shape-error messages of
# its array expressions about 2.7 s (``benchmarks/cold_start.py``).
@numba.njit(cache=True, nogil=True)
def _mm(a: NDArray[Any], b: NDArray[Any]) -> NDArray[Any]:
    """The product A B (n, k) × (k, m) of two small matrices of one dtype, as a new C array."""
    n, k = a.shape
    m = b.shape[1]
    out = np.zeros((n, m), dtype=a.dtype)
    for i in range(n):
        for p in range(k):
            aip = a[i, p]
            for j in range(m):
                out[i, j] += aip * b[p, j]
    return out


@numba.njit(cache=True, nogil=True)
def _solve(a: NDArray[Any], b: NDArray[Any]) -> tuple[bool, NDArray[Any]]:
    """(regular, X) with A X = B for a small square A (n, n) and B (n, m) of one dtype.

    Gaussian elimination with partial pivoting (largest |a_ik| in the column), then back
    substitution. ``regular`` is False, and X undefined, if a pivot is exactly 0; callers that
    need a margin check cond(A) first.
    """
    n = a.shape[0]
    m = b.shape[1]
    lu = np.empty((n, n), dtype=a.dtype)
    x = np.empty((n, m), dtype=a.dtype)
    for i in range(n):
        for j in range(n):
            lu[i, j] = a[i, j]
        for j in range(m):
            x[i, j] = b[i, j]
    for k in range(n):
        p = k
        big = abs(lu[k, k])
        for i in range(k + 1, n):
            if abs(lu[i, k]) > big:
                big = abs(lu[i, k])
                p = i
        if big == 0.0:
            return False, x
        if p != k:
            for j in range(n):
                lu[k, j], lu[p, j] = lu[p, j], lu[k, j]
            for j in range(m):
                x[k, j], x[p, j] = x[p, j], x[k, j]
        for i in range(k + 1, n):
            f = lu[i, k] / lu[k, k]
            for j in range(k + 1, n):
                lu[i, j] -= f * lu[k, j]
            for j in range(m):
                x[i, j] -= f * x[k, j]
    for k in range(n - 1, -1, -1):
        for j in range(m):
            acc = x[k, j]
            for i in range(k + 1, n):
                acc -= lu[k, i] * x[i, j]
            x[k, j] = acc / lu[k, k]
    return True, x


@numba.njit(cache=True, nogil=True)
def _eye(n: int) -> NDArray[np.float64]:
    """The identity (n, n)."""
    out = np.zeros((n, n))
    for i in range(n):
        out[i, i] = 1.0
    return out


# ---------------------------------------------------------------------------- both
_GEEV = _LAPACK().numba_ez_rgeev(numba.float64)
"""LAPACK's dgeev as numba binds it (scipy's LAPACK, workspace handled by numba's helper): the
one eigenvalue routine of the compiled designs. Called directly, not through numba's
``np.linalg.eig`` / ``eigvals`` / ``cond`` and a complex solve: with them the two design kernels
compiled in 7.4–9.1 s, without them in 4.9–6.2 s (``benchmarks/cold_start.py --case self_tuning``,
interleaved runs of both versions, 2026-12-24)."""
_D = ord("d")
_V = ord("V")
_N = ord("N")
_LWORK: dict[int, int] = {}
"""dgeev's optimal workspace by order n, for ``_eig``'s Python path."""


def _eig(m: NDArray[np.float64], wr: NDArray[np.float64], wi: NDArray[np.float64],
         vr: NDArray[np.float64]) -> int:
    """Eigenvalues wr + i·wi (n,) of the real matrix ``m`` (n, n), and its right eigenvectors
    in the rows of ``vr`` (n, n), packed as LAPACK packs them: row j is v_j for a real
    eigenvalue, rows j, j + 1 are Re v, Im v of the pair w_j, w_j+1 = conj(w_j), wi[j] > 0.
    (The vectors are always computed: a flag would compile a second copy for each literal
    value, and on the 4 × 4 closed loop they cost a microsecond or two.)

    Returns 0, or 6 if ``m`` has a non-finite entry (not passed to LAPACK), 7 if dgeev failed
    (its QR algorithm did not converge). In compiled code the overload below calls dgeev
    directly on a column-order copy; from Python (a kernel's ``py_func``,
    ``NUMBA_DISABLE_JIT=1``) this body calls the same LAPACK routine through scipy
    (tests/test_design_kernels.py: the same bits).
    """
    if not np.all(np.isfinite(m)):
        return 6
    n = m.shape[0]
    lwork = _LWORK.get(n)
    if lwork is None:
        # the optimal workspace, which numba's helper also asks dgeev for: with scipy's default
        # (4n) the eigenvectors differ in the last bits
        lwork = _LWORK[n] = int(scipy.linalg.lapack.dgeev_lwork(n, compute_vl=0, compute_vr=1)[0])
    w_r, w_i, _, v, info = scipy.linalg.lapack.dgeev(m, compute_vl=0, compute_vr=1, lwork=lwork)
    if info != 0:
        return 7
    wr[:] = w_r
    wi[:] = w_i
    vr[:] = v.T
    return 0


@overload(_eig)
def _eig_overload(m, wr, wi, vr):  # type: ignore[no-untyped-def]
    # (numba compares the argument lists of these two functions)
    def impl(m, wr, wi, vr):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
        n = m.shape[0]
        mt = np.empty((n, n))  # mᵀ in C order: m in LAPACK's column order (overwritten by dgeev)
        for i in range(n):
            for j in range(n):
                if not math.isfinite(m[i, j]):
                    return 6
                mt[j, i] = m[i, j]
        vl = np.empty((1, 1))
        info = _GEEV(_D, _N, _V, n, mt.ctypes, n, wr.ctypes, wi.ctypes, vl.ctypes, 1, vr.ctypes, n)
        # the work arrays are used after the call so that numba keeps them alive through it
        return 0 if info == 0 and vl.shape[0] == 1 and mt.shape[0] == n else 7

    return impl


@numba.njit(cache=True, nogil=True)
def _norm1(m: NDArray[np.float64]) -> float:
    """The 1-norm (largest column sum of |m_ij|) of a matrix."""
    out = 0.0
    for j in range(m.shape[1]):
        col = 0.0
        for i in range(m.shape[0]):
            col += abs(m[i, j])
        out = max(out, col)
    return out


@numba.njit(cache=True, nogil=True)
def _stable_subspace_solution(
    margin: NDArray[np.float64], vr: NDArray[np.float64], n: int, tol: float,
    x_out: NDArray[np.float64],
) -> tuple[int, float]:
    """X = U2 U1⁻¹ from a real basis [U1; U2] of the stable invariant subspace of a Hamiltonian
    or symplectic matrix (2n, 2n), taken from its eigenvectors ``vr`` as ``_eig`` packs them.

    ``margin`` (2n,) is each eigenvalue's distance past the stability boundary: Re w for a
    Hamiltonian, |w| − 1 for a symplectic matrix; stable means margin < 0, and none may lie
    within ``tol`` of 0. A conjugate pair has one margin, so its two rows (Re v, Im v) are taken
    together and the basis is real: X comes out real without a complex solve. Writes X
    (symmetrized) into ``x_out``; returns (status, cond∞(U1) = ‖U1‖∞‖U1⁻¹‖∞, which is within a
    factor n of the 2-norm condition number). Status 0 = success, 1 = an eigenvalue within
    ``tol`` of the boundary / not n stable ones / U1 numerically singular (cond ≥ 1e14: not
    stabilizable), 2 = U1 ill-conditioned (cond ≥ ``COND_MAX``), 6 = X not finite.
    """
    u1t = np.empty((n, n))
    u2t = np.empty((n, n))
    k = 0
    for j in range(2 * n):
        if abs(margin[j]) <= tol:
            return 1, math.inf
        if margin[j] < 0.0:
            if k == n:
                return 1, math.inf
            for i in range(n):
                u1t[k, i] = vr[j, i]
                u2t[k, i] = vr[j, n + i]
            k += 1
    if k != n:
        return 1, math.inf
    regular, u1t_inv = _solve(u1t, _eye(n))
    if not regular:
        return 1, math.inf
    c = _norm1(u1t) * _norm1(u1t_inv)  # cond₁(U1ᵀ) = cond∞(U1)
    if not c < 1e14:
        # numerically singular U1: a stable mode with no state component, which is what an
        # uncontrollable unstable mode of (A, B) produces
        return 1, c
    if not c < COND_MAX:
        return 2, c
    # X = U2 U1⁻¹  ⇔  U1ᵀ Xᵀ = U2ᵀ, solved rather than multiplied by the inverse above (which
    # is only for the condition number): elimination is the more accurate of the two
    regular, xt = _solve(u1t, u2t)
    if not regular:
        return 1, c
    status = 0
    for i in range(n):
        for j in range(n):
            # symmetrize: the exact solution is symmetric, rounding is not
            x_out[i, j] = 0.5 * (xt[j, i] + xt[i, j])
            if not math.isfinite(x_out[i, j]):
                status = 6
    return status, c


# ---------------------------------------------------------------------------- continuous
@numba.njit(cache=True, nogil=True)
def _lqr_kernel(
    a: NDArray[np.float64], b: NDArray[np.float64], q: NDArray[np.float64], r: NDArray[np.float64],
    f_out: NDArray[np.float64], x_out: NDArray[np.float64], poles_out: NDArray[np.complex128],
) -> tuple[int, float, float]:
    """Compiled, verified eigenvector-method LQR (``lqr`` and the self-tuning agent's redesign).

    Inputs are assumed validated (shapes, finiteness, R positive definite). Writes F (m, n),
    X (n, n) and the closed-loop poles (n,). Returns (status, relative residual, cond∞(U1))
    with status 0 = success, 1 = imaginary-axis eigenvalue / not stabilizable, 2 =
    ill-conditioned U1, 4 = residual too large, 5 = closed loop not stable, 6 = non-finite
    result, 7 = the eigenvalue routine failed (residual ∞ where it was not computed, cond(U1) ∞
    where it was not). Status 3 (a complex X) is no longer produced: X is solved on a real basis.
    """
    n = a.shape[0]
    m = b.shape[1]
    bt = np.empty((m, n))
    for i in range(n):
        for j in range(m):
            bt[j, i] = b[i, j]
    regular, rbt = _solve(r, bt)
    if not regular:
        return 6, math.inf, math.inf
    g = _mm(b, rbt)
    # the eigenvector method: X = U2 U1⁻¹ from the stable eigenvectors of the Hamiltonian
    h = np.empty((2 * n, 2 * n))
    hnorm = 0.0
    for i in range(n):
        for j in range(n):
            h[i, j] = a[i, j]
            h[i, n + j] = -g[i, j]
            h[n + i, j] = -q[i, j]
            h[n + i, n + j] = -a[j, i]
            hnorm = max(hnorm, abs(a[i, j]), abs(g[i, j]), abs(q[i, j]))
    wr = np.empty(2 * n)
    wi = np.empty(2 * n)
    vr = np.empty((2 * n, 2 * n))
    status = _eig(h, wr, wi, vr)
    if status != 0:
        return status, math.inf, math.inf
    status, cond = _stable_subspace_solution(wr, vr, n, IMAG_AXIS_TOL * max(hnorm, 1e-300), x_out)
    if status != 0:
        return status, math.inf, cond
    at = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            at[j, i] = a[i, j]
    atx = _mm(at, x_out)
    xa = _mm(x_out, a)
    xgx = _mm(_mm(x_out, g), x_out)
    num = 0.0
    den = 0.0
    for i in range(n):
        for j in range(n):
            num += abs(atx[i, j] + xa[i, j] - xgx[i, j] + q[i, j])
            den += abs(atx[i, j]) + abs(xa[i, j]) + abs(xgx[i, j]) + abs(q[i, j])
    rel = num / max(den, 1e-300)
    # the 1-norms here are entry sums, a slightly looser scale than riccati_residual's; the
    # tolerance is the same order
    if not rel <= RESIDUAL_TOL:
        return 4, rel, cond
    f = _mm(rbt, x_out)
    bf = _mm(b, f)
    acl = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acl[i, j] = a[i, j] - bf[i, j]
    for i in range(m):
        for j in range(n):
            f_out[i, j] = f[i, j]
    wr = np.empty(n)
    wi = np.empty(n)
    status = _eig(acl, wr, wi, np.empty((n, n)))
    if status != 0:
        return status, rel, cond
    for i in range(n):
        poles_out[i] = complex(wr[i], wi[i])
        if not wr[i] < 0.0:
            return 5, rel, cond
    return 0, rel, cond


_KERNEL_MESSAGES = {
    1: (NotStabilizableError, "Hamiltonian: expected no eigenvalues on the imaginary axis and n stable ones"),
    2: (IllConditionedError, f"stable eigenvectors: expected cond(U1) < {COND_MAX:g}"),
    4: (IllConditionedError, f"Riccati residual: expected <= {RESIDUAL_TOL:g} (relative)"),
    5: (NotStabilizableError, "closed loop A - BF: expected all eigenvalues in Re < 0"),
    6: (IllConditionedError, "Riccati solution: expected finite entries"),
    7: (IllConditionedError, "eigenvalues: LAPACK's dgeev did not converge"),
}


def raise_for_status(status: int) -> None:
    """Raise the exception that a ``_lqr_kernel`` status code stands for (0: nothing)."""
    if status in _KERNEL_MESSAGES:
        cls, msg = _KERNEL_MESSAGES[status]
        raise cls(f"{msg} (kernel status {status})")


def riccati_residual(
    a: NDArray[np.float64], b: NDArray[np.float64], q: NDArray[np.float64],
    r: NDArray[np.float64], x: NDArray[np.float64],
) -> float:
    """Relative residual of the continuous Riccati equation AᵀX + XA − XBR⁻¹BᵀX + Q = 0."""
    g = b @ np.linalg.solve(r, b.T)
    terms = (a.T @ x, x @ a, x @ g @ x, q)
    res = terms[0] + terms[1] - terms[2] + terms[3]
    scale = sum(float(np.linalg.norm(t, 1)) for t in terms)
    return float(np.linalg.norm(res, 1)) / max(scale, 1e-300)


def _verify_continuous(
    a: NDArray[np.float64], b: NDArray[np.float64], q: NDArray[np.float64],
    r: NDArray[np.float64], x: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    if not np.all(np.isfinite(x)):
        raise IllConditionedError(f"Riccati solution: expected finite entries, found {x.tolist()!r}")
    res = riccati_residual(a, b, q, r, x)
    if not res <= RESIDUAL_TOL:
        raise IllConditionedError(
            f"Riccati residual: expected <= {RESIDUAL_TOL:g} (relative), found {res:.3g}"
        )
    f = np.linalg.solve(r, b.T @ x)
    e = np.linalg.eigvals(a - b @ f)
    if not np.all(e.real < 0.0):
        raise NotStabilizableError(
            f"closed loop A - BF: expected all eigenvalues in Re < 0, found {np.sort_complex(e).tolist()}"
        )
    return f, e


def care(a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike, *, method: str = "eigen") -> NDArray[np.float64]:
    """Stabilizing solution X (n, n) of AᵀX + XA − XBR⁻¹BᵀX + Q = 0.

    Parameters
    ----------
    a, b, q, r
        A (n, n), B (n, m), Q (n, n) symmetric positive semidefinite, R (m, m) positive definite.
    method
        ``"eigen"`` (eigenvectors of the Hamiltonian, the paper's method) or ``"schur"``
        (ordered real Schur form).

    Raises
    ------
    DesignInputError
        Wrong shapes, non-finite entries, non-symmetric or indefinite weights, unknown method.
    NotStabilizableError
        The Hamiltonian has eigenvalues on the imaginary axis, or the result does not stabilize.
    IllConditionedError
        The stable-subspace basis is ill-conditioned or the residual exceeds ``RESIDUAL_TOL``.
    """
    x, _, _ = _care_checked(*_check_inputs(a, b, q, r), method)
    return x


def _care_checked(
    a: NDArray[np.float64], b: NDArray[np.float64], q: NDArray[np.float64],
    r: NDArray[np.float64], method: str,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]]:
    n = a.shape[0]
    if method == "eigen":
        # the self-tuning agent's redesign kernel: one compilation serves both (a cold start
        # compiles it here, not at the first redesign in a running loop)
        x = np.empty((n, n))
        f_k = np.empty((b.shape[1], n))
        poles = np.empty(n, dtype=np.complex128)
        status, rel, cond = _lqr_kernel(a, b, q, r, f_k, x, poles)
        if status == 1:
            raise NotStabilizableError(
                "Hamiltonian: expected no eigenvalues on the imaginary axis, n stable ones and a "
                f"regular U1 (is (A, B) stabilizable and (A, Q) detectable?), found cond(U1) = {cond:.3g}"
            )
        if status == 2:
            raise IllConditionedError(
                f"stable eigenvectors: expected cond(U1) < {COND_MAX:g}, found {cond:.3g}"
            )
        if status == 4:
            raise IllConditionedError(
                f"Riccati residual: expected <= {RESIDUAL_TOL:g} (relative), found {rel:.3g}"
            )
        raise_for_status(status)
    elif method == "schur":
        g = b @ np.linalg.solve(r, b.T)
        h = np.block([[a, -g], [-q, -a.T]])
        hn = float(np.abs(h).max())
        ev = np.linalg.eigvals(h)
        if np.any(np.abs(ev.real) <= IMAG_AXIS_TOL * max(hn, 1e-300)):
            raise NotStabilizableError(
                "Hamiltonian: expected no eigenvalues on the imaginary axis (is (A, B) "
                f"stabilizable and (A, Q) detectable?), found {np.sort_complex(ev).tolist()}"
            )
        t, z, sdim = scipy.linalg.schur(h, output="real", sort="lhp")
        if sdim != n:
            raise NotStabilizableError(f"Hamiltonian: expected {n} stable eigenvalues, found {sdim}")
        u1, u2 = z[:n, :n], z[n:, :n]
        cond = float(np.linalg.cond(u1))
        if not cond < 1e14:
            raise NotStabilizableError(
                f"Schur basis: U1 is singular (cond {cond:.3g}); expected (A, B) stabilizable"
            )
        if not cond < COND_MAX:
            raise IllConditionedError(f"Schur basis: expected cond(U1) < {COND_MAX:g}, found {cond:.3g}")
        x = np.linalg.solve(u1.T, u2.T).T
        x = 0.5 * (x + x.T)
    else:
        raise DesignInputError(f"method: expected 'eigen' or 'schur', found {method!r}")
    f, e = _verify_continuous(a, b, q, r, x)
    return x, f, e


def lqr(
    a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike, *, method: str = "eigen"
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]]:
    """Continuous LQR: gain F (m, n) for u = −F x, Riccati solution X (n, n), closed-loop poles.

    Same arguments and exceptions as ``care``; the returned triple is ordered like
    python-control's ``control.lqr`` (K, S, E).
    """
    a_m, b_m, q_m, r_m = _check_inputs(a, b, q, r)
    x, f, e = _care_checked(a_m, b_m, q_m, r_m, method)
    return f, x, e


# ---------------------------------------------------------------------------- discrete
def zoh(a: ArrayLike, b: ArrayLike, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Zero-order-hold discretization: Ad = e^{A T}, Bd = ∫₀ᵀ e^{A s} ds B, T = ``dt`` [s]."""
    a_m = np.asarray(a, dtype=np.float64)
    b_m = np.asarray(b, dtype=np.float64)
    if a_m.ndim != 2 or a_m.shape[0] != a_m.shape[1] or b_m.ndim != 2 or b_m.shape[0] != a_m.shape[0]:
        raise DesignInputError(
            f"zoh: expected A (n, n) and B (n, m), found shapes {a_m.shape} and {b_m.shape}"
        )
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise DesignInputError(f"dt: expected a positive number of seconds, found {dt!r}")
    n, m = b_m.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = a_m
    blk[:n, n:] = b_m
    e = scipy.linalg.expm(blk * dt)
    return e[:n, :n], e[:n, n:]


@numba.njit(cache=True, nogil=True)
def expm_kernel(m: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Matrix exponential e^M of a small square matrix into ``out`` (compiled).

    Scaling and squaring with a degree-16 Taylor polynomial: M is scaled by 2^-s until its
    1-norm is at most 1/2, where the truncation error (≤ 0.5^17/17!) is below the rounding of
    double precision; the result is squared s times. Sampled plant models have ‖A T‖ ≪ 1, so
    s = 0 and 17 matrix products (4 × 4 or 6 × 6) suffice.
    """
    n = m.shape[0]
    norm = _norm1(m)
    s = 0
    while norm > 0.5 and s < 60:
        norm *= 0.5
        s += 1
    scale = 0.5**s
    a = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            a[i, j] = m[i, j] * scale
    term = _eye(n)
    acc = _eye(n)
    for k in range(1, 17):
        term = _mm(term, a)
        for i in range(n):
            for j in range(n):
                term[i, j] /= k
                acc[i, j] += term[i, j]
    for _ in range(s):
        acc = _mm(acc, acc)
    for i in range(n):
        for j in range(n):
            out[i, j] = acc[i, j]


@numba.njit(cache=True, nogil=True)
def zoh_kernel(
    a: NDArray[np.float64], b: NDArray[np.float64], dt: float,
    ad_out: NDArray[np.float64], bd_out: NDArray[np.float64],
) -> None:
    """Compiled ``zoh``: Ad (n, n) = e^{A T}, Bd (n, m) = ∫₀ᵀ e^{A s} ds B, T = ``dt`` [s].

    The exponential of the augmented matrix [[A, B], [0, 0]]·T (``expm_kernel``).
    """
    n = a.shape[0]
    nm = n + b.shape[1]
    blk = np.zeros((nm, nm))
    for i in range(n):
        for j in range(n):
            blk[i, j] = a[i, j] * dt
        for j in range(b.shape[1]):
            blk[i, n + j] = b[i, j] * dt
    e = np.empty((nm, nm))
    expm_kernel(blk, e)
    for i in range(n):
        for j in range(n):
            ad_out[i, j] = e[i, j]
        for j in range(b.shape[1]):
            bd_out[i, j] = e[i, n + j]


def sampled_weights(
    a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """ZOH model and the discrete weights equivalent to the continuous cost over a period.

    Returns (Ad, Bd, Qd, Rd, Nd) with Σₖ xₖᵀQd xₖ + 2xₖᵀNd uₖ + uₖᵀRd uₖ = ∫ xᵀQx + uᵀRu dt
    for a piecewise-constant u (Van Loan, 1978).
    """
    a_m, b_m, q_m, r_m = _check_inputs(a, b, q, r)
    n, m = b_m.shape
    az = np.zeros((n + m, n + m))
    az[:n, :n] = a_m
    az[:n, n:] = b_m
    qz = np.zeros((n + m, n + m))
    qz[:n, :n] = q_m
    qz[n:, n:] = r_m
    big = np.zeros((2 * (n + m), 2 * (n + m)))
    big[: n + m, : n + m] = -az.T
    big[: n + m, n + m :] = qz
    big[n + m :, n + m :] = az
    e = scipy.linalg.expm(big * dt)
    phi = e[n + m :, n + m :]
    wz = phi.T @ e[: n + m, n + m :]
    wz = 0.5 * (wz + wz.T)
    return phi[:n, :n], phi[:n, n:], wz[:n, :n], wz[n:, n:], wz[:n, n:]


@numba.njit(cache=True, nogil=True)
def _dare_eigen(
    a: NDArray[np.float64], g: NDArray[np.float64], q: NDArray[np.float64], x_out: NDArray[np.float64]
) -> tuple[int, float]:
    """Eigenvector method for the discrete Riccati equation (Laub, 1979).

    X = AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q with G = B R⁻¹ Bᵀ. The symplectic matrix

        Z = [[A + G A⁻ᵀ Q, −G A⁻ᵀ],
             [−A⁻ᵀ Q,        A⁻ᵀ ]]

    has its eigenvalues in pairs (z, 1/z); if [U1; U2] are the n eigenvectors with |z| < 1,
    X = U2 U1⁻¹. A must be invertible (a sampled A = e^{A T} always is). Writes X into
    ``x_out``; returns (status, cond∞(U1)) with the status codes of
    ``_stable_subspace_solution`` (1 also for a singular A, or an eigenvalue within 1e-9 of the
    unit circle), and 7 if the eigenvalue routine failed.
    """
    n = a.shape[0]
    regular, ai = _solve(a, _eye(n))
    if not regular:
        return 1, math.inf
    ait = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            ait[i, j] = ai[j, i]
    gait = _mm(g, ait)
    gaitq = _mm(gait, q)
    aitq = _mm(ait, q)
    z = np.empty((2 * n, 2 * n))
    for i in range(n):
        for j in range(n):
            z[i, j] = a[i, j] + gaitq[i, j]
            z[i, n + j] = -gait[i, j]
            z[n + i, j] = -aitq[i, j]
            z[n + i, n + j] = ait[i, j]
    wr = np.empty(2 * n)
    wi = np.empty(2 * n)
    vr = np.empty((2 * n, 2 * n))
    status = _eig(z, wr, wi, vr)
    if status != 0:
        return status, math.inf
    margin = np.empty(2 * n)
    for j in range(2 * n):
        margin[j] = math.hypot(wr[j], wi[j]) - 1.0
    return _stable_subspace_solution(margin, vr, n, 1e-9, x_out)


def dare(
    ad: ArrayLike, bd: ArrayLike, q: ArrayLike, r: ArrayLike, n_cross: ArrayLike | None = None,
    *, method: str = "qz",
) -> NDArray[np.float64]:
    """Stabilizing solution X of the discrete Riccati equation (with optional cross weight N).

    X = AᵀXA − (AᵀXB + N)(R + BᵀXB)⁻¹(BᵀXA + Nᵀ) + Q. ``method="qz"`` (default): ordered QZ
    decomposition of the symplectic pencil (eigenvalues inside the unit circle), which also
    takes a singular A; ``"eigen"``: eigenvectors of the symplectic matrix (``_dare_eigen``,
    A − B R⁻¹ Nᵀ must be invertible). Both results go through the same checks (residual,
    stable closed loop).
    """
    return _dare_checked(ad, bd, q, r, n_cross, method)[0]


def _dare_checked(
    ad: ArrayLike, bd: ArrayLike, q: ArrayLike, r: ArrayLike, n_cross: ArrayLike | None,
    method: str = "qz",
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]]:
    if method not in ("qz", "eigen"):
        raise DesignInputError(f"method: expected 'qz' or 'eigen', found {method!r}")
    a, b, qm, rm = _check_inputs(ad, bd, q, r)
    n, m = b.shape
    nc = np.zeros((n, m)) if n_cross is None else _matrix("N", n_cross, (n, m))
    rinv_nt = np.linalg.solve(rm, nc.T)
    a2 = a - b @ rinv_nt
    q2 = qm - nc @ rinv_nt
    q2 = 0.5 * (q2 + q2.T)
    g = b @ np.linalg.solve(rm, b.T)
    if method == "eigen":
        x = np.empty((n, n))
        status, cond = _dare_eigen(a2, g, q2, x)
        if status == 1:
            raise NotStabilizableError(
                "symplectic matrix: expected an invertible A, no eigenvalues on the unit circle, "
                f"n inside it and a regular U1 (is (A, B) stabilizable?), found cond(U1) = {cond:.3g}"
            )
        if status == 2:
            raise IllConditionedError(f"stable eigenvectors: expected cond(U1) < {COND_MAX:g}, found {cond:.3g}")
        raise_for_status(status)
        return _verify_discrete(a, b, qm, rm, nc, x)
    eye = np.eye(n)
    zero = np.zeros((n, n))
    left = np.block([[a2, zero], [-q2, eye]])
    right = np.block([[eye, g], [zero, a2.T]])
    try:
        aa, bb, alpha, beta, _, z = scipy.linalg.ordqz(left, right, sort="iuc", output="real")
    except (ValueError, np.linalg.LinAlgError) as e:
        raise IllConditionedError(f"QZ of the symplectic pencil failed: {e}") from e
    mag = np.where(np.abs(beta) > 0, np.abs(alpha) / np.where(beta == 0, 1, np.abs(beta)), np.inf)
    if np.any(np.abs(mag - 1.0) <= 1e-9):
        raise NotStabilizableError(
            "symplectic pencil: expected no eigenvalues on the unit circle (is (A, B) "
            f"stabilizable?), found moduli {np.sort(mag).tolist()}"
        )
    if int(np.sum(mag < 1.0)) != n:
        raise NotStabilizableError(f"symplectic pencil: expected {n} eigenvalues inside the unit circle")
    u1, u2 = z[:n, :n], z[n:, :n]
    cond = float(np.linalg.cond(u1))
    if not cond < 1e14:
        raise NotStabilizableError(f"QZ basis: U1 is singular (cond {cond:.3g}); expected (A, B) stabilizable")
    if not cond < COND_MAX:
        raise IllConditionedError(f"QZ basis: expected cond(U1) < {COND_MAX:g}, found {cond:.3g}")
    x = np.linalg.solve(u1.T, u2.T).T
    x = 0.5 * (x + x.T)
    return _verify_discrete(a, b, qm, rm, nc, x)


def _verify_discrete(
    a: NDArray[np.float64], b: NDArray[np.float64], qm: NDArray[np.float64], rm: NDArray[np.float64],
    nc: NDArray[np.float64], x: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]]:
    if not np.all(np.isfinite(x)):
        raise IllConditionedError("discrete Riccati solution: expected finite entries")
    s = rm + b.T @ x @ b
    f = np.linalg.solve(s, b.T @ x @ a + nc.T)
    res = a.T @ x @ a - (a.T @ x @ b + nc) @ f + qm - x
    scale = float(np.linalg.norm(a.T @ x @ a, 1) + np.linalg.norm(x, 1) + np.linalg.norm(qm, 1))
    rel = float(np.linalg.norm(res, 1)) / max(scale, 1e-300)
    if not rel <= 1e-7:
        raise IllConditionedError(f"discrete Riccati residual: expected <= 1e-07 (relative), found {rel:.3g}")
    e = np.linalg.eigvals(a - b @ f)
    if not np.all(np.abs(e) < 1.0):
        raise NotStabilizableError(
            f"closed loop Ad - Bd F: expected all |eigenvalues| < 1, found {np.abs(e).tolist()}"
        )
    return x, f, e


def dlqr(
    ad: ArrayLike, bd: ArrayLike, q: ArrayLike, r: ArrayLike, n_cross: ArrayLike | None = None,
    *, method: str = "qz",
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]]:
    """Discrete LQR: gain F (m, n) for uₖ = −F xₖ, Riccati solution X, closed-loop poles.

    Ordered like python-control's ``control.dlqr`` (K, S, E). ``method`` as ``dare``.
    Exceptions as ``care``.
    """
    x, f, e = _dare_checked(ad, bd, q, r, n_cross, method)
    return f, x, e


def sampled_lqr(
    a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]]:
    """Digital LQR for a ZOH input held over ``dt`` [s], minimizing the continuous cost.

    Returns (F, X, E) as ``dlqr``; E are the discrete closed-loop poles (|z| < 1).
    """
    ad, bd, qd, rd, nd = sampled_weights(a, b, q, r, dt)
    return dlqr(ad, bd, qd, rd, nd)


def design_summary(f: NDArray[np.float64], e: NDArray[np.complex128]) -> dict[str, Any]:
    """A plain-data description of a design (gain list and poles), for reports and histories."""
    return {"gain": np.asarray(f).reshape(-1).tolist(), "poles": [complex(z) for z in e]}
