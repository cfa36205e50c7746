"""A steady-state Kalman filter for the feedback state x̂ = [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s].

Why: the encoders quantize the angles to q = 2π/4096 = 1.53 mrad. The velocity filters of
``agents.state_estimator`` (G1 with τv = 3 ms) turn each count into a velocity step of about
q/(3τv) ≈ 0.2 rad/s, which the gain on θ̇2 (≈ 6.6 A s at d = 0, more at full extension) turns
into current chatter. A model-based observer uses what is known about the plant instead: the
sampled linear model at the σ in use and the commanded current.

Model (zero-order hold at the control period T): x_{k+1} = Ad x_k + Bd u_k + w_k,
y_k = C x_k + v_k with y = [θ1, θ2] (``rip_env.linear.C_OUTPUT``), A, B of (9) at σ
(``rip_env.linear.linear_matrices``) and u the saturated command [A] the agent applied.

- Measurement noise v: the encoder quantization, uniform on ±q/2, variance q²/12 per angle,
  with q from the agent's sensor resolution (``ObserverConfig.counts_per_rev``; default that
  of ``rip_env.params.SensorParams()``), never from the env's truth.
- Process noise w (the observer's tuning): a current disturbance of standard deviation
  ``input_noise`` [A] per sample entering like the command (w = Bd·n_u: it stands for the
  Coulomb friction σ6 sgn θ̇1 and the pushes, both current-like), plus an angular
  acceleration disturbance of ``accel_noise`` [rad/s²] per sample on each joint, held over
  the sample (w = Γd·n_a: it stands for model error, a σ that is off, the nonlinear terms).
  W = input_noise²·Bd Bdᵀ + accel_noise²·Γd Γdᵀ, V = diag(q1², q2²)/12.

The filter gain M (4, 2) is that of the steady-state Kalman filter in measurement-update form,
M = P Cᵀ (C P Cᵀ + V)⁻¹, where P is the stabilizing solution of the filter's discrete Riccati
equation P = Ad P Adᵀ − Ad P Cᵀ (C P Cᵀ + V)⁻¹ C P Adᵀ + W. It is computed by the eigenvector
method on the symplectic matrix of the dual problem (``agents.lqr._dare_eigen``, the discrete
counterpart of the paper's Hamiltonian eigenvector method), compiled, so that an agent can
redesign the observer together with its gain within tens of microseconds; the ZOH is compiled
too (``agents.lqr.zoh_kernel``). V and W are scaled by 1/V11 before the solve (the gain does
not change, P scales back), which keeps the symplectic matrix well conditioned. Tests check
the gain against python-control's ``dlqe`` and P against ``scipy.linalg.solve_discrete_are``.

Per sample (``observer_correct`` then, once the command is known, ``observer_predict``)::

    x̂_k   = x̂_k|k−1 + M (y_k − C x̂_k|k−1)     (innovation of θ2 wrapped to [-π, π))
    u_k   = sat(−F x̂_k)                          (the agent)
    x̂_k+1|k = Ad x̂_k + Bd u_k

A non-finite measurement (``nan_policy="hold"`` of the agents) skips the correction: the
estimate is the model's prediction for that sample, which is what a Kalman filter does with a
missing measurement (the velocity filters instead reuse the last finite angles).

Large angles (``switched_step``): the model is the linearization about upright, so the
observer is used only while the measured |θ2| < ``ObserverConfig.switch_angle`` (0.3 rad
default: there sin θ2 differs from θ2 by 1.5 %) and only for the upright reference. The G1
velocity filters of ``agents.state_estimator`` run every sample regardless (they are also what
the agent falls back to), so switching is bumpless both ways: leaving the band, x̂ becomes the
filters' estimate of the same state; entering it, the observer starts from the filters'
estimate of that sample.

Design array ``od`` (N_OD,): Ad (16, row-major) | Bd (4) | M (8, row-major 4 × 2).
State array ``ox`` (N_OX,): x̂_k|k−1 (4) | initialized flag | active flag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents import filters, lqr, state_estimator
from agents.lqr import (
    IllConditionedError,
    NotStabilizableError,
    _dare_eigen,
    _eig,
    _eye,
    _mm,
    zoh_kernel,
)
from agents.state_estimator import E_DEV2, estimator_step
from rip_env.errors import InvalidOptionError
from rip_env.jitcache import source_stamp
from rip_env.linear import linear_matrices
from rip_env.params import SensorParams

OD_AD, OD_BD, OD_M = 0, 16, 20
N_OD = 28
OX_INIT, OX_ACTIVE = 4, 5
N_OX = 6
ESTIMATORS = ("kalman", "filter")
"""Values of the agents' ``estimator`` option: this observer (default) or the G1 filters."""


@dataclass(frozen=True)
class ObserverConfig:
    """Noise model and switching rule of the Kalman observer (module docstring).

    Attributes
    ----------
    counts_per_rev
        Encoder counts per revolution (arm, pendulum) the agent assumes; the measurement noise
        is q²/12 with q = 2π/counts. Default: ``SensorParams()``'s 4096, 4096.
    input_noise
        Standard deviation [A] of the current-like process disturbance per sample.
    accel_noise
        Standard deviation [rad/s²] of the angular-acceleration process disturbance per sample
        on each joint.
    switch_angle
        The observer runs while |θ2| (from upright) is below this [rad]; above, x̂ is the G1
        filters' estimate.
    """

    counts_per_rev: tuple[int, int] = (
        SensorParams().arm_counts_per_rev, SensorParams().pendulum_counts_per_rev,
    )
    input_noise: float = 0.3
    accel_noise: float = 0.5
    switch_angle: float = 0.3

    def __post_init__(self) -> None:
        c = self.counts_per_rev
        if not (
            isinstance(c, tuple) and len(c) == 2
            and all(isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n > 0 for n in c)
        ):
            raise InvalidOptionError(f"counts_per_rev: expected two positive integers, found {c!r}")
        for name in ("input_noise", "accel_noise"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InvalidOptionError(f"{name}: expected a non-negative number, found {v!r}")
        if self.input_noise == 0 and self.accel_noise == 0:
            raise InvalidOptionError("input_noise, accel_noise: expected at least one positive, found both 0")
        s = self.switch_angle
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (0 < s <= math.pi):
            raise InvalidOptionError(f"switch_angle: expected a number in (0, π] rad, found {s!r}")

    def measurement_variances(self) -> tuple[float, float]:
        """q²/12 [rad²] of the arm and the pendulum encoder."""
        q1 = 2.0 * math.pi / self.counts_per_rev[0]
        q2 = 2.0 * math.pi / self.counts_per_rev[1]
        return q1 * q1 / 12.0, q2 * q2 / 12.0


def check_estimator(estimator: str) -> str:
    """``estimator`` if it is one of ``ESTIMATORS``; raises ``InvalidOptionError`` otherwise."""
    if estimator not in ESTIMATORS:
        raise InvalidOptionError(f"estimator: expected one of {ESTIMATORS}, found {estimator!r}")
    return estimator


# ---------------------------------------------------------------------------- design
def _design_kernels(stamp: str):  # type: ignore[no-untyped-def]
    """The design kernel, which compiles in ``agents.lqr`` (``stamp``: ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True)
    def _kalman_kernel(
        a: NDArray[np.float64], b: NDArray[np.float64], dt: float, input_noise: float,
        accel_noise: float, v1: float, v2: float, od: NDArray[np.float64], p_out: NDArray[np.float64],
        poles_out: NDArray[np.complex128],
    ) -> tuple[int, float]:
        """Steady-state Kalman design on the ZOH model of (A (4, 4), B (4, 1)) at ``dt`` [s].

        Writes the design array ``od`` (module docstring), the prior covariance P (4, 4) [rad²,
        rad²/s, ...] and the poles of the estimation error x̂_k+1|k − x_k+1, eig(Ad − Ad M C).
        Returns (status, relative Riccati residual): status 0 = success, 1 = not detectable /
        eigenvalue on the unit circle, 2 = ill-conditioned eigenvectors, 4 = residual too large,
        5 = error dynamics not stable, 6 = non-finite result, 7 = the eigenvalue routine failed
        (3, a complex P, is no longer produced: P is solved on a real basis).
        """
        stamp  # noqa: B018  (part of numba's cache key)
        n = a.shape[0]  # 4; from the array: a literal 4 would compile _eye once more
        # ZOH of [B, e2, e4]: the input and the two acceleration disturbances in one exponential
        bw = np.zeros((n, 3))
        for i in range(n):
            bw[i, 0] = b[i, 0]
        bw[1, 1] = 1.0
        bw[3, 2] = 1.0
        ad = np.empty((n, n))
        bwd = np.empty((n, 3))
        zoh_kernel(a, bw, dt, ad, bwd)
        # scaled noise: V / v1 and W / v1 (the gain is invariant, P scales by v1)
        w = np.zeros((n, n))
        su = input_noise * input_noise / v1
        sa = accel_noise * accel_noise / v1
        for i in range(n):
            for j in range(n):
                w[i, j] = su * bwd[i, 0] * bwd[j, 0] + sa * (bwd[i, 1] * bwd[j, 1] + bwd[i, 2] * bwd[j, 2])
        vs0 = 1.0
        vs1 = v2 / v1
        # dual problem: A → Adᵀ, B → Cᵀ, Q → W, R → V; G = Cᵀ V⁻¹ C
        g = np.zeros((n, n))
        g[0, 0] = 1.0 / vs0
        g[2, 2] = 1.0 / vs1
        adt = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                adt[j, i] = ad[i, j]
        p = np.empty((n, n))
        status, _ = _dare_eigen(adt, g, w, p)
        if status != 0:
            return status, math.inf
        # innovation covariance S = C P Cᵀ + V (2 × 2) and M = P Cᵀ S⁻¹
        s00 = p[0, 0] + vs0
        s01 = p[0, 2]
        s11 = p[2, 2] + vs1
        det = s00 * s11 - s01 * s01
        if not det > 0.0:
            return 6, math.inf
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        m = np.empty((n, 2))
        for i in range(n):
            m[i, 0] = p[i, 0] * i00 + p[i, 2] * i01
            m[i, 1] = p[i, 0] * i01 + p[i, 2] * i11
        # residual of P = Ad P Adᵀ − Ad P Cᵀ S⁻¹ C P Adᵀ + W  (Ad P Cᵀ S⁻¹ C P Adᵀ = Ad M C P Adᵀ)
        apa = _mm(_mm(ad, p), adt)
        mcp = np.zeros((n, n))
        for i in range(n):
            for j in range(n):
                mcp[i, j] = m[i, 0] * p[0, j] + m[i, 1] * p[2, j]
        corr = _mm(_mm(ad, mcp), adt)
        num = 0.0
        den = 0.0
        for i in range(n):
            for j in range(n):
                num += abs(apa[i, j] - corr[i, j] + w[i, j] - p[i, j])
                den += abs(apa[i, j]) + abs(corr[i, j]) + abs(w[i, j]) + abs(p[i, j])
        rel = num / max(den, 1e-300)
        if not rel <= 1e-8:
            return 4, rel
        # error dynamics of the prediction: Ad (I − M C)
        imc = _eye(n)
        for i in range(n):
            imc[i, 0] -= m[i, 0]
            imc[i, 2] -= m[i, 1]
        wr = np.empty(n)
        wi = np.empty(n)
        status = _eig(_mm(ad, imc), wr, wi, np.empty((n, n)))
        if status != 0:
            return status, rel
        for i in range(n):
            poles_out[i] = complex(wr[i], wi[i])
            if not math.hypot(wr[i], wi[i]) < 1.0:
                return 5, rel
        for i in range(n):
            for j in range(n):
                od[OD_AD + 4 * i + j] = ad[i, j]
                p_out[i, j] = p[i, j] * v1
            od[OD_BD + i] = bwd[i, 0]
            od[OD_M + 2 * i] = m[i, 0]
            od[OD_M + 2 * i + 1] = m[i, 1]
        return 0, rel

    return _kalman_kernel


_kalman_kernel = _design_kernels(source_stamp(lqr))


_STATUS = {
    1: (NotStabilizableError, "filter Riccati: expected (Ad, C) detectable and no eigenvalue on the unit circle"),
    2: (IllConditionedError, "filter Riccati: expected well-conditioned stable eigenvectors"),
    4: (IllConditionedError, "filter Riccati: expected a relative residual <= 1e-08"),
    5: (NotStabilizableError, "estimation error Ad(I − MC): expected all |eigenvalues| < 1"),
    6: (IllConditionedError, "filter Riccati: expected a finite P and a regular innovation covariance"),
    7: (IllConditionedError, "filter Riccati: LAPACK's dgeev did not converge"),
}


def raise_for_kalman_status(status: int) -> None:
    """Raise the exception that a ``_kalman_kernel`` status stands for (0: nothing)."""
    if status in _STATUS:
        cls, msg = _STATUS[status]
        raise cls(f"{msg} (kernel status {status})")


@dataclass(frozen=True)
class ObserverDesign:
    """A Kalman observer design: Ad (4, 4), Bd (4, 1), M (4, 2), P (4, 4), error poles (4,)
    and the packed design array ``od`` (module docstring)."""

    ad: NDArray[np.float64]
    bd: NDArray[np.float64]
    gain: NDArray[np.float64]
    covariance: NDArray[np.float64]
    poles: NDArray[np.complex128]
    od: NDArray[np.float64]


def design_observer(
    sig: ArrayLike, l1: float, g: float, dt: float, config: ObserverConfig | None = None
) -> ObserverDesign:
    """Steady-state Kalman observer for the model A(σ), B(σ) of (9) sampled at ``dt`` [s].

    Raises ``agents.lqr.NotStabilizableError`` / ``IllConditionedError`` if the design fails
    (never a silently wrong gain) and ``InvalidOptionError`` for a bad ``dt``.
    """
    cfg = config if config is not None else ObserverConfig()
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
        raise InvalidOptionError(f"dt: expected a positive number of seconds, found {dt!r}")
    a, b = linear_matrices(sig, l1, g)
    od = np.zeros(N_OD)
    p = np.zeros((4, 4))
    poles = np.zeros(4, dtype=np.complex128)
    v1, v2 = cfg.measurement_variances()
    status, _ = _kalman_kernel(a, b, float(dt), float(cfg.input_noise), float(cfg.accel_noise), v1, v2, od, p, poles)
    raise_for_kalman_status(status)
    return ObserverDesign(
        ad=od[OD_AD:OD_BD].reshape(4, 4).copy(), bd=od[OD_BD:OD_M].reshape(4, 1).copy(),
        gain=od[OD_M:N_OD].reshape(4, 2).copy(), covariance=p, poles=poles, od=od,
    )


# ---------------------------------------------------------------------------- per sample
@numba.njit(cache=True, nogil=True)
def observer_correct(
    od: NDArray[np.float64], ox: NDArray[np.float64], y1: float, y2: float, held: bool,
    xf: NDArray[np.float64],
) -> None:
    """Measurement update: x̂ (4,) into ``xf`` from y = (θ1, θ2) [rad]; ``held``: no update."""
    if held:
        for i in range(4):
            xf[i] = ox[i]
        return
    e1 = y1 - ox[0]
    e2 = (y2 - ox[2] + math.pi) % (2.0 * math.pi) - math.pi
    for i in range(4):
        xf[i] = ox[i] + od[OD_M + 2 * i] * e1 + od[OD_M + 2 * i + 1] * e2


@numba.njit(cache=True, nogil=True)
def observer_predict(od: NDArray[np.float64], ox: NDArray[np.float64], xf: NDArray[np.float64], u: float) -> None:
    """Time update x̂_k+1|k = Ad x̂_k + Bd u_k into ``ox`` (u [A]: the applied, saturated
    command); nothing while the observer is inactive (``ox[OX_ACTIVE] == 0``)."""
    if ox[OX_ACTIVE] == 0.0:
        return
    for i in range(4):
        s = od[OD_BD + i] * u
        for j in range(4):
            s += od[OD_AD + 4 * i + j] * xf[j]
        ox[i] = s


def _entry_points(stamp: str):  # type: ignore[no-untyped-def]
    """The kernels that compile in ``agents.state_estimator`` (``stamp``: ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True)
    def switched_step(
        fb: NDArray[np.float64], es: NDArray[np.float64], io: NDArray[np.float64],
        od: NDArray[np.float64], ox: NDArray[np.float64], th1: float, th2: float, ref2: float,
        held: bool, switch: float, xhat: NDArray[np.float64],
    ) -> None:
        """x̂ (4,) of this sample: G1 filters always, the observer's correction near upright.

        ``ox[OX_ACTIVE]`` says which one ``xhat`` holds; ``observer_predict`` must follow
        once the command is known (it does nothing while the observer is inactive).
        """
        stamp  # noqa: B018  (part of numba's cache key)
        estimator_step(fb, es, io, th1, th2, ref2, xhat)
        dev = es[E_DEV2]
        dev = (dev + math.pi) % (2.0 * math.pi) - math.pi
        if ref2 == 0.0 and abs(dev) < switch:
            if ox[OX_ACTIVE] == 0.0:
                # bumpless entry: start from the filters' estimate of this sample
                for i in range(4):
                    ox[i] = xhat[i]
                ox[OX_ACTIVE] = 1.0
                ox[OX_INIT] = 1.0
                return
            observer_correct(od, ox, th1, dev, held, xhat)
        else:
            ox[OX_ACTIVE] = 0.0

    return switched_step


switched_step = _entry_points(source_stamp(state_estimator, filters))
