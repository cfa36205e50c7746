"""RLS steps against an independent numpy version of the documented recursion, λ < 1, noise.

``agents/rls.py`` and NOTES.md read (16)-(19) as the multi-output RLS with a variable
forgetting factor; per sample k, in this order:

    λ(k) = (1 − μ) λ(k−1) + μ λ∞                 (19), advanced *before* it is used
    e    = y − Φᵀ σ̂(k−1)                          (18)
    S    = λ(k) I + Φfᵀ P(k−1) Φf                  (the denominator of (16)-(17))
    K    = P(k−1) Φf S⁻¹
    σ̂f(k) = σ̂f(k−1) + K e                         (16)
    P(k) = (P(k−1) − K Φfᵀ P(k−1)) / λ(k)          (17)
    then tr P capped at trace_max by scaling P.

Φf are the rows of Φ of the free parameters. Noise-free data converge with any consistent
gain, and λ = 1 makes every forgetting schedule the same, so the tests here use noisy outputs,
λ0 = 0.9 and λ∞ < 1 where the schedule and the λ in S both matter, and compare every step to
1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.rls import LAM, N_SCALARS, RLS, TRACE, rls_update

TRUE = np.array([0.1125, 0.0606, 0.156, 0.03, 0.01, 0.1])
RTOL = 1e-12


def _reference_step(
    theta: np.ndarray, p: np.ndarray, lam_prev: float, free: np.ndarray, phi: np.ndarray,
    y: np.ndarray, mu: float, lam_inf: float, trace_max: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """One step of the recursion in the module docstring, with numpy's solver."""
    lam = (1.0 - mu) * lam_prev + mu * lam_inf
    e = y - phi.T @ theta
    phif = phi[free]
    pphi = p @ phif
    s = lam * np.eye(phi.shape[1]) + phif.T @ pphi
    k = np.linalg.solve(s, pphi.T).T  # P Φf S⁻¹ (S symmetric)
    theta = theta.copy()
    theta[free] += k @ e
    p = (p - k @ pphi.T) / lam
    p = 0.5 * (p + p.T)
    tr = np.trace(p)
    if tr > trace_max:
        p *= trace_max / tr
    return theta, p, lam


def _assert_close(got: np.ndarray, want: np.ndarray, what: str) -> None:
    scale = float(np.max(np.abs(want)))
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * scale, err_msg=what)


CASES = [
    # (free, lambda0, mu, lambda_inf, p0, trace_max, steps)
    pytest.param(None, 0.9, 0.1, 1.0, 10.0, None, 5, id="all-free-5-steps"),
    pytest.param(None, 0.9, 0.05, 0.97, 10.0, None, 60, id="all-free-lam_inf-0.97"),
    pytest.param([1, 2, 3, 4], 0.92, 0.2, 0.99, 5.0, None, 40, id="sigma1-sigma6-fixed"),
    pytest.param(None, 0.9, 0.01, 0.95, 10.0, 40.0, 80, id="trace-capped"),
]


@pytest.mark.parametrize(("free", "lambda0", "mu", "lambda_inf", "p0", "trace_max", "steps"), CASES)
def test_rls_class_matches_the_documented_recursion(
    free: list[int] | None, lambda0: float, mu: float, lambda_inf: float, p0: float,
    trace_max: float | None, steps: int,
) -> None:
    rng = np.random.default_rng(18)
    sigma0 = TRUE * 0.5
    r = RLS(sigma0, free=free, p0=p0, lambda0=lambda0, mu=mu, lambda_inf=lambda_inf,
            trace_max=trace_max)
    fr = np.arange(6) if free is None else np.array(free)
    theta, p, lam = sigma0.copy(), np.eye(fr.size) * p0, lambda0
    tmax = 10.0 * fr.size * p0 if trace_max is None else trace_max
    capped = 0
    for k in range(steps):
        phi = rng.standard_normal((6, 2))
        y = phi.T @ TRUE + 0.05 * rng.standard_normal(2)
        assert r.update(phi, y)
        theta, p, lam = _reference_step(theta, p, lam, fr, phi, y, mu, lambda_inf, tmax)
        capped += bool(np.isclose(np.trace(p), tmax, rtol=1e-12))
        assert r.forgetting == pytest.approx(lam, rel=1e-15, abs=0), f"λ at step {k}"
        _assert_close(r.theta, theta, f"σ̂ at step {k}")
        _assert_close(r.p, p, f"P at step {k}")
        assert r.trace == pytest.approx(np.trace(p), rel=RTOL)
    if trace_max is not None:
        assert capped > 0, "the trace cap was never exercised"
    # the fixed parameters stayed at sigma0
    fixed = np.setdiff1d(np.arange(6), fr)
    np.testing.assert_array_equal(r.theta[fixed], sigma0[fixed])


def test_uncompiled_kernel_matches_the_documented_recursion() -> None:
    # rls_update.py_func is the documented reference path of the compiled kernel.
    rng = np.random.default_rng(7)
    free = np.arange(6, dtype=np.int64)
    theta_k, p_k = np.zeros(6), np.eye(6) * 10.0
    scal = np.zeros(N_SCALARS)
    scal[LAM] = 0.9
    work, err = np.zeros(2 * 6 * 2 + 6 + 16), np.zeros(2)
    theta, p, lam = np.zeros(6), np.eye(6) * 10.0, 0.9
    for k in range(10):
        phi = rng.standard_normal((6, 2))
        y = phi.T @ TRUE + 0.05 * rng.standard_normal(2)
        assert rls_update.py_func(theta_k, p_k, free, phi, y, scal, 0.1, 0.98, 1e9, work, err) == 0
        theta, p, lam = _reference_step(theta, p, lam, free, phi, y, 0.1, 0.98, 1e9)
        assert scal[LAM] == pytest.approx(lam, rel=1e-15, abs=0)
        _assert_close(theta_k, theta, f"σ̂ at step {k}")
        _assert_close(p_k, p, f"P at step {k}")
        assert scal[TRACE] == pytest.approx(np.trace(p), rel=RTOL)


def test_a_priori_error_is_reported() -> None:
    # err_out (RLS.err) is e = y − Φᵀσ̂(k−1), before the update (18).
    rng = np.random.default_rng(3)
    r = RLS(TRUE * 0.5, p0=10.0, lambda0=0.9, mu=0.1)
    for _ in range(5):
        phi = rng.standard_normal((6, 2))
        y = phi.T @ TRUE + 0.05 * rng.standard_normal(2)
        before = r.theta.copy()
        r.update(phi, y)
        np.testing.assert_allclose(r.err, y - phi.T @ before, rtol=1e-14, atol=1e-15)
