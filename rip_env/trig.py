"""sin, cos and the angle wrap of the compiled kernels, in plain arithmetic.

The plant kernels take sin and cos of θ2 four times per RK4 step. ``math.sin``/``math.cos``
compile to calls into the C library, which stop LLVM from vectorizing a loop over many envs
(numba would need Intel's SVML for that, which is an optional binary dependency whose results
differ from the C library's). ``sincos`` here is made of additions, multiplications and
``floor`` only, so the vector env's loop over envs compiles to SIMD code, and the single env,
which calls the same function, gets the same bits.

Method (fdlibm's, without its tail word): k = round(x·2/π); r = x − k·π/2 with π/2 split into
three parts of 33, 33 and 53 bits (Cody-Waite), so that k·P1 and k·P2 are exact for
|k| < 2²⁰; sin and cos of r ∈ [−π/4, π/4] by fdlibm's minimax polynomials; the quadrant k mod 4
picks and signs them. Accuracy: within 2 ulp of the C library for |x| <= ``EXACT_RANGE``
(tested; the reduction's last subtraction rounds, which fdlibm corrects with a tail word
this version omits); beyond, the reduction loses about log2(|x|/EXACT_RANGE) bits (|θ2| > 10⁶ rad means the
pendulum has spun for hours). NaN and ±inf give NaN.

``wrap_angle`` wraps to [−π, π) with ``floor`` instead of the float modulo (``fmod``, also a C
library call), for the same reason.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Inlined at numba's IR level into every kernel that calls them; compiled as part of those.
_inline = numba.njit(nogil=True, error_model="numpy", inline="always")

EXACT_RANGE = 2.0**20 * math.pi / 2.0
"""|x| [rad] up to which the argument reduction is exact (k·P1 and k·P2 have <= 53 bits)."""

_TWO_OVER_PI = 6.36619772367581382433e-01
_P1 = 1.57079632673412561417e00  # first 33 bits of π/2
_P2 = 6.07710050630396597660e-11  # next 33 bits
_P2T = 2.02226624879595063154e-21  # π/2 − P1 − P2, rounded
# fdlibm __kernel_sin / __kernel_cos coefficients on [−π/4, π/4].
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11

_TWO_PI = 2.0 * math.pi


@_inline
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x) for x [rad]; accuracy in the module docstring."""
    k = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _P1) - k * _P2) - k * _P2T
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    q = k - 4.0 * np.floor(0.25 * k)  # quadrant 0, 1, 2 or 3
    odd = q == 1.0 or q == 3.0
    sn = c if odd else s
    cs = s if odd else c
    if q >= 2.0:
        sn = -sn
    if q == 1.0 or q == 2.0:
        cs = -cs
    return sn, cs


@_inline
def wrap_angle(theta: float) -> float:
    """θ [rad] wrapped to [−π, π)."""
    t = theta + math.pi
    w = t - _TWO_PI * np.floor(t / _TWO_PI) - math.pi
    # Rounding can leave w one ulp outside the interval.
    if w < -math.pi:
        w += _TWO_PI
    if w >= math.pi:
        w -= _TWO_PI
    return w
