"""``SelfTuningLQR``: the paper's self-tuning optimal regulator (sections 4-7).

Per sample (one compiled kernel, ``st_step``):

1. state estimate x̂ = [θ1, θ̇1, θ2, θ̇2] from the measured angles (``agents.state_estimator``);
2. command u = sat(−F x̂ + u_e) with u_e the supervised excitation (20) during estimation
   windows (``agents.excitation``); in the hanging identification an arm PD replaces −F x̂;
3. regressor signals through the filters (12)-(13) with one τf for all (``agents.filters``):
   θ_a = G0θ, θ̇_a = G1θ, θ̈_a = G2θ for both joints, i_a = G0 of the current averaged over
   i(k−1), i(k) (the command is piecewise constant between samples, so the average is the
   current centred on the sample, NOTES.md), sgn_a = G0 sgn(θ̇1) with the last non-zero sign
   held when the encoder did not move; with ``regressor="products"`` (default) the small
   nonlinear remainders (e.g. (1 − cos θ2)·θ̈1) are filtered as products by G0(τf), their
   velocities and accelerations taken from fast G1/G2 filters (τs = 1 ms, the rest of the
   regressor delayed by their 3τs lag), instead of being
   products of τf-filtered signals (``build_regressor``);
4. regressor Φ of (5) (or (21) in the hanging position) and y = [i_a, 0];
5. RLS (16)-(19) (``agents.rls``) when estimating, and the eigenvalue gate (``agents.gate``).

Which current enters the regressor: the agent's own saturated command. It is known exactly and
is free of the current sensor's noise (0.02 A) and offset (0.01 A, which would bias σ6, a
0.1 A parameter, by 10 %); with the default plant the current follows the command within the
sample. Its limitation: a drive whose current loop lags the command (``current_time_constant``
> 0) makes the command differ from the torque-producing current; that shows up as model error.

Phases (``phase``):

- ``"balance"``: feedback with the current gain; the triggers are watched.
- ``"settle"``: a trigger fired on an extension change; wait until the measured extension has
  stayed within ``settle_band`` for ``settle_time``, or ``settle_max`` elapsed while it moves
  slower than ``excite_speed_max`` (a slow ramp is tracked window by window; during a fast one
  the excitation waits, and an open window pauses).
- ``"estimate"``: excitation on, RLS on (P reset to p0·I, λ to λ0, σ̂ kept as the prior), gate
  on. When the gate has converged (after at least ``min_estimate_time``), σ̂ is plausible and
  its LQR stabilizes A(σ̂), F is replaced and the excitation fades out → ``"balance"``. After
  ``max_estimate_time`` without that, the window closes with the old gain (logged in
  ``events``). Emergency rule: if |θ2| exceeds ``emergency_theta2`` (0.15 rad) at least
  ``emergency_min_time`` (0.5 s) into a window — the old gain failing under the excitation — the
  gain of the running estimate is installed at once (same checks), the window closes and a
  confirmation window under the new gain opens ``settle_time`` later.
- ``"identify"`` (task ``"hanging"``): the pendulum hangs; an arm PD keeps θ1 near 0 while the
  excitation runs; regressor (21). On convergence the first upright gain is designed from σ̂
  (section 6) → ``"hanging"``: the arm PD holds the pendulum down with the designed gain
  ready (this agent has no swing-up).

Triggers in ``"balance"``: the measured extension moved by more than ``extension_threshold``
since the last design; the extension came to rest after a design made while it moved; the normalized model prediction error (EWMA of ‖y − Φᵀσ̂‖² over EWMA of
‖y‖², time constant 1 s) exceeds ``error_threshold`` while the filtered current carries more
than ``error_min_power`` A²; optionally every ``retune_period`` s.

Plausibility of σ̂ for a redesign: σ1, σ2, σ3 > 0, det = σ1σ2 − σ3²l1²/4 > 0, each of σ1, σ2, σ3
within a factor ``plausible_ratio`` of the nominal, everything finite. Friction estimates that
came out negative are clipped to 0 for the design (a negative friction is not physical, and the
gain depends on them only weakly).

Non-finite observations: ``nan_policy="raise"`` (default) raises ``InvalidObservationError``;
``"hold"`` reuses the last finite sample for the feedback and skips the RLS update for it.
A batch of n observations gets n independent agents (``agents.base.PerEnvAgent``); ``phase``,
``sigma_hat`` and ``history`` describe env index 0.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents import excitation as _excitation
from agents import filters as _filters
from agents import gate as _gate
from agents import rls as _rls
from agents import state_estimator as _state_estimator
from agents.base import InvalidObservationError, PerEnvAgent, check_obs_mode
from agents.excitation import ExcitationConfig, multisine, supervised_amplitude
from agents.filters import df2t_step, df2t_steady, packed_bank
from agents.fixed_lqr import Q_PAPER, R_PAPER, design_gain
from agents.gate import EigenvalueGate, gate_update
from agents.lqr import _lqr_kernel
from agents.rls import RLS, rls_update
from agents.state_estimator import StateEstimator, estimator_step, wrap
from rip_env.errors import InvalidOptionError
from rip_env.jitcache import source_stamp
from rip_env.linear import linear_matrices
from rip_env.params import PlantParams, sigma

PHASES = ("balance", "settle", "estimate", "identify", "hanging")

# ---- layout of the scalar array ``sc`` of the kernel (configuration, then state)
(
    S_L1, S_G, S_IMAX, S_DT, S_EXC_AMP, S_EXC_TARGET, S_EXC_CUR, S_EXC_T, S_RAMP,
    S_TH1S, S_TH1H, S_TH2S, S_TH2H, S_ESTIMATE, S_HANGING, S_REF2, S_KP, S_KD, S_MU,
    S_LAMINF, S_TRACEMAX, S_GATE_EVERY, S_GATE_TOL, S_EWMA,
    S_INIT, S_TH1_PREV, S_SGN, S_U_PREV, S_ERR2, S_Y2, S_EXC, S_UFB, S_RLS_OK, S_HOLD,
    S_PRODUCTS, S_STEP, S_DELAY,
) = range(37)
N_SC = 37

# ---- channels of the regressor filter bank
C_TH1, C_DTH1, C_DDTH1, C_TH2, C_DTH2, C_DDTH2, C_I, C_SGN = range(8)
# fast derivative estimates (τs) used inside the product terms ("products" regressor)
C_F_DTH1, C_F_DDTH1, C_F_DTH2, C_F_DDTH2 = range(8, 12)
# G0(τf)-filtered product terms: P12, P13, P22, P23, sin θ2
C_P12, C_P13, C_P22, C_P23, C_PS, C_PSGN = range(12, 18)
N_LINEAR = 12
N_CH = 18
REG_KINDS = (0, 1, 2, 0, 1, 2, 0, 0, 1, 2, 1, 2, 0, 0, 0, 0, 0, 0)
REGRESSORS = ("paper", "products")


@numba.njit(cache=True, nogil=True)
def build_regressor(
    y: NDArray[np.float64], l1: float, g: float, hanging: bool, products: bool, phi: NDArray[np.float64]
) -> None:
    """Regressor Φ (6, 2) of (5), or of (21) if ``hanging``, from the filtered signals ``y``
    (channels ``C_*``).

    ``products=False`` (the paper's (11)): every nonlinear term is a product of filtered
    signals, e.g. cos(θ2_a)·θ̈1_a. ``products=True``: each entry is split into its linear part,
    filtered exactly (G2θ), and a small nonlinear remainder that is filtered *as a product*
    (G0[(1 − cos θ2)·θ̈1] with θ̈1 from the fast τs filter), so that G0 applied to the equation of
    motion holds term by term; this removes most of the τf-dependent bias of Table 3.
    """
    a1, a2 = y[C_DDTH1], y[C_DDTH2]
    sign = -1.0 if hanging else 1.0
    if products:
        phi[1, 0] = y[C_P12]
        phi[2, 0] = sign * l1 * (y[C_P13] - a2) / 2.0
        phi[1, 1] = a2 - y[C_P22]
        phi[2, 1] = sign * (-l1 * (a1 - y[C_P23]) / 2.0 - g * y[C_PS])
    else:
        w1 = y[C_DTH1]
        th2, w2 = y[C_TH2], y[C_DTH2]
        s = math.sin(th2)
        c = math.cos(th2)
        phi[1, 0] = s * s * a1 + 2.0 * s * c * w1 * w2
        phi[2, 0] = sign * l1 * (s * w2 * w2 - c * a2) / 2.0
        phi[1, 1] = a2 - s * c * w1 * w1
        phi[2, 1] = sign * (-l1 * c * a1 / 2.0 - g * s)
    phi[0, 0] = a1
    phi[3, 0] = y[C_DTH1]
    phi[4, 0] = 0.0
    phi[5, 0] = y[C_PSGN] if products else y[C_SGN]
    phi[0, 1] = 0.0
    phi[3, 1] = 0.0
    phi[4, 1] = y[C_DTH2]
    phi[5, 1] = 0.0


@numba.njit(cache=True, nogil=True)
def _product_inputs(x: NDArray[np.float64], y: NDArray[np.float64], dev2: float) -> None:
    """Inputs of the product channels at this sample, from the fast derivative outputs."""
    s = math.sin(dev2)
    c = math.cos(dev2)
    w1, b1 = y[C_F_DTH1], y[C_F_DDTH1]
    w2, b2 = y[C_F_DTH2], y[C_F_DDTH2]
    x[C_P12] = s * s * b1 + 2.0 * s * c * w1 * w2
    x[C_P13] = s * w2 * w2 + (1.0 - c) * b2
    x[C_P22] = s * c * w1 * w1
    x[C_P23] = (1.0 - c) * b1
    x[C_PS] = s
    # sgn θ̇1 from the fast velocity (same lag as the products); the last sign is kept at 0
    if w1 > 0.0:
        x[C_PSGN] = 1.0
    elif w1 < 0.0:
        x[C_PSGN] = -1.0


def _entry_points(stamp: str) -> Any:
    """``st_step``, keyed by ``stamp``: the sources of every module it compiles in
    (``rip_env.jitcache``; numba's cache would otherwise miss an edit of, e.g., ``agents/rls.py``)."""

    @numba.njit(cache=True, nogil=True)
    def st_step(
        sc: NDArray[np.float64], fb: NDArray[np.float64], io: NDArray[np.float64],
        efb: NDArray[np.float64], es: NDArray[np.float64], eio: NDArray[np.float64],
        xhat: NDArray[np.float64], gain: NDArray[np.float64],
        theta: NDArray[np.float64], p: NDArray[np.float64], free: NDArray[np.int64],
        phi: NDArray[np.float64], yv: NDArray[np.float64], rsc: NDArray[np.float64],
        work: NDArray[np.float64], err: NDArray[np.float64],
        gbuf: NDArray[np.float64], gst: NDArray[np.float64], gnow: NDArray[np.float64],
        dline: NDArray[np.float64], th1: float, th2: float,
    ) -> float:
        """One control sample of the self-tuning agent (module docstring); returns u [A].

        ``io`` (2, N_CH): filter inputs and outputs; ``dline`` (D + 1, 9): delay line of the
        linear channels and θ2 for the "products" regressor. Arrays are those of ``SelfTuningLQR``.
        """
        stamp  # part of numba's cache key: see rip_env.jitcache
        dt = sc[S_DT]
        hanging = sc[S_HANGING] > 0.0
        estimator_step(efb, es, eio, th1, th2, sc[S_REF2], xhat)
        dev2 = es[2]  # unwrapped deviation of θ2 from its reference
        # sign of θ̇1 from the backward difference, last non-zero value held
        if sc[S_INIT] == 0.0:
            sc[S_TH1_PREV] = th1
            sc[S_SGN] = 0.0
        d1 = th1 - sc[S_TH1_PREV]
        if d1 > 0.0:
            sc[S_SGN] = 1.0
        elif d1 < 0.0:
            sc[S_SGN] = -1.0
        sc[S_TH1_PREV] = th1
        # feedback
        if sc[S_ESTIMATE] > 0.0 and hanging:
            ufb = -(sc[S_KP] * xhat[0] + sc[S_KD] * xhat[1])
        elif hanging:
            ufb = -(sc[S_KP] * xhat[0] + sc[S_KD] * xhat[1])
        else:
            ufb = -(gain[0] * xhat[0] + gain[1] * xhat[1] + gain[2] * xhat[2] + gain[3] * xhat[3])
        sc[S_UFB] = ufb
        # supervised excitation
        amp = supervised_amplitude(
            sc[S_EXC_CUR], sc[S_EXC_TARGET], sc[S_EXC_AMP], xhat[0], wrap(dev2), dt, sc[S_RAMP],
            sc[S_TH1S], sc[S_TH1H], sc[S_TH2S], sc[S_TH2H],
        )
        sc[S_EXC_CUR] = amp
        exc = 0.0
        if amp > 0.0 or sc[S_EXC_TARGET] > 0.0:
            exc = amp * multisine(sc[S_EXC_T])
            sc[S_EXC_T] += dt
        sc[S_EXC] = exc
        i_max = sc[S_IMAX]
        u = min(max(ufb + exc, -i_max), i_max)
        # regressor filters
        x = io[0]
        yf = io[1]
        if sc[S_INIT] == 0.0:
            sc[S_INIT] = 1.0
            sc[S_U_PREV] = u
            for k in range(3):
                x[k] = th1
                x[3 + k] = dev2
            x[C_I] = u
            x[C_SGN] = 0.0
            x[C_F_DTH1] = th1
            x[C_F_DDTH1] = th1
            x[C_F_DTH2] = dev2
            x[C_F_DDTH2] = dev2
            for k in range(C_P12, N_CH):
                x[k] = 0.0
            x[C_PS] = math.sin(dev2)
            df2t_steady(fb, x, 0, N_CH)
        x[C_TH1] = th1
        x[C_DTH1] = th1
        x[C_DDTH1] = th1
        x[C_TH2] = dev2
        x[C_DTH2] = dev2
        x[C_DDTH2] = dev2
        x[C_I] = 0.5 * (sc[S_U_PREV] + u)
        x[C_SGN] = sc[S_SGN]
        sc[S_U_PREV] = u
        products = sc[S_PRODUCTS] > 0.0
        if products:
            x[C_F_DTH1] = th1
            x[C_F_DDTH1] = th1
            x[C_F_DTH2] = dev2
            x[C_F_DDTH2] = dev2
            df2t_step(fb, x, yf, 0, N_LINEAR)
            # the fast derivatives lag by D = 3τs/T samples: delay everything else by D so that
            # the products and the linear parts describe the same instant
            nd = dline.shape[0]
            step = int(sc[S_STEP])
            if step == 0:
                for r in range(nd):
                    for k in range(C_F_DTH1):
                        dline[r, k] = yf[k]
                    dline[r, C_F_DTH1] = dev2
            row = step % nd
            for k in range(C_F_DTH1):
                dline[row, k] = yf[k]
            dline[row, C_F_DTH1] = dev2
            old = (step + 1) % nd
            _product_inputs(x, yf, dline[old, C_F_DTH1])
            df2t_step(fb, x, yf, N_LINEAR, N_CH)
            for k in range(C_F_DTH1):
                yf[k] = dline[old, k]
            sc[S_STEP] = step + 1
        else:
            df2t_step(fb, x, yf, 0, C_F_DTH1)
        build_regressor(yf, sc[S_L1], sc[S_G], hanging, products, phi)
        yv[0] = yf[C_I]
        yv[1] = 0.0
        if sc[S_ESTIMATE] > 0.0 and sc[S_HOLD] == 0.0:
            status = rls_update(theta, p, free, phi, yv, rsc, sc[S_MU], sc[S_LAMINF], sc[S_TRACEMAX], work, err)
            sc[S_RLS_OK] = 1.0 if status == 0 else 0.0
            gate_update(theta, sc[S_L1], sc[S_G], int(sc[S_GATE_EVERY]), sc[S_GATE_TOL], gbuf, gst, gnow)
        else:
            # prediction error of the current model, for the re-tuning trigger
            for j in range(2):
                s = yv[j]
                for i in range(6):
                    s -= phi[i, j] * theta[i]
                err[j] = s
        alpha = sc[S_EWMA]
        sc[S_ERR2] += alpha * (err[0] * err[0] + err[1] * err[1] - sc[S_ERR2])
        sc[S_Y2] += alpha * (yv[0] * yv[0] - sc[S_Y2])
        return u


    return st_step


st_step = _entry_points(source_stamp(_excitation, _filters, _gate, _rls, _state_estimator))

class SelfTuningLQR(PerEnvAgent):
    """Self-tuning LQR with RLS identification and an eigenvalue gate (module docstring).

    Parameters
    ----------
    obs_mode, control_dt, params
        As every agent (``agents.registry``); ``params`` gives the nominal model (l1, g, i_max,
        σ at d = 0), never the true plant of an episode.
    task
        ``"balance"`` (start upright with the nominal gain) or ``"hanging"`` (start with the
        downward identification).
    sigma0
        Initial estimate and nominal model (6,); default ``sigma(params, 0)``. Fixed parameters
        stay at these values.
    fixed
        Indices of σ held fixed; default (0, 5): σ1 and σ6, as in section 7 (neither changes
        with the extension). () estimates all six.
    prior
        Initial RLS estimate of the free parameters (6,); default ``sigma0``. The fixed
        entries always hold ``sigma0``'s values.
    tau_f
        Regressor filter time constant τf [s] (Table 3: 0.01-0.03).
    tau_v
        Velocity filter time constant of the feedback state [s].
    regressor
        ``"products"`` (default): nonlinear regressor terms filtered as products (see
        ``build_regressor``); ``"paper"``: products of filtered signals, as (11) reads.
    tau_s
        Time constant [s] of the fast derivative filters inside the product terms; their lag
        3τs is compensated by delaying the rest of the regressor by round(3τs/T) samples.
    excitation, hanging_excitation
        ``ExcitationConfig`` for the upright estimation and the hanging identification.
    p0, lambda0, mu, trace_max
        RLS settings (``agents.rls.RLS``).
    gate_window, gate_every, gate_tol
        Eigenvalue gate settings [samples, samples, relative].
    min_estimate_time, max_estimate_time
        Bounds of an estimation window [s].
    extension_threshold, settle_band, settle_time, settle_max
        Extension trigger [m] and settling rule [m, s, s].
    nominal_extension
        Extension [m] at which ``sigma0`` (the nominal model) holds, default 0. An episode
        that starts elsewhere triggers a re-tuning at once.
    excite_speed_max
        No estimation window opens (after ``settle_max``) or stays open while the measured
        extension moves faster than this [m/s]; the window then pauses back to ``"settle"``.
    emergency_theta2, emergency_min_time
        Once per window, if |θ2| exceeds ``emergency_theta2`` [rad] at least
        ``emergency_min_time`` [s] after the window opened, the gain of the current σ̂ is
        installed at once (same checks as a redesign), the window closes and a confirmation
        window under the new gain opens ``settle_time`` later.
    error_threshold, error_min_power
        Prediction-error trigger (relative, A²); ``error_threshold=None`` disables it.
    retune_period
        Periodic re-tuning [s] or None.
    start_estimation
        Open an estimation window at the first sample (the paper's section 5 experiment).
    auto_redesign
        Redesign on gate convergence; False keeps estimating (for Table 3's fixed-length run).
    design
        ``"continuous"`` (default, the compiled Hamiltonian redesign) or ``"sampled"``.
    arm_pd
        (kp A/rad, kd A s/rad) of the arm loop in the hanging identification.
    plausible_ratio
        Accepted factor between σ̂1..3 and the nominal.
    nan_policy
        ``"raise"`` or ``"hold"`` (module docstring).
    history_every
        Record the history every this many samples.
    """

    def __init__(
        self,
        *,
        obs_mode: str = "sensors",
        control_dt: float = 1e-3,
        params: PlantParams | None = None,
        task: str = "balance",
        sigma0: ArrayLike | None = None,
        fixed: tuple[int, ...] = (0, 5),
        prior: ArrayLike | None = None,
        tau_f: float = 0.03,
        tau_v: float = 3e-3,
        regressor: str = "products",
        tau_s: float = 1e-3,
        excitation: ExcitationConfig | None = None,
        hanging_excitation: ExcitationConfig | None = None,
        p0: float = 1e2,
        lambda0: float = 0.98,
        mu: float = 2e-3,
        trace_max: float | None = None,
        gate_window: int = 1000,
        gate_every: int = 10,
        gate_tol: float = 0.02,
        min_estimate_time: float = 2.0,
        max_estimate_time: float = 20.0,
        extension_threshold: float = 0.03,
        nominal_extension: float = 0.0,
        excite_speed_max: float = 0.1,
        emergency_theta2: float = 0.15,
        emergency_min_time: float = 0.5,
        settle_band: float = 2e-3,
        settle_time: float = 0.3,
        settle_max: float = 1.0,
        error_threshold: float | None = None,
        error_min_power: float = 0.05,
        retune_period: float | None = None,
        start_estimation: bool = False,
        auto_redesign: bool = True,
        design: str = "continuous",
        arm_pd: tuple[float, float] = (10.0, 1.5),
        plausible_ratio: float = 10.0,
        nan_policy: str = "raise",
        history_every: int = 10,
    ) -> None:
        self.obs_dim = check_obs_mode(obs_mode)
        self.obs_mode = obs_mode
        self.params = params if params is not None else PlantParams()
        if task not in ("balance", "hanging"):
            raise InvalidOptionError(f"task: expected 'balance' or 'hanging', found {task!r}")
        if nan_policy not in ("raise", "hold"):
            raise InvalidOptionError(f"nan_policy: expected 'raise' or 'hold', found {nan_policy!r}")
        if design not in ("continuous", "sampled"):
            raise InvalidOptionError(f"design: expected 'continuous' or 'sampled', found {design!r}")
        if not (isinstance(history_every, int) and history_every >= 1):
            raise InvalidOptionError(f"history_every: expected an integer >= 1, found {history_every!r}")
        for name, v in (
            ("min_estimate_time", min_estimate_time), ("max_estimate_time", max_estimate_time),
            ("extension_threshold", extension_threshold), ("settle_time", settle_time),
            ("settle_max", settle_max), ("settle_band", settle_band), ("plausible_ratio", plausible_ratio),
        ):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InvalidOptionError(f"{name}: expected a positive number, found {v!r}")
        self.task = task
        self.control_dt = float(control_dt)
        self.dt = self.control_dt
        self.l1, self.g, self.i_max = self.params.arm_length, self.params.gravity, self.params.current_max
        self.sigma_nominal = (
            sigma(self.params, 0.0) if sigma0 is None else np.asarray(sigma0, dtype=np.float64).copy()
        )
        if self.sigma_nominal.shape != (6,) or not np.all(np.isfinite(self.sigma_nominal)):
            raise InvalidOptionError(f"sigma0: expected 6 finite numbers, found {sigma0!r}")
        fixed_set = sorted(set(int(i) for i in fixed))
        if any(i < 0 or i > 5 for i in fixed_set) or len(fixed_set) >= 6:
            raise InvalidOptionError(f"fixed: expected indices in [0, 5], not all of them, found {fixed!r}")
        self.fixed = tuple(fixed_set)
        free = [i for i in range(6) if i not in fixed_set]
        self.design = design
        self.tau_f = float(tau_f)
        if regressor not in REGRESSORS:
            raise InvalidOptionError(f"regressor: expected one of {REGRESSORS}, found {regressor!r}")
        if not (isinstance(tau_s, (int, float)) and math.isfinite(tau_s) and 0 < tau_s):
            raise InvalidOptionError(f"tau_s: expected a positive number of seconds, found {tau_s!r}")
        self.regressor = regressor
        self.tau_s = float(tau_s)
        self.excitation = excitation or ExcitationConfig()
        self.hanging_excitation = hanging_excitation or ExcitationConfig(
            amplitude=2.0, theta2_soft=0.8, theta2_hard=1.4, theta1_soft=1.0, theta1_hard=2.0
        )
        pr = self.sigma_nominal.copy() if prior is None else np.asarray(prior, dtype=np.float64).copy()
        if pr.shape != (6,) or not np.all(np.isfinite(pr)):
            raise InvalidOptionError(f"prior: expected 6 finite numbers, found {prior!r}")
        pr[list(fixed_set)] = self.sigma_nominal[list(fixed_set)]
        self.prior = pr
        self.rls = RLS(self.prior, free=free, p0=p0, lambda0=lambda0, mu=mu, trace_max=trace_max)
        self.gate = EigenvalueGate(self.l1, self.g, window=gate_window, every=gate_every, tol=gate_tol)
        self.estimator = StateEstimator(tau_v, self.control_dt, math.pi if task == "hanging" else 0.0)
        taus = tuple(self.tau_s if C_F_DTH1 <= k < N_LINEAR else self.tau_f for k in range(N_CH))
        self.fb = packed_bank(REG_KINDS, taus, self.control_dt)
        self.io = np.zeros((2, N_CH))
        self.delay = max(1, int(round(3.0 * self.tau_s / self.control_dt)))
        self.dline = np.zeros((self.delay + 1, C_F_DTH1 + 1))
        self.phi = np.zeros((6, 2))
        self.yv = np.zeros(2)
        self.sc = np.zeros(N_SC)
        self.min_estimate_time = float(min_estimate_time)
        self.max_estimate_time = float(max_estimate_time)
        self.extension_threshold = float(extension_threshold)
        if not (isinstance(nominal_extension, (int, float)) and 0.0 <= nominal_extension <= self.params.stroke):
            raise InvalidOptionError(
                f"nominal_extension: expected a value in [0, {self.params.stroke}] m, found {nominal_extension!r}"
            )
        self.nominal_extension = float(nominal_extension)
        if not (isinstance(excite_speed_max, (int, float)) and excite_speed_max > 0):
            raise InvalidOptionError(f"excite_speed_max: expected a positive speed [m/s], found {excite_speed_max!r}")
        self.excite_speed_max = float(excite_speed_max)
        self.emergency_theta2 = float(emergency_theta2)
        self.emergency_min_time = float(emergency_min_time)
        self.settle_band = float(settle_band)
        self.settle_time = float(settle_time)
        self.settle_max = float(settle_max)
        self.error_threshold = error_threshold
        self.error_min_power = float(error_min_power)
        self.retune_period = retune_period
        self.start_estimation = bool(start_estimation)
        self.auto_redesign = bool(auto_redesign)
        self.arm_pd = (float(arm_pd[0]), float(arm_pd[1]))
        self.plausible_ratio = float(plausible_ratio)
        self.nan_policy = nan_policy
        self.history_every = history_every
        self.nominal_gain = design_gain(self.sigma_nominal, self.l1, self.g, design=design, dt=self.control_dt)
        self.gain = self.nominal_gain.copy()
        self._f = np.zeros((1, 4))
        self._x = np.zeros((4, 4))
        self._poles = np.zeros(4, dtype=np.complex128)
        self._peers = []
        self._reset_one()

    # ------------------------------------------------------------------ episode state
    def _configure_sc(self) -> None:
        sc = self.sc
        sc[:] = 0.0
        hanging = self.task == "hanging"
        exc = self.hanging_excitation if hanging else self.excitation
        sc[S_L1], sc[S_G], sc[S_IMAX], sc[S_DT] = self.l1, self.g, self.i_max, self.dt
        sc[S_EXC_AMP], sc[S_RAMP] = exc.amplitude, exc.ramp_rate
        sc[S_TH1S], sc[S_TH1H], sc[S_TH2S], sc[S_TH2H] = (
            exc.theta1_soft, exc.theta1_hard, exc.theta2_soft, exc.theta2_hard,
        )
        sc[S_HANGING] = 1.0 if hanging else 0.0
        sc[S_REF2] = math.pi if hanging else 0.0
        sc[S_KP], sc[S_KD] = self.arm_pd
        sc[S_MU], sc[S_LAMINF], sc[S_TRACEMAX] = self.rls.mu, self.rls.lambda_inf, self.rls.trace_max
        sc[S_GATE_EVERY], sc[S_GATE_TOL] = self.gate.every, self.gate.tol
        sc[S_EWMA] = self.dt / 1.0
        sc[S_PRODUCTS] = 1.0 if self.regressor == "products" else 0.0

    def _reset_one(self) -> None:
        self._configure_sc()
        self.fb[:, 8:] = 0.0
        self.estimator.reset()
        self.rls.theta[:] = self.prior
        self.rls.reset(self.prior)
        self.gate.reset()
        self.gain[:] = self.nominal_gain
        self._k = 0
        self._phase = "identify" if self.task == "hanging" else "balance"
        self._t_phase = 0.0
        self._d_design = self.nominal_extension
        self._d_tick = math.nan
        self._speed = 0.0
        self._emergency_done = False
        self._confirm = False
        self._designed_moving = False
        self._d_ref = math.nan
        self._t_ref = 0.0
        self._t_last_design = 0.0
        self._last = (0.0, 0.0, 0.0)
        self.first_gain: NDArray[np.float64] | None = None
        self.events: list[dict[str, Any]] = []
        self._hist: dict[str, list[Any]] = {k: [] for k in _HIST_KEYS}
        self.n_redesigns = 0
        self._pending_start = self.start_estimation or self.task == "hanging"

    # ------------------------------------------------------------------ properties
    @property
    def phase(self) -> str:
        """One of ``PHASES``."""
        return self._phase

    @property
    def sigma_hat(self) -> NDArray[np.float64]:
        """σ̂ (6,) (a copy)."""
        return self.rls.theta.copy()

    @property
    def eigenvalues(self) -> NDArray[np.complex128]:
        """Latest non-trivial eigenvalues of A(σ̂) (3,) from the gate (NaN if none yet)."""
        return self.gate.eigenvalues()

    @property
    def time(self) -> float:
        """Agent time since the episode start [s]."""
        return self._k * self.dt

    @property
    def history(self) -> dict[str, NDArray[Any]]:
        """Arrays every ``history_every`` samples: ``t`` [s], ``phase`` (index into PHASES),
        ``sigma_hat`` (n, 6), ``eigenvalues`` (n, 3) complex, ``gain`` (n, 4), ``u`` [A],
        ``excitation`` [A], ``theta1``, ``theta2`` [rad] (θ2 from its reference), ``extension``
        [m], ``error_ratio``, ``forgetting``, ``trace``."""
        out: dict[str, NDArray[Any]] = {}
        for k, v in self._hist.items():
            out[k] = np.asarray(v)
        if "eig" in out:
            e = out.pop("eig").reshape(-1, 6) if out["eig"].size else np.zeros((0, 6))
            out["eigenvalues"] = e[:, 0::2] + 1j * e[:, 1::2]
        return out

    # ------------------------------------------------------------------ per sample
    def _measure(self, o: NDArray[np.float64]) -> tuple[float, float, float, bool]:
        if self.obs_mode == "state":
            th1, th2, d = float(o[0]), float(o[2]), float(o[4])
        else:
            th1, th2, d = float(o[0]), float(o[1]), float(o[3])
        if math.isfinite(th1) and math.isfinite(th2) and math.isfinite(d):
            self._last = (th1, th2, d)
            return th1, th2, d, False
        if self.nan_policy == "raise":
            raise InvalidObservationError(
                f"observation: expected finite θ1, θ2, d, found {th1!r}, {th2!r}, {d!r} "
                "(pass nan_policy='hold' to reuse the last finite sample)"
            )
        return self._last[0], self._last[1], self._last[2], True

    def _step_one(self, o: NDArray[np.float64]) -> float:
        th1, th2, d, held = self._measure(o)
        sc = self.sc
        sc[S_HOLD] = 1.0 if held else 0.0
        if self._k == 0:
            self._d_ref, self._t_ref = d, 0.0
        if self._pending_start:
            self._pending_start = False
            self._start_estimation("start" if self.task == "balance" else "downward identification")
        r = self.rls
        g = self.gate
        u = st_step(
            sc, self.fb, self.io, self.estimator.fb, self.estimator.es, self.estimator.io,
            self.estimator.xhat, self.gain, r.theta, r.p, r.free, self.phi, self.yv, r.scal,
            r.work, r.err, g.buf, g.st, g.now, self.dline, th1, th2,
        )
        self._k += 1
        if self._k % 10 == 0:
            self._supervise(d)
        if self._k % self.history_every == 0:
            self._record(u, d)
        return u

    # ------------------------------------------------------------------ supervision
    def _supervise(self, d: float) -> None:
        t = self.time
        ph = self._phase
        if abs(d - self._d_ref) > self.settle_band:
            self._d_ref, self._t_ref = d, t
        # extension speed over the last supervision tick, smoothed (time constant ≈ 50 ms)
        if math.isfinite(self._d_tick):
            v = abs(d - self._d_tick) / (10.0 * self.dt)
            self._speed += 0.2 * (v - self._speed)
        self._d_tick = d
        too_fast = self._speed > self.excite_speed_max
        if ph == "balance":
            reason, action = None, None
            if self._confirm and t - self._t_last_design >= self.settle_time:
                self._confirm = False
                reason, action = "confirm the emergency redesign", "estimate"
            elif abs(d - self._d_design) > self.extension_threshold:
                reason, action = f"extension moved {self._d_design:.3f} → {d:.3f} m", "settle"
            elif self._designed_moving and t - self._t_ref >= self.settle_time:
                # the last design was made on a moving extension; refine it now that it rests
                self._designed_moving = False
                reason, action = "extension at rest after a design made while it moved", "estimate"
            elif self.error_threshold is not None and self.sc[S_Y2] > self.error_min_power and (
                self.sc[S_ERR2] > self.error_threshold * self.sc[S_Y2]
            ):
                reason, action = f"prediction error ratio {self.sc[S_ERR2] / self.sc[S_Y2]:.3g}", "estimate"
            elif self.retune_period is not None and t - self._t_last_design >= self.retune_period:
                reason, action = "periodic", "estimate"
            if reason is not None:
                self.events.append({"t": t, "event": "trigger", "reason": reason})
                if action == "settle":
                    self._set_phase("settle")
                else:
                    self._start_estimation(reason)
        elif ph == "settle":
            if t - self._t_ref >= self.settle_time or (t - self._t_phase >= self.settle_max and not too_fast):
                self._start_estimation("extension settled" if t - self._t_ref >= self.settle_time else "settle timeout")
        elif ph in ("estimate", "identify"):
            if ph == "estimate" and too_fast:
                # a fast-moving extension makes the old gain and the estimate both stale, and the
                # excitation on top of that topples the pendulum: pause until it slows down
                self.sc[S_ESTIMATE] = 0.0
                self.sc[S_EXC_TARGET] = 0.0
                self._set_phase("settle")
                self.events.append({"t": t, "event": "window paused",
                                    "reason": f"extension moving at {self._speed:.3f} m/s"})
                return
            elapsed = t - self._t_phase
            if (
                self.auto_redesign and ph == "estimate" and not self._emergency_done
                and abs(self.estimator.xhat[2]) > self.emergency_theta2 and elapsed >= self.emergency_min_time
            ):
                # the old gain is visibly failing under the excitation: switch to the gain of the
                # current estimate now (if plausible and stabilizing)
                self._emergency_done = True
                ok, why = self.try_redesign()
                if ok:
                    # stop exciting now; a confirmation window under the new gain follows
                    self._end_estimation(True, f"emergency at |θ2| = {abs(self.estimator.xhat[2]):.3f} rad: {why}")
                    self._confirm = True
                    return
                self.events.append({"t": t, "event": "emergency redesign refused", "reason": why})
            if self.auto_redesign and elapsed >= self.min_estimate_time and self.gate.converged:
                ok, why = self.try_redesign()
                if ok:
                    self._end_estimation(True, "gate converged, " + why)
                    return
                if not self.events or self.events[-1].get("reason") != why:
                    self.events.append({"t": t, "event": "redesign refused", "reason": why})
            if elapsed >= self.max_estimate_time and self.auto_redesign:
                self._end_estimation(False, "max_estimate_time reached without an accepted estimate")

    def _set_phase(self, ph: str) -> None:
        self._phase = ph
        self._t_phase = self.time

    def _start_estimation(self, reason: str) -> None:
        self.rls.reset(self.rls.theta)
        self.gate.reset()
        sc = self.sc
        sc[S_ESTIMATE] = 1.0
        sc[S_EXC_TARGET] = sc[S_EXC_AMP]
        sc[S_EXC_T] = 0.0
        self._d_est0 = self._d_ref
        self._emergency_done = False
        self._set_phase("identify" if self.task == "hanging" and self.first_gain is None else "estimate")
        self.events.append({"t": self.time, "event": "estimate", "reason": reason})

    def _end_estimation(self, success: bool, why: str) -> None:
        sc = self.sc
        sc[S_ESTIMATE] = 0.0
        sc[S_EXC_TARGET] = 0.0
        self._designed_moving = success and abs(self._d_ref - self._d_est0) > self.settle_band
        self._d_design = self._d_ref
        self._t_last_design = self.time
        if self.task == "hanging" and self.first_gain is None:
            if success:
                self.first_gain = self.gain.copy()
            self._set_phase("hanging")
        else:
            self._set_phase("balance")
        self.events.append({"t": self.time, "event": "redesign" if success else "window closed", "reason": why,
                            "gain": self.gain.tolist(), "sigma_hat": self.rls.theta.tolist()})

    def plausible(self, sig: NDArray[np.float64]) -> tuple[bool, str]:
        """Whether σ̂ may be designed on (module docstring), and why not."""
        if not np.all(np.isfinite(sig)):
            return False, f"σ̂ not finite: {sig.tolist()}"
        s1, s2, s3 = float(sig[0]), float(sig[1]), float(sig[2])
        if not (s1 > 0 and s2 > 0 and s3 > 0):
            return False, f"expected σ1, σ2, σ3 > 0, found {s1:.4g}, {s2:.4g}, {s3:.4g}"
        det = s1 * s2 - s3 * s3 * self.l1 * self.l1 / 4.0
        if not det > 0:
            return False, f"expected det = σ1σ2 − σ3²l1²/4 > 0, found {det:.4g}"
        ratio = self.plausible_ratio
        for j in range(3):
            q = float(sig[j]) / float(self.sigma_nominal[j])
            if not 1.0 / ratio <= q <= ratio:
                return False, f"σ̂{j + 1}/nominal = {q:.3g}, expected within [1/{ratio:g}, {ratio:g}]"
        return True, "plausible"

    def try_redesign(self, sig: ArrayLike | None = None) -> tuple[bool, str]:
        """Redesign F from σ̂ (or ``sig``) if plausible and stabilizing; returns (done, reason).

        The gain is unchanged when (False, reason) is returned.
        """
        s = self.rls.theta.copy() if sig is None else np.asarray(sig, dtype=np.float64).copy()
        ok, why = self.plausible(s)
        if not ok:
            return False, why
        s[3:] = np.maximum(s[3:], 0.0)
        a, b = linear_matrices(s, self.l1, self.g)
        if self.design == "continuous":
            # the kernel verifies the Riccati residual and that A(σ̂) − B F is stable
            status, _ = _lqr_kernel(a, b, Q_PAPER, R_PAPER, self._f, self._x, self._poles)
            if status != 0:
                return False, f"LQR on A(σ̂) failed (kernel status {status}: see agents.lqr._lqr_kernel)"
            f = self._f[0]
        else:
            try:
                f = design_gain(s, self.l1, self.g, design="sampled", dt=self.dt)
            except ArithmeticError as e:
                return False, f"LQR on A(σ̂) failed: {e}"
            if not np.all(np.linalg.eigvals(a - b @ f.reshape(1, 4)).real < 0):
                return False, "the new gain does not stabilize A(σ̂)"
        self.gain[:] = f
        self.n_redesigns += 1
        return True, "σ̂ plausible, closed loop stable"

    # ------------------------------------------------------------------ history
    def _record(self, u: float, d: float) -> None:
        h = self._hist
        h["t"].append(self.time)
        h["phase"].append(PHASES.index(self._phase))
        h["sigma_hat"].append(self.rls.theta.copy())
        h["eig"].append(self.gate.now.copy())
        h["gain"].append(self.gain.copy())
        h["u"].append(u)
        h["excitation"].append(self.sc[S_EXC])
        h["theta1"].append(self.estimator.xhat[0])
        h["theta2"].append(self.estimator.xhat[2])
        h["extension"].append(d)
        y2 = self.sc[S_Y2]
        h["error_ratio"].append(self.sc[S_ERR2] / y2 if y2 > 0 else math.nan)
        h["forgetting"].append(self.rls.scal[0])
        h["trace"].append(self.rls.scal[3])


_HIST_KEYS = ("t", "phase", "sigma_hat", "eig", "gain", "u", "excitation", "theta1", "theta2",
              "extension", "error_ratio", "forgetting", "trace")


def make(*, obs_mode: str, control_dt: float, params: PlantParams, **kwargs: Any) -> SelfTuningLQR:
    """Registry factory (``agents.registry``)."""
    return SelfTuningLQR(obs_mode=obs_mode, control_dt=control_dt, params=params, **kwargs)
