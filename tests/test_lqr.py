"""LQR design: Table 2, python-control cross-checks, a closed-form case, and the failures."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from agents.lqr import (
    DesignInputError,
    IllConditionedError,
    NotStabilizableError,
    _lqr_kernel,
    care,
    dlqr,
    lqr,
    raise_for_status,
    riccati_residual,
    sampled_lqr,
    zoh,
)
from rip_env.linear import linear_matrices
from rip_env.params import TABLE1_SIGMA

Q = np.diag([1.0, 1.0, 100.0, 1.0])
R = np.eye(1)
PAPER_F = np.array([-0.98, -1.5, 35.9, 6.61])
EXACT_F = np.array([-1.000, -1.569, 35.92, 6.646])  # NOTES.md


@pytest.mark.parametrize("method", ["eigen", "schur"])
def test_table2_gain(method: str) -> None:
    a, b = linear_matrices(TABLE1_SIGMA, 0.435, 9.81)
    f, x, e = lqr(a, b, Q, R, method=method)
    f = f.reshape(-1)
    assert np.all(np.abs(f - PAPER_F) <= 0.05 * np.abs(PAPER_F))
    np.testing.assert_allclose(f, EXACT_F, rtol=1e-3)
    assert np.all(e.real < 0)
    assert riccati_residual(a, b, Q, R, x) < 1e-10


def test_closed_form_scalar() -> None:
    # ẋ = a x + b u, cost q x² + r u²: X = r(a + sqrt(a² + b²q/r))/b², F = bX/r
    for a, b, q, r in [(1.0, 2.0, 3.0, 0.5), (-2.0, 1.0, 1.0, 4.0), (0.0, 1.0, 1.0, 1.0)]:
        x_exact = r * (a + np.sqrt(a * a + b * b * q / r)) / (b * b)
        f, x, e = lqr([[a]], [[b]], [[q]], [[r]])
        assert x[0, 0] == pytest.approx(x_exact, rel=1e-12)
        assert f[0, 0] == pytest.approx(b * x_exact / r, rel=1e-12)
        assert e[0].real == pytest.approx(-np.sqrt(a * a + b * b * q / r), rel=1e-12)


def _random_system(rng: np.random.Generator, n: int, m: int) -> tuple[np.ndarray, ...]:
    a = rng.standard_normal((n, n))
    b = rng.standard_normal((n, m))
    c = rng.standard_normal((n, n))
    q = c @ c.T + 0.1 * np.eye(n)
    d = rng.standard_normal((m, m))
    r = d @ d.T + 0.5 * np.eye(m)
    return a, b, q, r


@pytest.mark.parametrize("seed", range(12))
def test_continuous_against_python_control(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 7)), int(rng.integers(1, 4))
    a, b, q, r = _random_system(rng, n, m)
    k_ref, s_ref, _ = control.lqr(a, b, q, r)
    for method in ("eigen", "schur"):
        f, x, _ = lqr(a, b, q, r, method=method)
        np.testing.assert_allclose(f, k_ref, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(x, s_ref, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("seed", range(8))
def test_discrete_against_python_control(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n, m = int(rng.integers(1, 6)), int(rng.integers(1, 3))
    a, b, q, r = _random_system(rng, n, m)
    ad, bd = zoh(a, b, 0.05)
    k_ref, s_ref, _ = control.dlqr(ad, bd, q, r)
    f, x, e = dlqr(ad, bd, q, r)
    np.testing.assert_allclose(f, k_ref, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(x, s_ref, rtol=1e-6, atol=1e-9)
    assert np.all(np.abs(e) < 1)


def test_zoh_against_scipy() -> None:
    import scipy.signal

    a, b = linear_matrices(TABLE1_SIGMA, 0.435, 9.81)
    ad, bd = zoh(a, b, 1e-3)
    ref = scipy.signal.cont2discrete((a, b, np.eye(4), np.zeros((4, 1))), 1e-3, method="zoh")
    np.testing.assert_allclose(ad, ref[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(bd, ref[1], rtol=1e-12, atol=1e-14)


def test_sampled_design_tends_to_continuous() -> None:
    a, b = linear_matrices(TABLE1_SIGMA, 0.435, 9.81)
    fc = lqr(a, b, Q, R)[0]
    errs = [float(np.abs(sampled_lqr(a, b, Q, R, dt)[0] - fc).max()) for dt in (1e-2, 1e-3, 1e-4)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-2 * float(np.abs(fc).max())


def test_kernel_matches_reference() -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        a, b, q, r = _random_system(rng, 4, 1)
        f = np.zeros((1, 4))
        x = np.zeros((4, 4))
        poles = np.zeros(4, dtype=complex)
        status, res, cond = _lqr_kernel(a, b, q, r, f, x, poles)
        assert status == 0 and res < 1e-10 and 1.0 <= cond < 1e10
        np.testing.assert_allclose(f, lqr(a, b, q, r, method="schur")[0], rtol=1e-8)
        # X on the real basis of the stable subspace: real by construction, symmetric, scipy's
        ref = scipy.linalg.solve_continuous_are(a, b, q, r)
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
        np.testing.assert_array_equal(x, x.T)
        np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(a - b @ f)),
                                   rtol=1e-10, atol=1e-12)


def test_not_stabilizable() -> None:
    # an unstable mode that the input cannot reach
    a = np.diag([1.0, -1.0])
    b = np.array([[0.0], [1.0]])
    for method in ("eigen", "schur"):
        with pytest.raises(NotStabilizableError, match="stabilizable"):
            lqr(a, b, np.eye(2), np.eye(1), method=method)
    f = np.zeros((1, 2))
    status, _, _ = _lqr_kernel(a, b, np.eye(2), np.eye(1), f, np.zeros((2, 2)), np.zeros(2, dtype=complex))
    assert status == 1
    with pytest.raises(NotStabilizableError):
        dlqr(np.diag([1.5, 0.5]), b, np.eye(2), np.eye(1))


def test_undetectable_marginal_mode() -> None:
    # a pure integrator that Q does not see: Hamiltonian eigenvalue at 0
    with pytest.raises(NotStabilizableError):
        care([[0.0]], [[1.0]], [[0.0]], [[1.0]])


def test_ill_conditioned_raises() -> None:
    # a nearly uncontrollable unstable mode: the stable-subspace basis is nearly singular
    a = np.diag([1.0, -1.0])
    b = np.array([[1e-13], [1.0]])
    with pytest.raises((IllConditionedError, NotStabilizableError)):
        lqr(a, b, np.eye(2), np.eye(1))
    # the kernel's status follows cond∞(U1) as the unstable mode's input weight e shrinks:
    # usable, ill-conditioned (≥ COND_MAX = 1e10), numerically singular (≥ 1e14)
    statuses = {}
    for e in (1e-2, 1e-5, 1e-8):
        f, x, poles = np.zeros((1, 2)), np.zeros((2, 2)), np.zeros(2, dtype=complex)
        status, _, cond = _lqr_kernel(a, np.array([[e], [1.0]]), np.eye(2), np.eye(1), f, x, poles)
        statuses[e] = status
        assert (cond < 1e10) == (status == 0)
    assert statuses == {1e-2: 0, 1e-5: 2, 1e-8: 1}
    with pytest.raises(IllConditionedError, match="cond"):
        lqr(a, np.array([[1e-5], [1.0]]), np.eye(2), np.eye(1))
    with pytest.raises(IllConditionedError, match="dgeev"):
        raise_for_status(7)


@pytest.mark.parametrize(
    "args, match",
    [
        ((np.eye(3), np.ones((2, 1)), np.eye(3), np.eye(1)), "B: expected shape"),
        ((np.ones((2, 3)), np.ones((2, 1)), np.eye(2), np.eye(1)), "A: expected a square"),
        ((np.eye(2), np.ones((2, 1)), np.eye(3), np.eye(1)), "Q: expected shape"),
        ((np.eye(2) * np.nan, np.ones((2, 1)), np.eye(2), np.eye(1)), "A: expected finite"),
        ((np.eye(2), np.ones((2, 1)), -np.eye(2), np.eye(1)), "Q: expected positive semidefinite"),
        ((np.eye(2), np.ones((2, 1)), np.eye(2), [[0.0]]), "R: expected positive definite"),
        ((np.eye(2), np.ones((2, 1)), [[1.0, 2.0], [0.0, 1.0]], np.eye(1)), "Q: expected a symmetric"),
    ],
)
def test_bad_inputs(args: tuple[np.ndarray, ...], match: str) -> None:
    with pytest.raises(DesignInputError, match=match):
        lqr(*args)


def test_unknown_method() -> None:
    with pytest.raises(DesignInputError, match="method"):
        lqr(np.eye(1), np.eye(1), np.eye(1), np.eye(1), method="newton")


def test_dare_eigen_against_scipy_and_qz() -> None:
    # the symplectic-matrix eigenvector method against scipy's solver and the QZ method,
    # on the sampled pendulum and on random stabilizable systems
    import scipy.linalg

    from agents.lqr import dare

    a, b = linear_matrices(TABLE1_SIGMA, 0.435, 9.81)
    ad, bd = zoh(a, b, 1e-3)
    systems = [(ad, bd, Q, R)]
    rng = np.random.default_rng(3)
    for _ in range(5):
        ar, br, qr, rr = _random_system(rng, 4, 2)
        systems.append((*zoh(ar, br, 0.1), qr, rr))
    for ad_, bd_, q_, r_ in systems:
        ref = scipy.linalg.solve_discrete_are(ad_, bd_, q_, r_)
        x = dare(ad_, bd_, q_, r_, method="eigen")
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
        np.testing.assert_allclose(x, dare(ad_, bd_, q_, r_), rtol=1e-8, atol=1e-10 * np.abs(ref).max())


def test_dare_eigen_refuses_unstabilizable_and_bad_method() -> None:
    from agents.lqr import dare

    # an unstable mode (z = 2) that the input does not reach
    ad = np.diag([2.0, 0.5])
    bd = np.array([[0.0], [1.0]])
    with pytest.raises(NotStabilizableError):
        dare(ad, bd, np.eye(2), np.eye(1), method="eigen")
    with pytest.raises(DesignInputError, match="expected 'qz' or 'eigen'"):
        dare(ad, bd, np.eye(2), np.eye(1), method="doubling")


def test_compiled_zoh_and_expm_against_scipy() -> None:
    import scipy.linalg

    from agents.lqr import expm_kernel, zoh_kernel

    a, b = linear_matrices(TABLE1_SIGMA, 0.435, 9.81)
    for dt in (1e-3, 0.05, 2.0):  # 2 s: ‖A T‖ > 1/2, the scaling and squaring path
        ad_ref, bd_ref = zoh(a, b, dt)
        ad, bd = np.empty((4, 4)), np.empty((4, 1))
        zoh_kernel(a, b, dt, ad, bd)
        np.testing.assert_allclose(ad, ad_ref, rtol=1e-12, atol=1e-14 * np.abs(ad_ref).max())
        np.testing.assert_allclose(bd, bd_ref, rtol=1e-12, atol=1e-14 * np.abs(bd_ref).max())
    m = np.random.default_rng(0).standard_normal((6, 6)) * 3.0
    out = np.empty((6, 6))
    expm_kernel(m, out)
    np.testing.assert_allclose(out, scipy.linalg.expm(m), rtol=1e-10)
