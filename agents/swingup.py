"""Energy swing-up with its catch test: the ``swing_up`` stage (Åström and Furuta, 2000).

The pendulum energy in current units, θ2 = 0 upright (NOTES.md, "Swinging up"):

    E2 = ½·σ2(d)·θ̇2² + σ3(d)·g·(cos θ2 − 1)      [J/(N·m/A) = A·rad: energy divided by kτ]

is 0 at rest upright and −2σ3g at rest hanging. From the pendulum row of (1)–(3),

    dE2/dt = σ3·R·cos θ2·θ̇2·θ̈1 + σ2·sin θ2·cos θ2·θ̇1²·θ̇2 − σ5·θ̇2²,   R = l1/2,

so the arm acceleration θ̈1 is the pumping input. The law, per sample, on the estimate
x̂ = [θ1, θ̇1, θ2, θ̇2] (``agents.state_estimator``: encoder angles, G1-filtered velocities) and
σ at the *measured* extension d from the caller's model (``model_coefficients``):

    E_gap  = 2·σ3·g                                   energy from hanging to upright
    a_max  = pump_swing · 32/T0²,   T0 = 2π/ω0,  ω0² = σ3·g/σ2
    p      = sat(θ̇2·cos θ2 / pump_rate), raised to ±pump_min where smaller (sign +1 at 0)
    a_pump = a_max · sat(energy_gain·(E0 − E2)/E_gap) · p,   E0 = energy_target·E_gap
    a_pump → a_pump·clip((arm_hard − |θ1p|)/(arm_hard − arm_soft), 0, 1)  where a_pump·θ1p > 0,
             θ1p = θ1 + arm_lookahead·θ̇1 (the arm guard)
    a_arm  = −arm_kp·θ1 − arm_kd·θ̇1
    θ̈1_ref = a_pump + a_arm

p is Åström–Furuta's sign law for a swinging pendulum and their proportional law k·θ̇2·cos θ2
near rest, where a sign law would push the arm one way for a whole half-period from rest and
run it off (measured: 1.9 rad in the first swing at d = 0). ``pump_min`` with sign(0) = +1 is
the kick a pendulum at rest hanging (θ̇2 = 0 between encoder counts) needs; the reaction then
drives θ̇2 to the sign that keeps the pumping going. a_max is the acceleration whose square
wave at the pendulum's period moves the arm by ±pump_swing [rad] (a triangle-wave velocity:
amplitude a·T0²/32), so the arm's excursion does not grow with the extension, which lengthens
T0 (1.25 s at d = 0, 1.88 s at 0.6 m). The arm guard fades out pumping that would carry the
arm outward beyond arm_soft; the PD term centres the arm: its natural frequency √arm_kp
(default 1.5 rad/s) is below the pendulum's ω0 (3.3–5 rad/s), so it removes the drift of the
pumping without cancelling it. E0 slightly above 0 (default 0.06·E_gap) brings the pendulum
over the top with a little speed despite the losses the PD and the pendulum's friction cause
and despite a model error: where the true σ3/σ2 exceeds the model's by 1–3 %, E0 = 0.02·E_gap
left the pendulum turning back at |θ2| = 0.26–0.36 rad, outside the catch window (3 of 10
plants of the benchmark family); the catch happens on the way over.

The acceleration reference becomes a current through the model's inverse dynamics (both rows
of (1)–(3), the pendulum's reaction included, at constant extension):

    i = (m11 − m12²/m22)·θ̈1_ref + m12·f2/m22 + 2σ2·S·C·θ̇1θ̇2 + σ3·R·S·θ̇2² + σ4·θ̇1 + σ6·s_c
    m11 = σ1 + σ2·S², m12 = −σ3·R·C, m22 = σ2, f2 = σ2·S·C·θ̇1² + σ3·g·S − σ5·θ̇2

(S = sin θ2, C = cos θ2; s_c = w + (1 − |w|)·sgn(θ̈1_ref), w = sat(θ̇1/v_c), v_c =
``coulomb_velocity``: a smooth sign of θ̇1, since θ̇1 from quantized encoders is noisy near 0,
that near rest takes the sign of the acceleration asked for, so that a command from rest
overcomes the friction it meets). A σ1-only conversion would be wrong by the pendulum's reaction
σ3·R·C·θ̈2, which is as large as σ1·θ̈1 while pumping. The current saturates at
±min(current_limit, i_max).

Catch region (tested every sample, inside the kernel): |θ2| ≤ ``catch_theta2`` and
|E2| ≤ ``catch_energy``·E_gap, with x̂'s θ2 wrapped to [-π, π). When x̂ is inside, the kernel
raises ``EV_IN_CATCH_REGION``; the supervisor (``agents.swingup_agent``) decides what follows.
The stage keeps no phase and never switches.

The compiled entry point ``swingup_step`` carries a source stamp of the modules it compiles in
(``rip_env.jitcache``).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents import filters, state_estimator, validate
from agents.state_estimator import StateEstimator, estimator_step
from rip_env import params as params_module
from rip_env.errors import InvalidOptionError, InvalidParameterError
from rip_env.jitcache import in_memory, source_stamp
from rip_env.params import (
    K_G, K_L1, K_S1, K_S4, K_S5, K_S6, K_S20, K_S21, K_S22, K_S30, K_S31, K_STROKE, N_COEFFS,
    PlantParams, kernel_coefficients,
)

# Events a stage raises (the ``st[S_EVENT]`` slot of the stage's state); 0 is none.
EV_NONE, EV_IN_CATCH_REGION, EV_MISSED = 0, 1, 2
EVENT_NAMES: dict[int, str] = {EV_IN_CATCH_REGION: "in_catch_region", EV_MISSED: "missed"}
"""Name of each event code."""

# Layout of the stage's configuration vector: the model (N_COEFFS, rip_env.params layout)
# followed by the law's constants.
(C_PUMP_SWING, C_PUMP_RATE, C_PUMP_MIN, C_ENERGY_GAIN, C_ENERGY_TARGET, C_ARM_KP, C_ARM_KD,
 C_ARM_SOFT, C_ARM_HARD, C_ARM_LOOKAHEAD, C_CURRENT_LIMIT, C_COULOMB_V, C_CATCH_THETA2,
 C_CATCH_ENERGY) = range(N_COEFFS, N_COEFFS + 14)
N_CFG = N_COEFFS + 14
# Layout of the stage's state vector: [event, E2 (last sample), E_gap, θ̈1_ref].
S_EVENT, S_ENERGY, S_GAP, S_ACCEL = range(4)
N_STATE = 4


@dataclass(frozen=True)
class SwingUpConfig:
    """Constants of the energy swing-up and of its catch region (module docstring)."""

    pump_swing: float = 0.8
    """Arm excursion [rad] of the square-wave pumping at the pendulum's period (sets a_max)."""
    pump_rate: float = 0.5
    """ω_p [rad/s]: the pumping direction is sat(θ̇2·cos θ2 / ω_p), Åström–Furuta's
    proportional form below ω_p and their sign form above."""
    pump_min: float = 0.1
    """Smallest |direction| of the pumping, with sgn(0) = +1: the kick from rest."""
    energy_gain: float = 20.0
    """Dimensionless k of sat(k·(E0 − E2)/E_gap): full pumping until within 1/k of the target."""
    energy_target: float = 0.06
    """E0 / E_gap: the energy aimed at, 0 = the upright at rest (> 0 overshoots)."""
    arm_kp: float = 2.25
    """Arm centring stiffness [1/s²] (natural frequency √arm_kp rad/s)."""
    arm_kd: float = 3.0
    """Arm centring damping [1/s]."""
    arm_soft: float = 0.8
    """|θ1 + arm_lookahead·θ̇1| [rad] from which outward pumping is reduced."""
    arm_hard: float = 1.6
    """|θ1 + arm_lookahead·θ̇1| [rad] at which outward pumping is off (only the PD acts)."""
    arm_lookahead: float = 0.25
    """Prediction horizon [s] of the arm guard."""
    current_limit: float = 10.0
    """Largest swing-up current [A] (further limited to the plant's i_max)."""
    coulomb_velocity: float = 0.05
    """v_c [rad/s] of the smooth sign in the Coulomb compensation."""
    catch_theta2: float = 0.25
    """Catch window |θ2| ≤ catch_theta2 [rad] from upright."""
    catch_energy: float = 0.15
    """Catch window |E2| ≤ catch_energy·E_gap (E_gap = 2σ3g at the measured extension)."""

    def __post_init__(self) -> None:
        validate.real("SwingUpConfig.pump_swing", self.pump_swing, lo=0.0, lo_open=True, hi=math.pi)
        validate.real("SwingUpConfig.pump_rate", self.pump_rate, lo=0.0, lo_open=True)
        validate.real("SwingUpConfig.pump_min", self.pump_min, lo=0.0, lo_open=True, hi=1.0)
        validate.real("SwingUpConfig.energy_gain", self.energy_gain, lo=0.0, lo_open=True)
        validate.real("SwingUpConfig.energy_target", self.energy_target, lo=-0.5, lo_open=False, hi=0.5)
        validate.real("SwingUpConfig.arm_kp", self.arm_kp, lo=0.0, lo_open=False)
        validate.real("SwingUpConfig.arm_kd", self.arm_kd, lo=0.0, lo_open=False)
        validate.real("SwingUpConfig.arm_soft", self.arm_soft, lo=0.0, lo_open=False)
        validate.real("SwingUpConfig.arm_hard", self.arm_hard, lo=0.0, lo_open=True)
        if not self.arm_soft < self.arm_hard:
            raise InvalidOptionError(
                f"SwingUpConfig: expected arm_soft < arm_hard, found {self.arm_soft!r} >= {self.arm_hard!r}"
            )
        validate.real("SwingUpConfig.arm_lookahead", self.arm_lookahead, lo=0.0, lo_open=False)
        validate.real("SwingUpConfig.current_limit", self.current_limit, lo=0.0, lo_open=True)
        validate.real("SwingUpConfig.coulomb_velocity", self.coulomb_velocity, lo=0.0, lo_open=True)
        validate.real("SwingUpConfig.catch_theta2", self.catch_theta2, lo=0.0, lo_open=True, hi=math.pi / 2)
        validate.real("SwingUpConfig.catch_energy", self.catch_energy, lo=0.0, lo_open=True, hi=1.0)

    def vector(self, model: NDArray[np.float64], i_max: float) -> NDArray[np.float64]:
        """The kernel's configuration vector (``N_CFG``): ``model`` (``N_COEFFS``) then the
        constants, the current limit taken as min(current_limit, i_max [A])."""
        cfg = np.empty(N_CFG)
        cfg[:N_COEFFS] = model
        cfg[C_PUMP_SWING] = self.pump_swing
        cfg[C_PUMP_RATE] = self.pump_rate
        cfg[C_PUMP_MIN] = self.pump_min
        cfg[C_ENERGY_GAIN] = self.energy_gain
        cfg[C_ENERGY_TARGET] = self.energy_target
        cfg[C_ARM_KP] = self.arm_kp
        cfg[C_ARM_KD] = self.arm_kd
        cfg[C_ARM_SOFT] = self.arm_soft
        cfg[C_ARM_HARD] = self.arm_hard
        cfg[C_ARM_LOOKAHEAD] = self.arm_lookahead
        cfg[C_CURRENT_LIMIT] = min(self.current_limit, float(i_max))
        cfg[C_COULOMB_V] = self.coulomb_velocity
        cfg[C_CATCH_THETA2] = self.catch_theta2
        cfg[C_CATCH_ENERGY] = self.catch_energy
        return cfg


def config_fields() -> tuple[str, ...]:
    """Names of the ``SwingUpConfig`` fields (for option parsing)."""
    return tuple(f.name for f in fields(SwingUpConfig))


def model_coefficients(
    params: PlantParams, sigma_at: ArrayLike | None = None, extension: float = 0.0
) -> NDArray[np.float64]:
    """The controller's model in the layout of ``rip_env.params.kernel_coefficients``.

    Without ``sigma_at``: the nominal coefficients of ``params``. With an identified
    σ̂ = [σ1, σ2, σ3, σ4, σ5, σ6] (6,) at extension d0 = ``extension`` [m]: the nominal
    d-dependence (c21, c22, c31: the extension's mass and CoM, which σ̂ at one length cannot
    give) shifted so that σ2(d0) = σ̂2 and σ3(d0) = σ̂3, with σ1 and σ4–σ6 set to σ̂.

    Raises
    ------
    InvalidParameterError
        For σ̂ that is not 6 finite numbers, σ̂1–σ̂3 ≤ 0, σ̂4–σ̂6 < 0, d0 outside [0, stroke],
        or a shifted model whose σ2, σ3 or mass-matrix determinant σ1σ2 − (σ3·l1/2)² is not
        positive somewhere on [0, stroke].
    """
    c = kernel_coefficients(params)
    if sigma_at is None:
        return c
    s = np.asarray(sigma_at, dtype=np.float64)
    if s.shape != (6,) or not np.all(np.isfinite(s)):
        raise InvalidParameterError(f"sigma_at: expected 6 finite σ values, found {sigma_at!r}")
    if isinstance(extension, bool) or not isinstance(extension, numbers.Real) or not (
        0.0 <= extension <= params.stroke
    ):
        raise InvalidParameterError(
            f"extension: expected a number in [0, {params.stroke}] m, found {extension!r}"
        )
    if np.any(s[:3] <= 0.0) or np.any(s[3:] < 0.0):
        raise InvalidParameterError(
            f"sigma_at: expected σ1, σ2, σ3 > 0 and σ4, σ5, σ6 >= 0, found {s.tolist()}"
        )
    d0 = float(extension)
    c[K_S1] = s[0]
    c[K_S20] = s[1] - (c[K_S21] + c[K_S22] * d0) * d0
    c[K_S30] = s[2] - c[K_S31] * d0
    c[K_S4], c[K_S5], c[K_S6] = s[3], s[4], s[5]
    rr = 0.5 * params.arm_length
    for d in np.linspace(0.0, params.stroke, 7):
        s2 = c[K_S20] + (c[K_S21] + c[K_S22] * d) * d
        s3 = c[K_S30] + c[K_S31] * d
        if not (s2 > 0.0 and s3 > 0.0 and c[K_S1] * s2 - (s3 * rr) ** 2 > 0.0):
            raise InvalidParameterError(
                f"sigma_at {s.tolist()} at d0 = {d0} m: expected σ2(d), σ3(d) and "
                f"σ1σ2 − (σ3·l1/2)² > 0 on [0, {params.stroke}] m with the nominal "
                f"d-dependence, found σ2 = {s2:.4g}, σ3 = {s3:.4g} at d = {d:.3g} m"
            )
    return c


def pendulum_energy(model: NDArray[np.float64], theta2: float, rate2: float, d: float) -> float:
    """E2 = ½σ2(d)θ̇2² + σ3(d)·g·(cos θ2 − 1) [current units] for the model coefficients
    ``model`` (``N_COEFFS``), θ2 [rad] (0 upright), θ̇2 [rad/s], extension d [m]."""
    s2 = model[K_S20] + (model[K_S21] + model[K_S22] * d) * d
    s3 = model[K_S30] + model[K_S31] * d
    return 0.5 * s2 * rate2 * rate2 + s3 * model[K_G] * (math.cos(theta2) - 1.0)


_inline = numba.njit(nogil=True, error_model="numpy", inline="always")


@_inline
def _sat(x: float) -> float:
    return min(max(x, -1.0), 1.0)


@_inline
def swingup_law(
    cfg: NDArray[np.float64], st: NDArray[np.float64], xhat: NDArray[np.float64], d_meas: float
) -> float:
    """The swing-up command [A] for the estimate ``xhat`` and the measured extension d [m]
    (module docstring); writes the event, E2, E_gap and θ̈1_ref into ``st``."""
    th1, w1, th2, w2 = xhat[0], xhat[1], xhat[2], xhat[3]
    stroke = cfg[K_STROKE]
    d = min(max(d_meas, 0.0), stroke) if d_meas == d_meas else 0.0
    s1 = cfg[K_S1]
    s2 = cfg[K_S20] + (cfg[K_S21] + cfg[K_S22] * d) * d
    s3 = cfg[K_S30] + cfg[K_S31] * d
    s4, s5, s6 = cfg[K_S4], cfg[K_S5], cfg[K_S6]
    g = cfg[K_G]
    rr = 0.5 * cfg[K_L1]
    s, c = math.sin(th2), math.cos(th2)
    energy = 0.5 * s2 * w2 * w2 + s3 * g * (c - 1.0)
    gap = 2.0 * s3 * g
    # Pumping: a square wave of amplitude a_max at the pendulum's period moves the arm by
    # ±pump_swing (triangle-wave velocity).
    omega2 = s3 * g / s2
    a_max = cfg[C_PUMP_SWING] * 32.0 * omega2 / (4.0 * math.pi * math.pi)
    drive = cfg[C_ENERGY_GAIN] * (cfg[C_ENERGY_TARGET] * gap - energy) / gap
    p = _sat(w2 * c / cfg[C_PUMP_RATE])
    if abs(p) < cfg[C_PUMP_MIN]:
        p = cfg[C_PUMP_MIN] if p >= 0.0 else -cfg[C_PUMP_MIN]
    pump = a_max * _sat(drive) * p
    # Arm guard: pumping that drives the arm outward fades out between arm_soft and arm_hard
    # of the arm angle predicted arm_lookahead ahead.
    th1p = th1 + cfg[C_ARM_LOOKAHEAD] * w1
    if pump * th1p > 0.0:
        soft, hard = cfg[C_ARM_SOFT], cfg[C_ARM_HARD]
        pump *= min(max((hard - abs(th1p)) / (hard - soft), 0.0), 1.0)
    accel = pump - cfg[C_ARM_KP] * th1 - cfg[C_ARM_KD] * w1
    # Coulomb compensation: a smooth sign of θ̇1, and near rest the sign of the acceleration
    # asked for (so that a command from rest overcomes the friction it will meet).
    ws = _sat(w1 / cfg[C_COULOMB_V])
    coulomb = ws + (1.0 - abs(ws)) * (1.0 if accel > 0.0 else (-1.0 if accel < 0.0 else 0.0))
    # Inverse dynamics of both rows at constant extension.
    m11 = s1 + s2 * s * s
    m12 = -s3 * rr * c
    f2 = s2 * s * c * w1 * w1 + s3 * g * s - s5 * w2
    i = (
        (m11 - m12 * m12 / s2) * accel
        + m12 * f2 / s2
        + 2.0 * s2 * s * c * w1 * w2
        + s3 * rr * s * w2 * w2
        + s4 * w1
        + s6 * coulomb
    )
    lim = cfg[C_CURRENT_LIMIT]
    inside = (abs(th2) <= cfg[C_CATCH_THETA2]) & (abs(energy) <= cfg[C_CATCH_ENERGY] * gap)
    st[S_EVENT] = EV_IN_CATCH_REGION if inside else EV_NONE
    st[S_ENERGY] = energy
    st[S_GAP] = gap
    st[S_ACCEL] = accel
    return min(max(i, -lim), lim)


def _entry_points(stamp: str) -> Any:
    """Build the cached kernel called from Python (``stamp``: see ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def swingup_step(
        cfg: NDArray[np.float64], st: NDArray[np.float64], fb: NDArray[np.float64],
        es: NDArray[np.float64], io: NDArray[np.float64], xhat: NDArray[np.float64],
        th1: float, th2: float, d: float,
    ) -> float:
        """One sample of the swing-up stage: estimator update (θ1, θ2 [rad] measured, the
        estimator's arrays ``fb``, ``es``, ``io``, ``xhat``: ``agents.state_estimator``), then
        ``swingup_law`` at the measured extension d [m]. Returns the command [A]; the event is
        in ``st[S_EVENT]``."""
        stamp  # noqa: B018  (part of numba's cache key)
        estimator_step(fb, es, io, th1, th2, 0.0, xhat)
        return swingup_law(cfg, st, xhat, d)

    return swingup_step


swingup_step = _entry_points(source_stamp(filters, state_estimator, params_module))


class SwingUpStage:
    """The swing-up stage: one compiled call per sample, an event, no phase of its own.

    Parameters
    ----------
    model
        The controller's model, ``model_coefficients`` layout (``N_COEFFS``,): σ1, σ2(d),
        σ3(d), σ4–σ6, l1, g, ... (the stroke clips the measured extension).
    i_max
        The plant's current limit [A].
    config
        ``SwingUpConfig`` (default: its defaults).

    ``step(estimator, th1, th2, d)`` updates the shared ``StateEstimator`` (upright reference)
    and returns the command [A]; ``event`` is then ``EV_IN_CATCH_REGION`` or ``EV_NONE``,
    ``energy`` and ``energy_gap`` the last E2 and 2σ3g [current units].
    """

    events = (EV_IN_CATCH_REGION,)
    """The events this stage can raise."""

    def __init__(self, model: ArrayLike, i_max: float, config: SwingUpConfig | None = None) -> None:
        m = np.asarray(model, dtype=np.float64)
        if m.shape != (N_COEFFS,) or not np.all(np.isfinite(m)):
            raise InvalidOptionError(
                f"model: expected {N_COEFFS} finite coefficients (rip_env.params.kernel_coefficients "
                f"layout), found shape {m.shape}"
            )
        if config is None:
            config = SwingUpConfig()
        if not isinstance(config, SwingUpConfig):
            raise InvalidOptionError(f"config: expected a SwingUpConfig, found {config!r}")
        validate.positive("i_max", i_max, "A")
        self.config = config
        self.model = m.copy()
        self.cfg = config.vector(self.model, i_max)
        self.st = np.zeros(N_STATE)
        if not in_memory(swingup_step):
            # compile (or load) the kernel now, on a scratch estimator, rather than at the first
            # swing-up sample of a running loop (tests/test_no_midrun_compile.py); only once: a
            # scratch estimator's filter design costs milliseconds
            self.step(StateEstimator(), 0.0, math.pi, 0.0)
            self.st[:] = 0.0

    def reset(self) -> None:
        """Forget the last sample's event and energy."""
        self.st[:] = 0.0

    def step(self, est: StateEstimator, th1: float, th2: float, d: float) -> float:
        """One sample (see the class docstring)."""
        return swingup_step(self.cfg, self.st, est.fb, est.es, est.io, est.xhat, th1, th2, d)

    @property
    def event(self) -> int:
        return int(self.st[S_EVENT])

    @property
    def energy(self) -> float:
        return float(self.st[S_ENERGY])

    @property
    def energy_gap(self) -> float:
        return float(self.st[S_GAP])
