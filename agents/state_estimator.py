"""The feedback state x̂ = [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s] from the measured angles.

The encoders (4096 counts/rev) quantize the angles to q = 1.53 mrad, so the backward difference
at T = 1 ms jumps by q/T = 1.5 rad/s between counts: multiplied by the gain on θ̇2 (≈ 6.6 A s)
that is a 10 A chatter. The velocities are therefore the outputs of the paper's G1 filter
(12) with a short time constant τv (default 3 ms), G1 = s/(1 + τv s)³ applied to the angle
and discretized by the bilinear transform (13): a derivative that rolls off above 1/τv ≈
330 rad/s, with a phase lag of about 3τv·ω at low frequency (≈ 0.1 rad at the pendulum's
10 rad/s). The angles themselves are used unfiltered (the quantization error is only q/2).

θ2 is taken relative to a reference (0 upright, π hanging), unwrapped across ±π so that the
filters never see the wrap-around jump.

State layout ``es`` (4,): [initialized flag, last raw θ2, unwrapped θ2 deviation, spare].
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from agents import filters
from agents.filters import df2t_step, df2t_steady, packed_bank
from rip_env.errors import InvalidOptionError
from rip_env.jitcache import source_stamp

E_INIT, E_RAW2, E_DEV2 = range(3)
N_EST_STATE = 4


@numba.njit(cache=True, nogil=True)
def wrap(a: float) -> float:
    """a wrapped to [-π, π) [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _entry_points(stamp: str) -> Any:
    """``estimator_step``, keyed by ``stamp`` (the source of ``agents.filters``, which it
    compiles in; ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True)
    def estimator_step(
        fb: NDArray[np.float64], es: NDArray[np.float64], io: NDArray[np.float64],
        th1: float, th2: float, ref2: float, xhat: NDArray[np.float64],
    ) -> None:
        """One sample: raw θ1, θ2 [rad] in, x̂ (4,) out. ``fb`` (2, 11) G1 filters; ``io`` (4,) scratch."""
        stamp  # part of numba's cache key: see rip_env.jitcache
        if es[E_INIT] == 0.0:
            es[E_INIT] = 1.0
            es[E_RAW2] = th2
            es[E_DEV2] = wrap(th2 - ref2)
            io[0] = th1
            io[1] = es[E_DEV2]
            df2t_steady(fb, io, 0, 2)
        else:
            es[E_DEV2] += wrap(th2 - es[E_RAW2])
            es[E_RAW2] = th2
        io[0] = th1
        io[1] = es[E_DEV2]
        df2t_step(fb, io, io[2:], 0, 2)
        xhat[0] = th1
        xhat[1] = io[2]
        xhat[2] = wrap(es[E_DEV2])
        xhat[3] = io[3]

    return estimator_step


estimator_step = _entry_points(source_stamp(filters))


class StateEstimator:
    """x̂ from raw angles via G1(τv) velocity filters (module docstring).

    Parameters
    ----------
    tau_v
        Velocity filter time constant τv [s].
    dt
        Sampling period [s].
    reference
        θ2 reference [rad]: 0 (upright) or π (hanging).
    """

    def __init__(self, tau_v: float = 3e-3, dt: float = 1e-3, reference: float = 0.0) -> None:
        if not (isinstance(tau_v, (int, float)) and math.isfinite(tau_v) and tau_v > 0):
            raise InvalidOptionError(f"tau_v: expected a positive number of seconds, found {tau_v!r}")
        self.tau_v = float(tau_v)
        self.dt = float(dt)
        self.reference = float(reference)
        self.fb = packed_bank((1, 1), (self.tau_v, self.tau_v), self.dt)
        self.es = np.zeros(N_EST_STATE)
        self.io = np.zeros(4)
        self.xhat = np.zeros(4)

    def reset(self) -> None:
        self.fb[:, 8:] = 0.0
        self.es[:] = 0.0
        self.xhat[:] = 0.0

    def update(self, th1: float, th2: float) -> NDArray[np.float64]:
        """x̂ (4,) after the raw measurement (θ1, θ2) [rad]; the array is reused."""
        estimator_step(self.fb, self.es, self.io, th1, th2, self.reference, self.xhat)
        return self.xhat
