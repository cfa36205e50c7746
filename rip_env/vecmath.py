"""sin, cos, log and the angle wrap of the compiled kernels, in plain arithmetic.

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

``log`` (used by the sensor noise's inverse normal CDF) is fdlibm's: x = 2^e·m with
m ∈ [√½, √2) found by exact scalings with powers of two (compares and selects, no bit
manipulation), then log(1 + f) = f − f²/2 + s(f²/2 + R(s²)) with s = f/(2 + f) and fdlibm's
polynomial R; within 1 ulp of the C library for 2⁻⁶⁴ <= x < 2⁶⁴ (tested), the range its one
caller needs (uniform draws >= 2⁻⁵⁴): six scaling steps cover it, and each step costs every
env of the vector env's loop.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Linked into every kernel that calls them (inlined there by LLVM); cached as part of those.
_inline = numba.njit(nogil=True, error_model="numpy")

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
_PER_TWO_PI = 1.0 / _TWO_PI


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
    w = t - _TWO_PI * np.floor(t * _PER_TWO_PI) - math.pi
    # Rounding can leave w one ulp outside the interval.
    if w < -math.pi:
        w += _TWO_PI
    if w >= math.pi:
        w -= _TWO_PI
    return w


LOG_RANGE = (2.0**-64, 2.0**64)
"""[low, high) of the arguments ``log`` supports."""

_LN2_HI = 6.93147180369123816490e-01  # ln 2, high 32 bits
_LN2_LO = 1.90821492927058770002e-10  # ln 2 - _LN2_HI
_SQRT_HALF = 0.70710678118654752440
_LG1, _LG2, _LG3 = 6.666666666666735130e-01, 3.999999999940941908e-01, 2.857142874366239149e-01
_LG4, _LG5, _LG6 = 2.222219843214978396e-01, 1.818357216161805012e-01, 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01


@_inline
def _rescale(x: float, e: float, step: float, scale: float) -> tuple[float, float]:
    """(x·scale, e − step) if x < 1/scale, (x/scale, e + step) if x >= scale, else (x, e);
    scale = 2^step, so the scaling is exact."""
    small = x < 1.0 / scale
    big = x >= scale
    x = x * scale if small else x
    x = x / scale if big else x
    e = e - step if small else e
    e = e + step if big else e
    return x, e


@_inline
def log(x: float) -> float:
    """ln x for 2⁻⁶⁴ <= x < 2⁶⁴ (module docstring)."""
    # x = 2^e·m by exact scalings, halving the exponent range at each step (written out, not
    # as a loop: numba's parallel-loop analysis cannot follow a loop-carried x inside prange).
    x, e = _rescale(x, 0.0, 32.0, 2.0**32)
    x, e = _rescale(x, e, 16.0, 2.0**16)
    x, e = _rescale(x, e, 8.0, 2.0**8)
    x, e = _rescale(x, e, 4.0, 2.0**4)
    x, e = _rescale(x, e, 2.0, 2.0**2)
    x, e = _rescale(x, e, 1.0, 2.0)
    # Now x is in [1/2, 2): bring it into [√½, √2).
    low = x < _SQRT_HALF
    x = x * 2.0 if low else x
    e = e - 1.0 if low else e
    high = x >= 2.0 * _SQRT_HALF
    x = x * 0.5 if high else x
    e = e + 1.0 if high else e
    f = x - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    return e * _LN2_HI - ((hfsq - (s * (hfsq + r) + e * _LN2_LO)) - f)
