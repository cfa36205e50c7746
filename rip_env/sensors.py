"""Sensor model: encoder quantization, current-sensor noise, offset and saturation.

The compiled ``measure`` kernel is shared by the simulated env, the vector env and the device
emulator, so that every simulated measurement goes through one path.

Conventions: an encoder with n counts per revolution reports round(θ/q)·q with q = 2π/n
(quantization error within ±q/2, zero mean); θ2 is then wrapped to [-π, π) with 0 upright.
The current sensor reports clip(i + offset + σ_n·ν, ±range) with ν ~ N(0, 1) drawn from the
env's generator; the extension sensor rounds d to its resolution.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env import trig
from rip_env.jitcache import source_stamp
from rip_env.params import SensorParams
from rip_env.trig import wrap_angle

S_Q1, S_Q2, S_NOISE, S_OFFSET, S_RANGE, S_EXT_RES = range(6)
N_SENSOR_COEFFS = 6


def sensor_coefficients(s: SensorParams) -> NDArray[np.float64]:
    """[q1 rad, q2 rad, noise std A, offset A, range A, extension resolution m] for ``measure``."""
    c = np.empty(N_SENSOR_COEFFS)
    c[S_Q1] = 2.0 * math.pi / s.arm_counts_per_rev if s.arm_counts_per_rev else 0.0
    c[S_Q2] = 2.0 * math.pi / s.pendulum_counts_per_rev if s.pendulum_counts_per_rev else 0.0
    c[S_NOISE] = s.current_noise_std
    c[S_OFFSET] = s.current_offset
    c[S_RANGE] = s.current_range
    c[S_EXT_RES] = s.extension_resolution
    return c


_inline = numba.njit(nogil=True, error_model="numpy", inline="always")

SensorCoefficients = tuple[float, float, float, float, float, float]
"""The ``N_SENSOR_COEFFS`` sensor coefficients as a tuple, in the order of the ``S_*`` indices."""


@_inline
def sensor_tuple(sc: NDArray[np.float64]) -> SensorCoefficients:
    """The sensor coefficient vector ``sc`` (length ``N_SENSOR_COEFFS``) as a tuple."""
    return sc[0], sc[1], sc[2], sc[3], sc[4], sc[5]


@_inline
def sensor_tuple_at(sc: NDArray[np.float64], k: int) -> SensorCoefficients:
    """Column k of a (``N_SENSOR_COEFFS``, N) sensor coefficient array as a tuple."""
    return sc[0, k], sc[1, k], sc[2, k], sc[3, k], sc[4, k], sc[5, k]


@_inline
def _quantize(value: float, step: float) -> float:
    if step <= 0.0:
        return value
    return np.floor(value / step + 0.5) * step


@_inline
def sample(
    s: SensorCoefficients, theta1: float, theta2: float, current: float, extension: float, noise: float
) -> tuple[float, float, float, float]:
    """The sensors' reading (θ1 rad, θ2 rad wrapped, i A, d m) of the true θ1, θ2 [rad],
    current [A] and extension [m], with ``noise`` one standard-normal draw.

    Arithmetic and ``floor`` only (``rip_env.trig``), so that the vector env's loop over envs
    vectorizes; every simulated measurement goes through this.
    """
    i_m = current + s[S_OFFSET] + s[S_NOISE] * noise
    rng = s[S_RANGE]
    return (
        _quantize(theta1, s[S_Q1]),
        wrap_angle(_quantize(theta2, s[S_Q2])),
        min(max(i_m, -rng), rng),
        _quantize(extension, s[S_EXT_RES]),
    )


def _entry_points(stamp: str) -> Any:
    """Build the cached ``measure`` (``stamp``: the source of ``rip_env.trig``, which it
    compiles in; see ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def measure(
        sc: NDArray[np.float64],
        x: NDArray[np.float64],
        current: float,
        extension: float,
        noise: float,
        out: NDArray[np.float64],
    ) -> None:
        """Write [θ1 rad, θ2 rad (wrapped), i A, d m] as measured into ``out`` (length 4).

        x = [θ1, θ̇1, θ2, θ̇2] is the true state, ``current`` the true motor current [A],
        ``extension`` the true d [m] and ``noise`` one standard-normal draw (``sample``).
        """
        stamp  # noqa: B018  (part of numba's cache key)
        out[0], out[1], out[2], out[3] = sample(
            sensor_tuple(sc), x[0], x[2], current, extension, noise
        )

    return measure


measure = _entry_points(source_stamp(trig))
