"""Physical parameters, σ(d) and the default geometry's promises (issue 2)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from rip_env.errors import InvalidParameterError
from rip_env.linear import linearize
from rip_env.params import (
    K_S1, K_S4, K_S5, K_S6, K_S20, K_S21, K_S22, K_S30, K_S31, N_COEFFS,
    TABLE1_SIGMA,
    PlantParams,
    SensorParams,
    kernel_coefficients,
    params_from_sigma,
    pendulum_mass,
    pivot_radius,
    sigma,
)

DEFAULT = PlantParams()


def test_sigma_at_nominal_extension_is_table1() -> None:
    np.testing.assert_allclose(sigma(DEFAULT, 0.0), TABLE1_SIGMA, rtol=0, atol=1e-12)


def test_sigma_is_built_from_the_geometry() -> None:
    """J1 = I_arm + m2 R², J2 = Σ(I + m a²), r = Σ m a, all ÷ kτ, at any extension."""
    p = DEFAULT
    for d in np.linspace(0.0, p.stroke, 7):
        se = p.extension_com + d
        j2 = p.base_inertia + p.base_mass * p.base_com**2 + p.extension_inertia + p.extension_mass * se**2
        r = p.base_mass * p.base_com + p.extension_mass * se
        j1 = p.arm_inertia + (p.base_mass + p.extension_mass) * (p.arm_length / 2) ** 2
        expected = np.array([j1, j2, r, p.arm_viscous, p.pendulum_viscous, p.arm_coulomb]) / p.torque_constant
        np.testing.assert_allclose(sigma(p, d), expected, rtol=1e-14)


def test_j2_changes_by_at_least_4_over_the_stroke() -> None:
    ratio = sigma(DEFAULT, DEFAULT.stroke)[1] / sigma(DEFAULT, 0.0)[1]
    assert ratio >= 4.0
    assert ratio == pytest.approx(5.75, abs=0.01)  # the value params.py documents


def test_sigma2_and_sigma3_scale_as_documented() -> None:
    """σ2(d) - σ2(0) = me((ae + d)² - ae²)/kτ, σ3(d) - σ3(0) = me·d/kτ; σ1, σ4..σ6 fixed."""
    p = DEFAULT
    s0 = sigma(p, 0.0)
    for d in (0.1, 0.33, 0.6):
        s = sigma(p, d)
        me_kt = p.extension_mass / p.torque_constant
        assert s[1] - s0[1] == pytest.approx(me_kt * ((p.extension_com + d) ** 2 - p.extension_com**2), rel=1e-12)
        assert s[2] - s0[2] == pytest.approx(me_kt * d, rel=1e-12)
        np.testing.assert_array_equal(s[[0, 3, 4, 5]], s0[[0, 3, 4, 5]])
    assert sigma(p, p.stroke)[2] / s0[2] == pytest.approx(2.54, abs=0.01)


def test_kernel_coefficients_reproduce_sigma_polynomials() -> None:
    rng = np.random.default_rng(1)
    p = DEFAULT.replace(extension_mass=0.27, extension_com=0.21, current_time_constant=0.01)
    c = kernel_coefficients(p)
    assert c.shape == (N_COEFFS,)
    for d in rng.uniform(0.0, p.stroke, 10):
        s = sigma(p, d)
        assert c[K_S20] + c[K_S21] * d + c[K_S22] * d * d == pytest.approx(s[1], rel=1e-13)
        assert c[K_S30] + c[K_S31] * d == pytest.approx(s[2], rel=1e-13)
        assert (c[K_S1], c[K_S4], c[K_S5], c[K_S6]) == pytest.approx((s[0], s[3], s[4], s[5]), rel=1e-15)


def test_derived_quantities() -> None:
    assert pendulum_mass(DEFAULT) == pytest.approx(0.30)
    assert pivot_radius(DEFAULT) == pytest.approx(0.2175)


# --------------------------------------------------------------------------- nominal LQR


def _nominal_gain() -> np.ndarray:
    a, b = linearize(DEFAULT, 0.0)
    k, _, _ = control.lqr(a, b, np.diag([1.0, 1.0, 100.0, 1.0]), 1.0)
    return np.asarray(k)


def _max_real_part(gain: np.ndarray, d: float) -> float:
    a, b = linearize(DEFAULT, d)
    return float(np.max(np.linalg.eigvals(a - b @ gain).real))


def test_nominal_lqr_loses_stability_before_the_end_of_the_stroke() -> None:
    """Fixed gain designed at d = 0: stable at d = 0, unstable at the stroke's end; the
    crossing (brentq on the closed loop's largest real part) is where params.py says."""
    k = _nominal_gain()
    assert _max_real_part(k, 0.0) < 0.0
    assert _max_real_part(k, DEFAULT.stroke) > 0.0
    d_crit = brentq(lambda d: _max_real_part(k, d), 0.0, DEFAULT.stroke, xtol=1e-9)
    assert 0.0 < d_crit < DEFAULT.stroke
    assert d_crit == pytest.approx(0.53, abs=0.01)
    # Stable everywhere before the crossing (the crossing is the first one).
    assert all(_max_real_part(k, d) < 0 for d in np.linspace(0.0, d_crit - 1e-3, 60))


# --------------------------------------------------------------------------- params_from_sigma


def test_params_from_sigma_round_trips_table1() -> None:
    p = params_from_sigma(TABLE1_SIGMA)
    np.testing.assert_allclose(sigma(p, 0.0), TABLE1_SIGMA, rtol=1e-13, atol=1e-15)
    assert p.extension_mass == DEFAULT.extension_mass and p.torque_constant == DEFAULT.torque_constant


def test_params_from_sigma_recovers_the_geometry_of_random_plants() -> None:
    """σ of a random plant, handed to params_from_sigma with that plant's masses and kτ but
    wrong base CoM/inertia and arm inertia, gives back the plant (the solution is unique)."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        true = DEFAULT.replace(
            torque_constant=rng.uniform(0.2, 1.0),
            arm_inertia=rng.uniform(0.005, 0.1),
            base_mass=rng.uniform(0.05, 0.3),
            base_com=rng.uniform(0.05, 0.3),
            base_inertia=rng.uniform(1e-4, 5e-3),
            extension_mass=rng.uniform(0.05, 0.3),
            arm_viscous=rng.uniform(0.0, 0.05),
            pendulum_viscous=rng.uniform(0.0, 0.02),
            arm_coulomb=rng.uniform(0.0, 0.1),
        )
        base = true.replace(base_com=0.1, base_inertia=0.0, arm_inertia=0.01, arm_viscous=0.0)
        got = params_from_sigma(sigma(true, 0.0), base=base)
        for name in ("arm_inertia", "base_com", "base_inertia", "arm_viscous", "pendulum_viscous", "arm_coulomb"):
            assert getattr(got, name) == pytest.approx(getattr(true, name), rel=1e-9, abs=1e-15), name
        np.testing.assert_allclose(sigma(got, 0.4), sigma(true, 0.4), rtol=1e-12)


@pytest.mark.parametrize(
    "sig, match",
    [
        ((0.1, 0.06, 0.15), "expected 6 finite σ values"),
        ((0.1, math.nan, 0.15, 0.03, 0.01, 0.1), "expected 6 finite σ values"),
        ((0.001, 0.0606, 0.156, 0.03, 0.01, 0.1), "not reachable"),  # arm inertia < 0
        ((0.1125, 0.01, 0.156, 0.03, 0.01, 0.1), "not reachable"),  # J2 < m a²
        ((0.1125, 0.0606, 0.01, 0.03, 0.01, 0.1), "not reachable"),  # base CoM < 0
    ],
)
def test_params_from_sigma_rejects_impossible_sigma(sig: tuple, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        params_from_sigma(sig)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("base_mass", -0.1, r"base_mass: expected > 0, found -0.1"),
        ("extension_mass", 0.0, r"extension_mass: expected > 0"),
        ("torque_constant", 0.0, r"torque_constant: expected > 0, found 0.0"),
        ("arm_inertia", math.nan, r"arm_inertia: expected a finite number, found nan"),
        ("gravity", math.inf, r"gravity: expected a finite number"),
        ("stroke", "0.6", r"stroke: expected a real number, found '0.6'"),
        ("base_com", True, r"base_com: expected a real number, found True"),
        ("arm_viscous", -1e-3, r"arm_viscous: expected >= 0"),
        ("extension_inertia", -1.0, r"extension_inertia: expected >= 0"),
        ("current_time_constant", -0.01, r"current_time_constant: expected >= 0"),
        ("current_max", -10.0, r"current_max: expected > 0"),
    ],
)
def test_impossible_parameters_raise(field: str, value: object, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        PlantParams(**{field: value})
    with pytest.raises(InvalidParameterError, match=match):
        DEFAULT.replace(**{field: value})


def test_replace_with_unknown_field_raises() -> None:
    with pytest.raises(InvalidParameterError, match=r"unknown PlantParams field\(s\) \['mass'\]"):
        DEFAULT.replace(mass=1.0)
    with pytest.raises(InvalidParameterError, match=r"unknown SensorParams field"):
        SensorParams().replace(counts=1)


def test_params_are_frozen() -> None:
    with pytest.raises(AttributeError):
        DEFAULT.base_mass = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("arm_counts_per_rev", -1, "expected a non-negative integer"),
        ("arm_counts_per_rev", 4096.0, "expected a non-negative integer"),
        ("delay_samples", 2, "expected 0 or 1"),
        ("current_noise_std", -0.1, "expected >= 0"),
        ("current_range", 0.0, "expected > 0"),
        ("current_offset", math.nan, "expected a finite real number"),
    ],
)
def test_impossible_sensor_parameters_raise(field: str, value: object, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        SensorParams(**{field: value})
