"""The paper's derivative low-pass filters G0, G1, G2 (eq. 12), discretized by (13).

    G0(s) = 1 / (1 + τf s)³,   G1(s) = s G0(s),   G2(s) = s² G0(s)

G1 and G2 give the filtered velocity and acceleration of an angle θ directly, θ̇_a = G1 θ and
θ̈_a = G2 θ, so that every regressor signal carries the same lag as θ_a = G0 θ and the filtered
current i_a = G0 i (NOTES.md: the consistent reading of (11)). The bilinear transform
s = (2/T)(z − 1)/(z + 1) keeps the filters stable for any τf > 0 and T > 0; the coefficients
come from ``scipy.signal.bilinear``.

``FilterBank`` runs several third-order channels at once in direct form II transposed, with
no allocation per sample: a compiled kernel (``df2t_step``) updates a range of channels in
place; ``df2t_step.py_func`` is the uncompiled reference.

A bank is one "packed" array (n_channels, 11): row k = [b0..b3, a0..a3, z0..z2], the
coefficients in powers of z⁻¹ (a0 = 1) and the DF-II-T state. Channel k maps input x[k] to
output y[k]. One array keeps the compiled agent kernels' argument lists short.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env.errors import InvalidOptionError

ORDER = 3
"""Order of every filter of the bank (the paper's G0 is third order)."""


def continuous_filter(kind: int, tau: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator and denominator (descending powers of s) of G_kind, kind ∈ {0, 1, 2}.

    ``tau`` = τf [s]. G_kind(s) = s^kind / (1 + τf s)³.
    """
    _check_tau(tau)
    if kind not in (0, 1, 2):
        raise InvalidOptionError(f"filter kind: expected 0, 1 or 2, found {kind!r}")
    den = np.array([tau**3, 3.0 * tau**2, 3.0 * tau, 1.0])
    num = np.zeros(kind + 1)
    num[0] = 1.0
    return num, den


def discrete_filter(kind: int, tau: float, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bilinear (Tustin) discretization of G_kind at period ``dt`` = T [s], eq. (13).

    Returns (b, a), both of length 4, a[0] = 1, in powers of z⁻¹.
    """
    _check_dt(dt)
    num, den = continuous_filter(kind, tau)
    import scipy.signal  # here: it takes half a second to import, and only this reference needs it

    b, a = scipy.signal.bilinear(num, den, fs=1.0 / dt)
    b = np.concatenate((np.zeros(ORDER + 1 - b.size), b)) if b.size < ORDER + 1 else b
    return b / a[0], a / a[0]


_TUSTIN_NUMERATORS = (
    np.array([1.0, 3.0, 3.0, 1.0]),    # (1 + z⁻¹)³
    np.array([1.0, 1.0, -1.0, -1.0]),  # (1 − z⁻¹)(1 + z⁻¹)²
    np.array([1.0, -1.0, -1.0, 1.0]),  # (1 − z⁻¹)²(1 + z⁻¹)
)


def tustin_filter(kind: int, tau: float, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``discrete_filter`` in closed form: with s = (2/T)(1 − z⁻¹)/(1 + z⁻¹) and c = 2τ/T,
    G_kind = (2/T)^kind (1 − z⁻¹)^kind (1 + z⁻¹)^(3−kind) / ((1 + c) + (1 − c) z⁻¹)³.

    A few µs where ``scipy.signal.bilinear`` takes about 0.4 ms per channel, equal to it within
    1e-15 (tests/test_filters.py), not bit for bit; for a bank rebuilt inside a running control
    loop (``packed_bank(..., closed_form=True)``), while construction keeps ``discrete_filter``.
    """
    _check_tau(tau)
    _check_dt(dt)
    if kind not in (0, 1, 2):
        raise InvalidOptionError(f"filter kind: expected 0, 1 or 2, found {kind!r}")
    c = 2.0 * tau / dt
    p, m = 1.0 + c, 1.0 - c
    den = np.array([p**3, 3.0 * p * p * m, 3.0 * p * m * m, m**3])
    num = _TUSTIN_NUMERATORS[kind] * (2.0 / dt) ** kind
    return num / den[0], den / den[0]


def _check_tau(tau: float) -> None:
    if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not math.isfinite(tau) or tau <= 0:
        raise InvalidOptionError(f"filter time constant τf: expected a positive number of seconds, found {tau!r}")


def _check_dt(dt: float) -> None:
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise InvalidOptionError(f"sampling period T: expected a positive number of seconds, found {dt!r}")


# packed layout of one channel: [b0, b1, b2, b3, a0, a1, a2, a3, z0, z1, z2]
PACKED = 2 * (ORDER + 1) + ORDER
"""Row length of a packed filter bank."""


# Explicit signatures: a call from compiled code passes its constant channel bounds as Literal
# ints, and without them numba compiled one copy per pair of constants (four of df2t_step and
# two of df2t_steady in a cold start of the self-tuning agent); with them every call converts
# to the one int64 signature.
@numba.njit("void(float64[:, ::1], float64[::1], float64[::1], int64, int64)", cache=True, nogil=True)
def df2t_step(fb: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64], k0: int, k1: int) -> None:
    """One sample of channels k0 ≤ k < k1 of the packed bank ``fb`` (n, 11), in place.

    Direct form II transposed: y[k] = b0 x[k] + z0;  z_j = b_{j+1} x[k] − a_{j+1} y[k] + z_{j+1}.
    """
    for k in range(k0, k1):
        xk = x[k]
        yk = fb[k, 0] * xk + fb[k, 8]
        fb[k, 8] = fb[k, 1] * xk - fb[k, 5] * yk + fb[k, 9]
        fb[k, 9] = fb[k, 2] * xk - fb[k, 6] * yk + fb[k, 10]
        fb[k, 10] = fb[k, 3] * xk - fb[k, 7] * yk
        y[k] = yk


@numba.njit("void(float64[:, ::1], float64[::1], int64, int64)", cache=True, nogil=True)
def df2t_steady(fb: NDArray[np.float64], x: NDArray[np.float64], k0: int, k1: int) -> None:
    """Set channels k0 ≤ k < k1 to their steady state for constant inputs x[k] (no start transient)."""
    for k in range(k0, k1):
        # steady output y = x·Σb/Σa (a0 = 1); the state recursion at rest then gives z
        sb = fb[k, 0] + fb[k, 1] + fb[k, 2] + fb[k, 3]
        sa = fb[k, 4] + fb[k, 5] + fb[k, 6] + fb[k, 7]
        yk = x[k] * sb / sa
        fb[k, 10] = fb[k, 3] * x[k] - fb[k, 7] * yk
        fb[k, 9] = fb[k, 2] * x[k] - fb[k, 6] * yk + fb[k, 10]
        fb[k, 8] = fb[k, 1] * x[k] - fb[k, 5] * yk + fb[k, 9]


def packed_bank(kinds: tuple[int, ...], taus: tuple[float, ...], dt: float,
                closed_form: bool = False) -> NDArray[np.float64]:
    """A zero-state packed bank (len(kinds), 11) of G_kind(τ) filters at period ``dt`` [s]
    (``closed_form``: the coefficients of ``tustin_filter``, else of ``discrete_filter``)."""
    if len(kinds) != len(taus):
        raise InvalidOptionError(f"filter bank: expected one τf per channel, found {len(kinds)} kinds and {len(taus)} τf")
    design = tustin_filter if closed_form else discrete_filter
    fb = np.zeros((len(kinds), PACKED))
    for k, (kind, t) in enumerate(zip(kinds, taus)):
        b, a = design(kind, t, dt)
        fb[k, 0:4] = b
        fb[k, 4:8] = a
    return fb


class FilterBank:
    """Several third-order filters updated together, one input and one output per channel.

    Parameters
    ----------
    kinds
        Filter kind per channel (0: G0, 1: G1, 2: G2).
    tau
        τf [s], one for all channels or one per channel.
    dt
        Sampling period T [s].
    """

    def __init__(self, kinds: tuple[int, ...], tau: float | tuple[float, ...], dt: float) -> None:
        n = len(kinds)
        taus = (tau,) * n if isinstance(tau, (int, float)) else tuple(tau)
        self.kinds = tuple(int(k) for k in kinds)
        self.taus = tuple(float(t) for t in taus)
        self.dt = float(dt)
        self.fb = packed_bank(self.kinds, self.taus, self.dt)
        self.y = np.zeros(n)

    @property
    def n_channels(self) -> int:
        return self.fb.shape[0]

    def reset(self, x0: NDArray[np.float64] | None = None) -> None:
        """Zero state, or the steady state for constant inputs ``x0`` (n_channels,)."""
        self.fb[:, 8:] = 0.0
        self.y[:] = 0.0
        if x0 is not None:
            df2t_steady(self.fb, np.ascontiguousarray(x0, dtype=np.float64), 0, self.n_channels)

    def step(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Filter one sample ``x`` (n_channels,); returns the output array (reused, not a copy)."""
        df2t_step(self.fb, np.ascontiguousarray(x, dtype=np.float64), self.y, 0, self.n_channels)
        return self.y

    def run(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Filter a whole record ``x`` (n_samples, n_channels) from the current state."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        out = np.empty_like(x)
        for k in range(x.shape[0]):
            df2t_step(self.fb, x[k], self.y, 0, self.n_channels)
            out[k] = self.y
        return out
