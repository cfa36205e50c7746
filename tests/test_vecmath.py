"""``rip_env.vecmath`` against the C library: sin and cos within 2 ulp, log within 1 ulp, the
angle wrap to rounding.

The plant kernels use these instead of ``math.sin``/``math.cos`` (so that the loops over envs
vectorize); every physics test then checks the model through them.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from rip_env.vecmath import EXACT_RANGE, LOG_RANGE, log, sincos, wrap_angle


@numba.njit
def _sincos_all(xs: np.ndarray) -> np.ndarray:
    out = np.empty((2, xs.shape[0]))
    for j in range(xs.shape[0]):
        out[0, j], out[1, j] = sincos(xs[j])
    return out


def _ulps(got: np.ndarray, want: np.ndarray) -> float:
    """Largest error in units of the last place of the C library's result (at least 2⁻⁵³
    in absolute terms, so that results near 0 are judged against the scale of 1)."""
    unit = np.maximum(np.spacing(np.abs(want)), np.spacing(1.0) / 2)
    return float(np.max(np.abs(got - want) / unit))


@pytest.mark.parametrize("scale", [1e-8, 1.0, math.pi, 30.0, 1e3, 1e5, EXACT_RANGE])
def test_sincos_within_two_ulp_of_the_c_library(scale: float) -> None:
    xs = np.random.default_rng(0).uniform(-scale, scale, 200_000)
    got = _sincos_all(xs)
    assert _ulps(got[0], np.sin(xs)) <= 2.0
    assert _ulps(got[1], np.cos(xs)) <= 2.0


def test_sincos_at_quadrant_boundaries_and_special_values() -> None:
    k = np.arange(-64, 65)
    near = np.concatenate([k * (math.pi / 4), np.nextafter(k * (math.pi / 4), np.inf)])
    got = _sincos_all(near)
    assert _ulps(got[0], np.sin(near)) <= 2.0 and _ulps(got[1], np.cos(near)) <= 2.0
    assert sincos(0.0) == (0.0, 1.0) and sincos(-0.0) == (0.0, 1.0)
    for bad in (math.nan, math.inf, -math.inf):
        assert all(math.isnan(v) for v in sincos(bad))
    # The pure-Python path (NUMBA_DISABLE_JIT) computes the same bits.
    xs = np.random.default_rng(1).uniform(-50, 50, 500)
    for x in xs:
        assert sincos.py_func(float(x)) == sincos(float(x))


def test_wrap_angle_range_and_value() -> None:
    rng = np.random.default_rng(2)
    thetas = np.concatenate([
        rng.uniform(-1e4, 1e4, 20_000),
        np.arange(-20, 21) * math.pi,
        np.nextafter(np.arange(-20, 21) * math.pi, -np.inf),
        [0.0, -0.0, 1e-300, -1e-300],
    ])
    for th in thetas:
        w = wrap_angle(float(th))
        assert -math.pi <= w < math.pi
        # The float modulo is exact; floor-based wrapping differs from it by rounding only.
        ref = (th + math.pi) % (2 * math.pi) - math.pi
        assert abs(w - ref) <= 4 * np.spacing(abs(th) + math.pi) or abs(abs(w - ref) - 2 * math.pi) < 1e-9
        assert wrap_angle.py_func(float(th)) == w


@numba.njit
def _log_all(xs: np.ndarray) -> np.ndarray:
    out = np.empty_like(xs)
    for j in range(xs.shape[0]):
        out[j] = log(xs[j])
    return out


def test_log_within_one_ulp_over_its_range() -> None:
    rng = np.random.default_rng(3)
    low, high = LOG_RANGE
    xs = np.concatenate([
        rng.random(100_000),  # the uniforms the noise transform sees
        np.exp2(rng.uniform(np.log2(low), np.log2(high), 100_000)),
        [low, 2.0**-54, 0.5, 1.0 - 2.0**-53, 1.0, 1.0 + 2.0**-52, math.sqrt(2.0), 2.0],
    ])
    xs = xs[xs > 0]
    got = _log_all(xs)
    want = np.log(xs)
    assert _ulps(got, want) <= 1.0
    assert got[-4] == 0.0
    assert log.py_func(0.3) == log(0.3)
