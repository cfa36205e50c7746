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

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env.params import SensorParams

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


@numba.njit(cache=True, nogil=True)
def wrap_angle(theta: float) -> float:
    """θ wrapped to [-π, π) [rad]."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True, nogil=True)
def _quantize(value: float, step: float) -> float:
    if step <= 0.0:
        return value
    return math.floor(value / step + 0.5) * step


@numba.njit(cache=True, nogil=True)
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
    ``extension`` the true d [m] and ``noise`` one standard-normal draw.
    """
    out[0] = _quantize(x[0], sc[S_Q1])
    out[1] = wrap_angle(_quantize(x[2], sc[S_Q2]))
    i_m = current + sc[S_OFFSET] + sc[S_NOISE] * noise
    rng = sc[S_RANGE]
    out[2] = min(max(i_m, -rng), rng)
    out[3] = _quantize(extension, sc[S_EXT_RES])
