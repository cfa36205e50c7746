"""The linear model (9)-(10) against the nonlinear plant and the paper's LQR gain (Table 2)."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from rip_env.dynamics import forward_dynamics
from rip_env.errors import InvalidParameterError
from rip_env.linear import C_OUTPUT, linear_matrices, linearize
from rip_env.params import TABLE1_SIGMA, PlantParams, params_from_sigma, sigma

Q_PAPER = np.diag([1.0, 1.0, 100.0, 1.0])
R_PAPER = np.array([[1.0]])


def _numerical_jacobian(p: PlantParams, extension: float, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference ∂f/∂x (4×4) and ∂f/∂i (4×1) of the nonlinear plant at x = 0, i = 0,
    fixed extension (ḋ = d̈ = 0)."""
    a = np.zeros((4, 4))
    for k in range(4):
        dx = np.zeros(4)
        dx[k] = eps
        a[:, k] = (forward_dynamics(p, dx, 0.0, extension) - forward_dynamics(p, -dx, 0.0, extension)) / (2 * eps)
    b = (forward_dynamics(p, np.zeros(4), eps, extension) - forward_dynamics(p, np.zeros(4), -eps, extension)) / (2 * eps)
    return a, b.reshape(4, 1)


# The Coulomb term σ6·sgn(θ̇1) has no derivative at θ̇1 = 0 and is left out of (9); the
# reference plant therefore has σ6 = 0 (test_coulomb_friction_does_not_enter checks (9) does
# not depend on it).
NO_COULOMB = PlantParams().replace(arm_coulomb=0.0)


@pytest.mark.parametrize("extension", [0.0, 0.15, 0.3, 0.45, 0.6])
def test_linearize_matches_numerical_jacobian(extension: float) -> None:
    a_num, b_num = _numerical_jacobian(NO_COULOMB, extension)
    a, b = linearize(NO_COULOMB, extension)
    np.testing.assert_allclose(a, a_num, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(b, b_num, rtol=1e-7, atol=1e-8)


def test_linear_matrices_match_jacobian_for_random_plants() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        p = PlantParams(
            torque_constant=rng.uniform(0.1, 1.0),
            arm_length=rng.uniform(0.2, 0.8),
            arm_inertia=rng.uniform(0.005, 0.1),
            base_mass=rng.uniform(0.05, 0.5),
            base_com=rng.uniform(0.05, 0.3),
            base_inertia=rng.uniform(0.0, 5e-3),
            extension_mass=rng.uniform(0.05, 0.5),
            extension_com=rng.uniform(0.05, 0.4),
            extension_inertia=rng.uniform(0.0, 5e-3),
            arm_viscous=rng.uniform(0.0, 0.05),
            pendulum_viscous=rng.uniform(0.0, 0.02),
            arm_coulomb=0.0,
            gravity=rng.uniform(5.0, 15.0),
        )
        d = rng.uniform(0.0, p.stroke)
        a_num, b_num = _numerical_jacobian(p, d)
        a, b = linear_matrices(sigma(p, d), p.arm_length, p.gravity)
        np.testing.assert_allclose(a, a_num, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(b, b_num, rtol=1e-6, atol=1e-7)


def test_jacobian_check_can_fail() -> None:
    """A wrong l1 (the paper's printed m2·l1² reading would not change A, but a pivot at l1
    instead of l1/2 does) moves A far beyond the tolerance."""
    a_num, _ = _numerical_jacobian(NO_COULOMB, 0.3)
    a_wrong, _ = linear_matrices(sigma(NO_COULOMB, 0.3), 2 * NO_COULOMB.arm_length, NO_COULOMB.gravity)
    assert np.max(np.abs(a_wrong - a_num)) > 1e-2


def test_coulomb_friction_does_not_enter() -> None:
    s = np.array(TABLE1_SIGMA)
    a0, b0 = linear_matrices(np.r_[s[:5], 0.0])
    a1, b1 = linear_matrices(s)
    np.testing.assert_array_equal(a0, a1)
    np.testing.assert_array_equal(b0, b1)


def test_output_matrix_is_eq_10() -> None:
    np.testing.assert_array_equal(C_OUTPUT, [[1, 0, 0, 0], [0, 0, 1, 0]])


@pytest.mark.parametrize(
    "sig, match",
    [
        ([0.1, 0.06, 0.15, 0.03, 0.01], "expected σ as 6 finite numbers"),
        ([[0.1, 0.06, 0.15], [0.03, 0.01, 0.1]], "expected σ as 6 finite numbers"),
        ([0.1, np.nan, 0.15, 0.03, 0.01, 0.1], "expected σ as 6 finite numbers"),
        ([0.1, 0.06, np.inf, 0.03, 0.01, 0.1], "expected σ as 6 finite numbers"),
        # det = σ1σ2 - σ3²l1²/4 = 0.01·0.06 - 0.156²·0.435²/4 < 0
        ([0.01, 0.06, 0.156, 0.03, 0.01, 0.1], r"expected det = σ1σ2 - σ3²l1²/4 > 0"),
        ([0.0, 0.0, 0.0, 0.03, 0.01, 0.1], r"expected det .* found 0"),
    ],
)
def test_bad_sigma_raises(sig: list, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        linear_matrices(sig)


def test_invalid_parameter_error_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        linear_matrices([1.0, 2.0])


def _lqr_gain(sig: np.ndarray) -> np.ndarray:
    a, b = linear_matrices(sig, 0.435, 9.81)
    k, _, _ = control.lqr(a, b, Q_PAPER, R_PAPER)
    return np.asarray(k).ravel()


def test_table1_lqr_reproduces_notes_and_table2() -> None:
    """python-control's u = -K x convention is the paper's u = -F x, so K = F."""
    f = _lqr_gain(np.array(TABLE1_SIGMA))
    # NOTES.md, to the digits it prints (half a unit of the last digit).
    notes = np.array([-1.000, -1.569, 35.92, 6.646])
    half_unit = np.array([5e-4, 5e-4, 5e-3, 5e-4])
    assert np.all(np.abs(f - notes) <= half_unit), f"F = {f}"
    # The paper's Table 2 (two to three printed digits; its σ were rounded too).
    np.testing.assert_allclose(f, [-0.98, -1.5, 35.9, 6.61], rtol=0.05)


def test_lqr_gain_solves_the_riccati_equation() -> None:
    """Independent of python-control: scipy's CARE gives the same gain, the Riccati residual
    vanishes and the closed loop is stable."""
    a, b = linear_matrices(TABLE1_SIGMA)
    p = scipy.linalg.solve_continuous_are(a, b, Q_PAPER, R_PAPER)
    residual = a.T @ p + p @ a - p @ b @ np.linalg.solve(R_PAPER, b.T) @ p + Q_PAPER
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(p))
    k = np.linalg.solve(R_PAPER, b.T @ p).ravel()
    np.testing.assert_allclose(k, _lqr_gain(np.array(TABLE1_SIGMA)), rtol=1e-8)
    assert np.max(np.linalg.eigvals(a - b @ k[None, :]).real) < 0


def test_default_plant_at_nominal_length_is_table1() -> None:
    """linearize(PlantParams(), 0) equals linear_matrices(Table 1): defaults are Table 1."""
    a, b = linearize(PlantParams(), 0.0)
    a1, b1 = linear_matrices(TABLE1_SIGMA)
    np.testing.assert_allclose(a, a1, rtol=1e-12)
    np.testing.assert_allclose(b, b1, rtol=1e-12)


def test_params_from_sigma_gives_the_same_linear_model() -> None:
    s = np.array([0.10, 0.065, 0.15, 0.02, 0.008, 0.05])
    p = params_from_sigma(s)
    np.testing.assert_allclose(linearize(p)[0], linear_matrices(s)[0], rtol=1e-12)
