"""Sensor model: encoder quantization, current-sensor noise, offset and saturation.

The compiled ``measure`` kernel is shared by the simulated env, the vector env and the device
emulator, so that every simulated measurement goes through one path.

Conventions: an encoder with n counts per revolution reports round(θ/q)·q with q = 2π/n
(quantization error within ±q/2, zero mean); θ2 is then wrapped to [-π, π) with 0 upright.
The current sensor reports clip(i + offset + σ_n·ν, ±range) with ν ~ N(0, 1), drawn from the
env's generator as ν = Φ⁻¹(u) of a uniform u (``normal_quantile``); the extension sensor rounds
d to its resolution.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env import vecmath
from rip_env.jitcache import source_stamp
from rip_env.params import SensorParams
from rip_env.vecmath import log, wrap_angle

S_Q1, S_Q2, S_NOISE, S_OFFSET, S_RANGE, S_EXT_RES, S_PER_Q1, S_PER_Q2, S_PER_EXT_RES = range(9)
N_SENSOR_COEFFS = 9


def sensor_coefficients(s: SensorParams) -> NDArray[np.float64]:
    """[q1 rad, q2 rad, noise std A, offset A, range A, extension resolution m, 1/q1 1/rad,
    1/q2 1/rad, 1/resolution 1/m] for ``sample``; a step of 0 means no quantization.

    The reciprocals let the kernels quantize with a multiplication instead of a division.
    """
    c = np.zeros(N_SENSOR_COEFFS)
    if s.arm_counts_per_rev:
        c[S_Q1] = 2.0 * math.pi / s.arm_counts_per_rev
        c[S_PER_Q1] = 1.0 / c[S_Q1]
    if s.pendulum_counts_per_rev:
        c[S_Q2] = 2.0 * math.pi / s.pendulum_counts_per_rev
        c[S_PER_Q2] = 1.0 / c[S_Q2]
    c[S_NOISE] = s.current_noise_std
    c[S_OFFSET] = s.current_offset
    c[S_RANGE] = s.current_range
    c[S_EXT_RES] = s.extension_resolution
    if s.extension_resolution > 0.0:
        c[S_PER_EXT_RES] = 1.0 / s.extension_resolution
    return c


# Linked into the kernels that call them (inlined there by LLVM); cached as part of those.
_inline = numba.njit(nogil=True, error_model="numpy")

SensorCoefficients = tuple[float, float, float, float, float, float, float, float, float]
"""The ``N_SENSOR_COEFFS`` sensor coefficients as a tuple, in the order of the ``S_*`` indices."""


@_inline
def sensor_tuple(sc: NDArray[np.float64]) -> SensorCoefficients:
    """The sensor coefficient vector ``sc`` (length ``N_SENSOR_COEFFS``) as a tuple."""
    return sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6], sc[7], sc[8]


@_inline
def sensor_tuple_at(sc: NDArray[np.float64], k: int) -> SensorCoefficients:
    """Column k of a (``N_SENSOR_COEFFS``, N) sensor coefficient array as a tuple."""
    return sc[0, k], sc[1, k], sc[2, k], sc[3, k], sc[4, k], sc[5, k], sc[6, k], sc[7, k], sc[8, k]


@_inline
def _quantize(value: float, step: float, per_step: float) -> float:
    """round(value/step)·step, with per_step = 1/step; value itself for step <= 0."""
    if step <= 0.0:
        return value
    return np.floor(value * per_step + 0.5) * step


# Wichura's algorithm AS241 (PPND16): Φ⁻¹ to about 1e-16 relative, as rational functions in
# three regions; numerator and denominator coefficients, lowest degree first.
_A = (3.3871328727963666080e0, 1.3314166789178437745e2, 1.9715909503065514427e3,
      1.3731693765509461125e4, 4.5921953931549871457e4, 6.7265770927008700853e4,
      3.3430575583588128105e4, 2.5090809287301226727e3)
_B = (1.0, 4.2313330701600911252e1, 6.8718700749205790830e2, 5.3941960214247511077e3,
      2.1213794301586595867e4, 3.9307895800092710610e4, 2.8729085735721942674e4,
      5.2264952788528545610e3)
_C = (1.42343711074968357734e0, 4.63033784615654529590e0, 5.76949722146069140550e0,
      3.64784832476320460504e0, 1.27045825245236838258e0, 2.41780725177450611770e-1,
      2.27238449892691845833e-2, 7.74545014278341407640e-4)
_D = (1.0, 2.05319162663775882187e0, 1.67638483018380384940e0, 6.89767334985100004550e-1,
      1.48103976427480074590e-1, 1.51986665636164571966e-2, 5.47593808499534494600e-4,
      1.05075007164441684324e-9)
_E = (6.65790464350110377720e0, 5.46378491116411436990e0, 1.78482653991729133580e0,
      2.96560571828504891230e-1, 2.65321895265761230930e-2, 1.24266094738807843860e-3,
      2.71155556874348757815e-5, 2.01033439929228813265e-7)
_F = (1.0, 5.99832206555887937690e-1, 1.36929880922735805310e-1, 1.48753612908506148525e-2,
      7.86869131145613259100e-4, 1.84631831751005468180e-5, 1.42151175831644588870e-7,
      2.04426310338993978564e-15)
_U_MIN = 2.0**-54
"""Smallest uniform used: a draw of exactly 0 (probability 2⁻⁵³) maps to Φ⁻¹(2⁻⁵⁴) = −8.3."""


@_inline
def _rational(c: tuple[float, ...], d: tuple[float, ...], r: float) -> float:
    num = ((((((c[7] * r + c[6]) * r + c[5]) * r + c[4]) * r + c[3]) * r + c[2]) * r + c[1]) * r + c[0]
    den = ((((((d[7] * r + d[6]) * r + d[5]) * r + d[4]) * r + d[3]) * r + d[2]) * r + d[1]) * r + d[0]
    return num / den


@_inline
def _tail(r: float) -> float:
    """AS241's tail rational functions at r = sqrt(−ln p): one evaluation, with the
    coefficients of the region (r <= 5 or beyond) selected first."""
    near = r <= 5.0
    x = r - 1.6 if near else r - 5.0
    # Written out rather than as a loop (see rip_env.vecmath.log).
    c = (
        _C[0] if near else _E[0], _C[1] if near else _E[1], _C[2] if near else _E[2],
        _C[3] if near else _E[3], _C[4] if near else _E[4], _C[5] if near else _E[5],
        _C[6] if near else _E[6], _C[7] if near else _E[7],
    )
    d = (
        1.0, _D[1] if near else _F[1], _D[2] if near else _F[2], _D[3] if near else _F[3],
        _D[4] if near else _F[4], _D[5] if near else _F[5], _D[6] if near else _F[6],
        _D[7] if near else _F[7],
    )
    return _rational(c, d, x)


@_inline
def normal_quantile(u: float) -> float:
    """Φ⁻¹(u): the standard-normal value whose probability below is u ∈ [0, 1).

    The sensor noise is drawn by inverse transform, Φ⁻¹ of the env generator's uniforms
    (``Generator.random``), rather than by ``Generator.standard_normal``: uniforms cost a fifth
    as much to draw, and the vector env draws about a million per second. AS241 (Wichura 1988),
    accurate to about 1e-16 relative (tested against scipy.special.ndtri). Both the central
    and the tail rational functions are evaluated and one is selected, with ``rip_env.vecmath``'s
    ``log``, so that the vector env's sensor loop vectorizes.
    """
    p = max(u, _U_MIN)
    q = p - 0.5
    central = q * _rational(_A, _B, 0.180625 - q * q)
    r = math.sqrt(-log(p if q < 0.0 else 1.0 - p))
    tail = _tail(r)
    tail = -tail if q < 0.0 else tail
    return central if abs(q) <= 0.425 else tail


@_inline
def sample(
    s: SensorCoefficients, theta1: float, theta2: float, current: float, extension: float, noise: float
) -> tuple[float, float, float, float]:
    """The sensors' reading (θ1 rad, θ2 rad wrapped, i A, d m) of the true θ1, θ2 [rad],
    current [A] and extension [m], with ``noise`` one standard-normal draw.

    Arithmetic and ``floor`` only (``rip_env.vecmath``), so that the vector env's loop over envs
    vectorizes; every simulated measurement goes through this.
    """
    i_m = current + s[S_OFFSET] + s[S_NOISE] * noise
    rng = s[S_RANGE]
    return (
        _quantize(theta1, s[S_Q1], s[S_PER_Q1]),
        wrap_angle(_quantize(theta2, s[S_Q2], s[S_PER_Q2])),
        min(max(i_m, -rng), rng),
        _quantize(extension, s[S_EXT_RES], s[S_PER_EXT_RES]),
    )


def _entry_points(stamp: str) -> tuple[Any, Any]:
    """Build the cached ``measure`` and ``measure_uniform`` (``stamp``: the source of
    ``rip_env.vecmath``, which they compile in; see ``rip_env.jitcache``)."""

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

    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def measure_uniform(
        sc: NDArray[np.float64],
        x: NDArray[np.float64],
        current: float,
        extension: float,
        u: float,
        out: NDArray[np.float64],
    ) -> None:
        """``measure`` with the noise Φ⁻¹(u) of a uniform draw u ∈ [0, 1) (``normal_quantile``).

        The simulated backend's reset calls this rather than ``normal_quantile`` from Python,
        which would compile it afresh in every process (it is not cached on its own).
        """
        stamp  # noqa: B018  (part of numba's cache key)
        out[0], out[1], out[2], out[3] = sample(
            sensor_tuple(sc), x[0], x[2], current, extension, normal_quantile(u)
        )

    return measure, measure_uniform


measure, measure_uniform = _entry_points(source_stamp(vecmath))
