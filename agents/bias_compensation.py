"""Bias-compensated least squares (BCLS) for the encoder-quantization noise in the regressor.

A regressor column that is a linear filter of a quantized angle, c = G_c[θ_m] with
θ_m = θ + e, carries the noise v_c = G_c[e]. Least squares on noisy columns attenuates their
coefficients (errors in variables): E[ΦᵀΦ] = Φ0ᵀΦ0 + N·Σ_v. BCLS subtracts N·Σ_v from the normal
matrix before solving. With e modelled as white, variance q²/12 (q = one count [rad]),

    Cov(v_a, v_b) = (q²/12)·Σ_k h_a[k]·h_b[k],

h the impulse responses of the discrete filters (``agents.filters.discrete_filter``). The nonlinear
product columns (G0[(1 − cos θ2)·θ̈1] and the like) are not compensated: their noise is scaled
by the small factors sin θ2, 1 − cos θ2 (docs/agents.md, "encoder quantization as errors in
variables"). The white model is a little low for the G2 columns (the measured variance of
G2[e] is 1.0-1.4 × q²/12·Σh², Table 3's replay), so the compensation is partial.

The agent finds q from the data (``SelfTuningLQR.encoder_steps``, kept by its kernel): the
smallest non-zero change of an encoder's reading between samples is one count; with noise-free
sensors it is tiny, and so is the correction. The agent never reads the sensor settings.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from agents.filters import discrete_filter

_IMPULSE_SECONDS = 2.0
"""[s] Length of the impulse responses summed (τ ≤ 0.1 s: the tail is below 1e-12)."""


@functools.lru_cache(maxsize=32)
def noise_gains(tau: float, dt: float) -> tuple[float, float, float]:
    """(Σh1², Σh2², Σh1h2) of the bilinear G1, G2 at time constant ``tau`` [s] and period ``dt`` [s]:
    the variance [1/s², 1/s⁴] and covariance [1/s³] of G1[e], G2[e] per unit variance of a white e."""
    n = max(16, int(math.ceil(_IMPULSE_SECONDS / dt)))
    imp = np.zeros(n)
    imp[0] = 1.0
    h = []
    for kind in (1, 2):
        b, a = discrete_filter(kind, tau, dt)
        h.append(np.asarray(scipy.signal.lfilter(b, a, imp), dtype=np.float64))
    return float(h[0] @ h[0]), float(h[1] @ h[1]), float(h[0] @ h[1])


def two_stage_noise(n: float, q1: float, q2: float, tau_f: float, tau_p: float, dt: float,
                    l1: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """N·Σ_v of the two-stage fit's Gram matrices (``agents.self_tuning._accumulate_two_stage``):
    (arm (9, 9), pendulum (3, 3)) for ``n`` samples, arm encoder step ``q1`` [rad], pendulum
    encoder step ``q2`` [rad], arm row filter ``tau_f`` [s], pendulum row filter ``tau_p`` [s],
    period ``dt`` [s], arm length ``l1`` [m].

    Arm row (τf): a0 = G2θ1, a3 = G1θ2, a6 = G1θ1 carry the noise; pendulum row (τp):
    p0 = G2θ2 (the output of stage 1), p1 = l1/2·G2θ1, p2 = −G1θ2.
    """
    v1, v2 = q1 * q1 / 12.0, q2 * q2 / 12.0
    s11, s22, s12 = noise_gains(float(tau_f), float(dt))
    arm = np.zeros((9, 9))
    arm[0, 0] = v1 * s22
    arm[6, 6] = v1 * s11
    arm[0, 6] = arm[6, 0] = v1 * s12
    arm[3, 3] = v2 * s11
    p11, p22, p12 = noise_gains(float(tau_p), float(dt))
    pend = np.zeros((3, 3))
    pend[0, 0] = v2 * p22
    pend[1, 1] = v1 * l1 * l1 / 4.0 * p22
    pend[2, 2] = v2 * p11
    pend[0, 2] = pend[2, 0] = -v2 * p12
    return n * arm, n * pend
