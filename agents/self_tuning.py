"""``SelfTuningLQR``: the paper's self-tuning optimal regulator (sections 4-7).

Per sample (one compiled kernel, ``st_step``):

1. state estimate x̂ = [θ1, θ̇1, θ2, θ̇2] from the measured angles and the applied command:
   with ``estimator="kalman"`` (default) the steady-state Kalman observer of ``agents.observer``
   on the model behind the gain in use, near upright; the G1 velocity filters of
   ``agents.state_estimator`` elsewhere (module docstring of ``agents.observer``: "Large
   angles"), in the hanging phases and during estimation windows (there the model is in
   question, and the excited signals are large against the quantization); with
   ``estimator="filter"`` the G1 filters alone. The regressor below keeps its own filters;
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
   products of τf-filtered signals (``build_regressor``); the pendulum row of Φ (output 0)
   has a filter of its own, τp = ``pendulum_tau_f`` (default 0.06 s; ``regressor_taus``): the
   encoder-quantization noise of its θ̈2 column otherwise shrinks σ̂2, σ̂3, σ̂5 together;
   ``coulomb_sign="centred"`` (the default with this regressor): sgn θ̇1 of the Coulomb column from θ1(t + h) − θ1(t − h)
   (the held fast-velocity sign lags at every reversal of the arm by up to one count's travel),
   the whole regressor then delayed by h (``coulomb_half_width``, 10 ms); with encoders
   coarser than ``filter_reference_counts`` (4096), measured from the data, the upright τf, τp
   and the Coulomb guard are scaled by (q / q_ref)^(2/5) (``filter_scale``, ``_rescale_filters``);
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
  on. When the gate has converged (after at least ``min_estimate_time``), the window's
  candidate (``candidate``: by default the two-stage fit on its recent samples,
  ``two_stage_fit``, whose arm row takes only the samples where the centred sgn θ̇1 has kept
  its value for ``coulomb_guard`` (0.09 s: a resting or reversing arm's friction is not
  σ6 sgn θ̇1); the least-squares fit on them; or the RLS σ̂) must be credible on the window's data (``agents.credibility``: plausible, explains the filtered current, beats
  the model in use on the recent samples, the two half-window fits agree, and the new gain
  keeps a stability margin on σ̂ and on both half fits). Then F is replaced and the excitation
  fades out → ``"balance"``. If the halves do not agree yet the window goes on; any other
  refusal **stops the excitation at once** (from the next sample, no fade), closes the window
  and keeps the gain in use (the last one that was accepted), and σ̂ goes back to the model
  behind that gain. After ``max_estimate_time`` without an accepted estimate the window
  closes with the old gain. Emergency rule: if |θ2| exceeds ``emergency_theta2`` (0.10 rad)
  at least ``emergency_min_time`` (0.5 s) into a window — the old gain failing under the
  excitation — the gain of the running estimate is installed at once if credible (the halves
  need not agree), the window closes and a confirmation window under the new gain opens
  ``settle_time`` later; if it is not credible the excitation stops at once and the window
  closes. With ``emergency_backoff`` (default) a confirmation window that ends in another
  emergency counts as a retry: the next confirmation excites at ``retry_scale`` × the amplitude
  (on some plants the full excitation drives |θ2| past 0.10 rad under any gain, and every window
  ended in an emergency). In every window the kernel latches the excitation off in the very sample in which
  |θ2| or |θ1| reaches the excitation's hard bound (the excursion grew past what the
  excitation may cause), and the window closes at the next supervision tick.
- ``"identify"`` (task ``"hanging"``): the pendulum hangs; an arm PD keeps θ1 near 0 while the
  excitation runs; regressor (21). On convergence the first upright gain is designed from σ̂
  (section 6) → ``"hanging"``: the arm PD holds the pendulum down with the designed gain
  ready. This agent has no swing-up: ``enter_balance(gain)`` hands over to the upright
  balance (after this agent's hanging phase, or after an external swing-up that called
  ``track`` every sample), bumplessly (its docstring).

Fixed entries (``fixed``, default σ1 and σ6, section 7) and where their values come from
(``hold``): with ``"first-window"`` the first window of the episode (the hanging
identification, or the first upright window) estimates all six, and once it converged and
was accepted the fixed entries are held at *its* estimate, i.e. at values identified on this
plant, and one more window refines σ2..σ5 with them held; ``"best-window"`` (default) is that,
and a later window whose all-free two-stage fit has a smaller standard error of σ1
(``two_stage_sigma1_error``) than the held values' window proposes that fit and, accepted,
becomes their source; with ``"model"`` they are held at
``sigma0`` from the start (right when ``sigma0`` was identified on this plant, e.g. handed over
by a pipeline; wrong when it is the nominal model of a plant that differs, issue 11).

Triggers in ``"balance"``: the measured extension moved by more than ``extension_threshold``
since the last design; the extension came to rest after a design made while it moved; a
confirmation or refinement window is due; the normalized model prediction error (EWMA of
‖y − Φᵀσ̂‖² over EWMA of ‖y‖², time constant 1 s) exceeds ``error_threshold`` while the
filtered current carries more than ``error_min_power`` A²; optionally every ``retune_period`` s.

Friction estimates that came out negative are clipped to 0 for the design (a negative friction
is not physical, and the gain depends on them only weakly). Configuration: every setting is a
field of ``agents.self_tuning_config.SelfTuningConfig``, checked when the agent is built.

Non-finite observations: ``nan_policy="raise"`` (default) raises ``InvalidObservationError``;
``"hold"`` reuses the last finite sample for the feedback and skips the RLS update for it
(the observer, if in use, skips its correction: x̂ is its prediction for that sample).
A batch of n observations gets n independent agents (``agents.base.PerEnvAgent``); ``phase``,
``sigma_hat`` and ``history`` describe env index 0.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents import credibility as _credibility
from agents import excitation as _excitation
from agents import filters as _filters
from agents import gate as _gate
from agents import observer as _observer
from agents import rls as _rls
from agents import state_estimator as _state_estimator
from agents import validate
from agents.base import InvalidObservationError, PerEnvAgent, check_obs_mode
from agents.bias_compensation import two_stage_noise
from agents.credibility import N_STAT, ST_N, Verdict, accumulate, assess, plausible, window_fit
from agents.excitation import multisine, supervised_amplitude
from agents.filters import df2t_step, df2t_steady, packed_bank
from agents.fixed_lqr import Q_PAPER, R_PAPER, design_gain
from agents.gate import EigenvalueGate, gate_update
from agents.lqr import _dare_eigen, _lqr_kernel
from agents.observer import N_OD, N_OX, OX_ACTIVE, _kalman_kernel, design_observer, observer_predict, switched_step
from agents.rls import RLS, rls_update
from agents.self_tuning_config import SelfTuningConfig
from agents.state_estimator import E_DEV2, E_INIT, StateEstimator, estimator_step, wrap
from rip_env.errors import InvalidOptionError
from rip_env.jitcache import CompileHelper, compile_ahead, source_stamp
from rip_env.linear import linear_matrices
from rip_env.params import PlantParams, sigma

PHASES = ("balance", "settle", "estimate", "identify", "hanging")
QUANTIZED_SAMPLES = 50
"""Samples in which each angle reading must have stood still before its smallest change is
taken as its encoder's count (``SelfTuningLQR.filter_scale``)."""
EXTENSION_TOL = 1e-6
"""[m] How far outside [0, stroke] a measured extension may read (float32 rounding, noise)
and still be taken as the nearest end by ``enter_balance``."""

# ---- layout of the scalar array ``sc`` of the kernel (configuration, then state)
(
    S_L1, S_G, S_IMAX, S_DT, S_EXC_AMP, S_EXC_TARGET, S_EXC_CUR, S_EXC_T, S_RAMP,
    S_TH1S, S_TH1H, S_TH2S, S_TH2H, S_ESTIMATE, S_HANGING, S_REF2, S_KP, S_KD, S_MU,
    S_LAMINF, S_TRACEMAX, S_GATE_EVERY, S_GATE_TOL, S_EWMA,
    S_INIT, S_TH1_PREV, S_SGN, S_U_PREV, S_ERR2, S_Y2, S_EXC, S_UFB, S_RLS_OK, S_HOLD,
    S_PRODUCTS, S_STEP, S_DELAY, S_SEG, S_STOPPED, S_SIGNH, S_RUNMIN, S_RUN,
    S_TH2_PREV, S_Q1, S_Q2, S_Z1, S_Z2, S_WARM,
) = range(48)
N_SC = 48

# ---- channels of the regressor filter bank
C_TH1, C_DTH1, C_DDTH1, C_TH2, C_DTH2, C_DDTH2, C_I, C_SGN = range(8)
# the pendulum row's own filter (τp, ``pendulum_tau_f``, "products" regressor): G2θ1, G1θ2, G2θ2
C_DDTH1P, C_DTH2P, C_DDTH2P = range(8, 11)
# fast derivative estimates (τs) used inside the product terms ("products" regressor)
C_F_DTH1, C_F_DDTH1, C_F_DTH2, C_F_DDTH2 = range(11, 15)
# G0-filtered product terms: P12, P13 (τf, arm row), P22, P23, sin θ2 (τp, pendulum row), sgn θ̇1 (τf)
C_P12, C_P13, C_P22, C_P23, C_PS, C_PSGN = range(15, 21)
# P22, P23, sin θ2 once more at τf: the pendulum's equation in the arm row's filter, for the
# two-stage candidate (``candidate="two-stage"``, ``two_stage_fit``)
C_P22F, C_P23F, C_PSF = range(21, 24)
N_LINEAR = 15
N_CH = 24
# delay line of the "products" regressor: the linear outputs (C_TH1..C_DDTH2P), θ2, and for the
# centred Coulomb sign also the fast derivatives and θ1
DL_FAST = C_F_DTH1 + 1
DL_TH1 = DL_FAST + 4
DL_WIDTH = DL_TH1 + 1
REG_KINDS = (0, 1, 2, 0, 1, 2, 0, 0, 2, 1, 2, 1, 2, 1, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0)
PENDULUM_ROW_CHANNELS = (C_DDTH1P, C_DTH2P, C_DDTH2P, C_P22, C_P23, C_PS)
"""Channels filtered with the pendulum row's time constant τp instead of τf."""


def regressor_taus(tau_f: float, tau_p: float, tau_s: float) -> tuple[float, ...]:
    """Time constant [s] of every regressor channel (``C_*`` order): τs for the fast derivatives
    inside the product terms, τp for the pendulum row (``PENDULUM_ROW_CHANNELS``), τf for the rest.

    Why the pendulum row may have its own filter: its output is 0 (y = [i_a, 0]), so any
    filter G applied to the pendulum's equation of motion gives an equally exact regression
    row, whatever filter the arm's row uses; only the terms *within* a row must share a lag.
    """
    out = []
    for k in range(N_CH):
        if C_F_DTH1 <= k < N_LINEAR:
            out.append(tau_s)
        elif k in PENDULUM_ROW_CHANNELS:
            out.append(tau_p)
        else:
            out.append(tau_f)
    return tuple(out)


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
    motion holds term by term; this removes most of the τf-dependent bias of Table 3. The
    pendulum row (second column of Φ) then reads the channels of its own filter τp
    (``regressor_taus``): the arm row G0(τf) of the arm's equation, the pendulum row G0(τp)
    of the pendulum's.
    """
    a1, a2 = y[C_DDTH1], y[C_DDTH2]
    sign = -1.0 if hanging else 1.0
    if products:
        phi[1, 0] = y[C_P12]
        phi[2, 0] = sign * l1 * (y[C_P13] - a2) / 2.0
        phi[1, 1] = y[C_DDTH2P] - y[C_P22]
        phi[2, 1] = sign * (-l1 * (y[C_DDTH1P] - y[C_P23]) / 2.0 - g * y[C_PS])
        phi[4, 1] = y[C_DTH2P]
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
    if not products:
        phi[4, 1] = y[C_DTH2]
    phi[5, 1] = 0.0


@numba.njit(cache=True, nogil=True)
def _product_inputs(x: NDArray[np.float64], y: NDArray[np.float64], dev2: float) -> None:
    """Inputs of the product channels at this sample, from the fast derivative outputs."""
    _products(x, y[C_F_DTH1], y[C_F_DDTH1], y[C_F_DTH2], y[C_F_DDTH2], dev2)


@numba.njit(cache=True, nogil=True)
def _products(x: NDArray[np.float64], w1: float, b1: float, w2: float, b2: float, dev2: float) -> None:
    """Inputs of the product channels from the fast θ̇1, θ̈1, θ̇2, θ̈2 (w1, b1, w2, b2) and θ2
    (``dev2``) of one instant; sgn θ̇1 from w1 (the last sign kept at 0)."""
    s = math.sin(dev2)
    c = math.cos(dev2)
    x[C_P12] = s * s * b1 + 2.0 * s * c * w1 * w2
    x[C_P13] = s * w2 * w2 + (1.0 - c) * b2
    x[C_P22] = s * c * w1 * w1
    x[C_P23] = (1.0 - c) * b1
    x[C_PS] = s
    x[C_P22F] = x[C_P22]
    x[C_P23F] = x[C_P23]
    x[C_PSF] = s
    # sgn θ̇1 from the fast velocity (same lag as the products); the last sign is kept at 0
    if w1 > 0.0:
        x[C_PSGN] = 1.0
    elif w1 < 0.0:
        x[C_PSGN] = -1.0


N_TS_ARM, N_TS_PEND = 9, 3
N_TS = N_TS_ARM * N_TS_ARM + N_TS_PEND * N_TS_PEND + 1
"""Columns of the two-stage statistics after the ``N_STAT`` credibility ones: the Gram matrices
of the arm row's base signals (9) and of the pendulum row's (3), then the number of samples in
the arm row's (``TS_N_ARM``), ``_accumulate_two_stage``."""
TS_N_ARM = N_STAT + N_TS - 1
"""Column of the two-stage statistics counting the samples of the arm row's Gram matrix (those
the Coulomb guard let in, ``SelfTuningConfig.coulomb_guard``)."""


@numba.njit(cache=True, nogil=True)
def _accumulate_two_stage(stats: NDArray[np.float64], row: int, yf: NDArray[np.float64],
                          phi: NDArray[np.float64], arm: bool) -> None:
    """Add one sample's Gram matrices of the two-stage fit (``two_stage_fit``) to ``stats[row]``;
    the arm row's only where ``arm`` (the Coulomb guard let the sample in).

    Arm row, τf: a = [G2θ1, P23, sin θ2, G1θ2, P12, P13 − P22, G1θ1, sgn θ̇1, i] (P22, P23, sin θ2
    of the τf channels); pendulum row, τp: p = [G2θ2 − P22, l1/2 (G2θ1 − P23) + g sin θ2, −G1θ2]
    (from Φ's second column; upper triangle only).
    """
    o = N_STAT
    if arm:
        a0, a1, a2 = yf[C_DDTH1], yf[C_P23F], yf[C_PSF]
        a3, a4, a5 = yf[C_DTH2], phi[1, 0], yf[C_P13] - yf[C_P22F]
        a6, a7, a8 = yf[C_DTH1], phi[5, 0], yf[C_I]
        a = (a0, a1, a2, a3, a4, a5, a6, a7, a8)
        for i in range(N_TS_ARM):
            ai = a[i]
            for j in range(i, N_TS_ARM):
                stats[row, o + i * N_TS_ARM + j] += ai * a[j]
        stats[row, TS_N_ARM] += 1.0
    p = (phi[1, 1], -phi[2, 1], -phi[4, 1])
    o += N_TS_ARM * N_TS_ARM
    for i in range(N_TS_PEND):
        for j in range(i, N_TS_PEND):
            stats[row, o + i * N_TS_PEND + j] += p[i] * p[j]


def _symmetric(upper: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    m = upper.reshape(n, n)
    return np.triu(m) + np.triu(m, 1).T


Noise = tuple[NDArray[np.float64], NDArray[np.float64]]
"""N·Σ_v of the two-stage Gram matrices (arm (9, 9), pendulum (3, 3)), subtracted before solving
(``agents.bias_compensation.two_stage_noise``)."""


def _two_stage_normal(total: NDArray[np.float64], l1: float, g: float,
                      noise: Noise | None = None) -> tuple[float, float, NDArray[np.float64]] | None:
    """Stage 1 of ``two_stage_fit`` and stage 2's normal equations: (r, q, m), m (5, 5) the Gram
    matrix of stage 2's columns (σ1, σ3, σ4, σ6) and output i; None if stage 1 is singular or r <= 0.
    ``noise``: the regressor-noise Gram matrices to subtract (bias compensation), or None."""
    ga = _symmetric(total[N_STAT:N_STAT + N_TS_ARM * N_TS_ARM], N_TS_ARM)
    gp = _symmetric(total[N_STAT + N_TS_ARM * N_TS_ARM:TS_N_ARM], N_TS_PEND)
    if noise is not None:
        ga = ga - noise[0]
        gp = gp - noise[1]
    try:
        r, q = np.linalg.solve(gp[1:, 1:], gp[1:, 0])
    except np.linalg.LinAlgError:
        return None
    if not (math.isfinite(r) and math.isfinite(q)) or r <= 0.0:
        return None
    # stage 2's columns (σ1, σ3, σ4, σ6, then the output i) as combinations of the base signals
    c = np.zeros((N_TS_ARM, 5))
    c[0, 0] = 1.0
    c[0, 1] = -r * l1 * l1 / 4.0
    c[1, 1] = r * l1 * l1 / 4.0
    c[2, 1] = -r * l1 * g / 2.0
    c[3, 1] = q * l1 / 2.0
    c[4, 1] = 1.0 / r
    c[5, 1] = l1 / 2.0
    c[6, 2] = 1.0
    c[7, 3] = 1.0
    c[8, 4] = 1.0
    return float(r), float(q), c.T @ ga @ c


_STAGE_TWO = (0, 2, 3, 5)
"""The σ indices of stage 2's unknowns, in the order of ``_two_stage_normal``'s m."""


def two_stage_fit(total: NDArray[np.float64], sig: NDArray[np.float64], free: NDArray[np.int64],
                  l1: float, g: float, noise: Noise | None = None) -> NDArray[np.float64] | None:
    """σ (6,) from the two-stage statistics summed in ``total`` (a sum of rows of ``stats``), or None.

    Stage 1, the pendulum's equation with its acceleration as the output:
    G2θ2 − P22 = r·[l1/2 (G2θ1 − P23) + g sin θ2] − q·G1θ2 with r = σ3/σ2, q = σ5/σ2, by least
    squares. The encoder-quantization noise of G2θ2 is then in the output, where it biases
    nothing; in the joint fit it sits in σ2's column and shrinks σ2, σ3, σ5 together.
    Stage 2, the arm's equation with θ̈2 replaced from the pendulum's (the arm row then carries no
    G2θ2 either), linear in σ1, σ3, σ4, σ6 given r, q:
    i = σ1 G2θ1 + σ3·[P12/r + l1/2 (P13 − P22) − r l1²/4 (G2θ1 − P23) − r l1 g/2 sin θ2
    + q l1/2 G1θ2] + σ4 G1θ1 + σ6 sgn θ̇1 (all at τf); then σ2 = σ3/r, σ5 = q σ3/r. Entries not
    in ``free`` keep ``sig``'s values; σ2, σ3, σ5 must be free (else None). ``noise``: N·Σ_v of
    the encoder-quantization noise, subtracted from both stages' Gram matrices (bias-compensated
    least squares, ``agents.bias_compensation``), or None.
    """
    fs = set(int(i) for i in free)
    if not {1, 2, 4} <= fs:
        return None
    normal = _two_stage_normal(total, l1, g, noise)
    if normal is None:
        return None
    r, q, m = normal
    idx = _STAGE_TWO
    unk = [j for j, i in enumerate(idx) if i in fs]
    known = [j for j, i in enumerate(idx) if i not in fs]
    rhs = m[unk, 4].copy()
    if known:
        rhs -= m[np.ix_(unk, known)] @ np.array([float(sig[idx[j]]) for j in known])
    try:
        sol = np.linalg.solve(m[np.ix_(unk, unk)], rhs)
    except np.linalg.LinAlgError:
        return None
    out = np.asarray(sig, dtype=np.float64).copy()
    for j, v in zip(unk, sol):
        out[idx[j]] = v
    out[1] = out[2] / r
    out[4] = q * out[2] / r
    return out if np.all(np.isfinite(out)) else None


def two_stage_sigma1_error(total: NDArray[np.float64], l1: float, g: float, noise: Noise | None = None) -> float:
    """Standard error of σ1 [A s²] in stage 2 of ``two_stage_fit`` with every entry free, on the
    samples summed in ``total``: √(s²·(MᵀM)⁻¹₁₁), s² the stage's residual power per sample
    (r, q taken as exact). How well a window determined σ1 (``hold="best-window"``); inf if the
    fit is singular. ``noise`` as in ``two_stage_fit``."""
    normal = _two_stage_normal(total, l1, g, noise)
    n = float(total[TS_N_ARM])
    if normal is None or n < 2:
        return math.inf
    m = normal[2]
    a, b = m[:4, :4], m[:4, 4]
    try:
        sol = np.linalg.solve(a, b)
        inv11 = float(np.linalg.solve(a, np.eye(4)[:, 0])[0])
    except np.linalg.LinAlgError:
        return math.inf
    rss = max(float(m[4, 4] - sol @ b), 0.0)
    se = math.sqrt(rss / n * inv11) if inv11 > 0 else math.inf
    return se if math.isfinite(se) else math.inf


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
        dline: NDArray[np.float64], stats: NDArray[np.float64], th1: float, th2: float,
        od: NDArray[np.float64], ox: NDArray[np.float64], switch: float,
    ) -> float:
        """One control sample of the self-tuning agent (module docstring); returns u [A].

        ``io`` (2, N_CH): filter inputs and outputs; ``dline`` (D + 1, 12), or (2h + 1,
        DL_WIDTH) with the centred Coulomb sign: delay line of the linear channels and θ2 (and
        the fast derivatives and θ1) for the "products" regressor; ``od``, ``ox``, ``switch`` [rad]:
        the observer's design and state and its band (``agents.observer.switched_step``;
        ``switch`` = 0: the G1 filters). Arrays are those of ``SelfTuningLQR``.
        """
        stamp  # part of numba's cache key: see rip_env.jitcache
        dt = sc[S_DT]
        hanging = sc[S_HANGING] > 0.0
        switched_step(efb, es, eio, od, ox, th1, th2, sc[S_REF2], sc[S_HOLD] > 0.0, switch, xhat)
        dev2 = es[2]  # unwrapped deviation of θ2 from its reference
        # sign of θ̇1 from the backward difference, last non-zero value held
        if sc[S_INIT] == 0.0:
            sc[S_TH1_PREV] = th1
            sc[S_TH2_PREV] = th2
            sc[S_SGN] = 0.0
        d1 = th1 - sc[S_TH1_PREV]
        if d1 > 0.0:
            sc[S_SGN] = 1.0
        elif d1 < 0.0:
            sc[S_SGN] = -1.0
        sc[S_TH1_PREV] = th1
        # the smallest non-zero change of each reading so far (one count of its encoder), and
        # how many samples it did not change in (a quantized reading stands still between counts)
        a1 = abs(d1)
        if a1 > 0.0 and (sc[S_Q1] == 0.0 or a1 < sc[S_Q1]):
            sc[S_Q1] = a1
        elif a1 == 0.0:
            sc[S_Z1] += 1.0
        a2 = abs(th2 - sc[S_TH2_PREV])
        if a2 > 0.0 and (sc[S_Q2] == 0.0 or a2 < sc[S_Q2]):
            sc[S_Q2] = a2
        elif a2 == 0.0:
            sc[S_Z2] += 1.0
        sc[S_TH2_PREV] = th2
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
        if sc[S_EXC_TARGET] > 0.0 and (abs(xhat[0]) >= sc[S_TH1H] or abs(wrap(dev2)) >= sc[S_TH2H]):
            # an angle reached its hard bound: the excitation stops for the rest of the window
            # (latched; the supervisor closes the window at its next tick)
            sc[S_EXC_TARGET] = 0.0
            sc[S_STOPPED] = 1.0
        if sc[S_STOPPED] > 0.0:
            amp = 0.0
        sc[S_EXC_CUR] = amp
        exc = 0.0
        if amp > 0.0 or sc[S_EXC_TARGET] > 0.0:
            exc = amp * multisine(sc[S_EXC_T])
            sc[S_EXC_T] += dt
        sc[S_EXC] = exc
        i_max = sc[S_IMAX]
        u = min(max(ufb + exc, -i_max), i_max)
        observer_predict(od, ox, xhat, u)
        # regressor filters
        x = io[0]
        yf = io[1]
        if sc[S_INIT] == 0.0:
            sc[S_INIT] = 1.0
            sc[S_U_PREV] = u
            for k in range(3):
                x[k] = th1
                x[3 + k] = dev2
            x[C_DDTH1P] = th1
            x[C_DTH2P] = dev2
            x[C_DDTH2P] = dev2
            x[C_I] = u
            x[C_SGN] = 0.0
            x[C_F_DTH1] = th1
            x[C_F_DDTH1] = th1
            x[C_F_DTH2] = dev2
            x[C_F_DDTH2] = dev2
            for k in range(C_P12, N_CH):
                x[k] = 0.0
            x[C_PS] = math.sin(dev2)
            x[C_PSF] = x[C_PS]
            df2t_steady(fb, x, 0, N_CH)
        x[C_TH1] = th1
        x[C_DTH1] = th1
        x[C_DDTH1] = th1
        x[C_TH2] = dev2
        x[C_DTH2] = dev2
        x[C_DDTH2] = dev2
        x[C_DDTH1P] = th1
        x[C_DTH2P] = dev2
        x[C_DDTH2P] = dev2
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
            h = int(sc[S_SIGNH])
            if h == 0:
                old = (step + 1) % nd
                _product_inputs(x, yf, dline[old, C_F_DTH1])
            else:
                # centred Coulomb sign (``coulomb_sign="centred"``): everything describes the
                # instant k − h; sgn θ̇1 there is the sign of θ1(k) − θ1(k − 2h) (0 if equal)
                if step == 0:
                    for r in range(nd):
                        for k in range(4):
                            dline[r, DL_FAST + k] = yf[C_F_DTH1 + k]
                        dline[r, DL_TH1] = th1
                for k in range(4):
                    dline[row, DL_FAST + k] = yf[C_F_DTH1 + k]
                dline[row, DL_TH1] = th1
                old = (step + nd - h) % nd
                # the fast derivatives of h − D samples ago describe the instant k − h
                fast = (step + nd - h + int(sc[S_DELAY])) % nd
                _products(x, dline[fast, DL_FAST], dline[fast, DL_FAST + 1], dline[fast, DL_FAST + 2],
                          dline[fast, DL_FAST + 3], dline[old, C_F_DTH1])
                dd = th1 - dline[(step + nd - 2 * h) % nd, DL_TH1]
                x[C_PSGN] = 1.0 if dd > 0.0 else (-1.0 if dd < 0.0 else 0.0)
                # samples the sign has kept its value for, signed (0 while the arm rests)
                run = sc[S_RUN]
                if dd > 0.0:
                    sc[S_RUN] = run + 1.0 if run > 0.0 else 1.0
                elif dd < 0.0:
                    sc[S_RUN] = run - 1.0 if run < 0.0 else -1.0
                else:
                    sc[S_RUN] = 0.0
            df2t_step(fb, x, yf, N_LINEAR, N_CH)
            for k in range(C_F_DTH1):
                yf[k] = dline[old, k]
            sc[S_STEP] = step + 1
        else:
            df2t_step(fb, x, yf, 0, C_F_DTH1)
        build_regressor(yf, sc[S_L1], sc[S_G], hanging, products, phi)
        yv[0] = yf[C_I]
        yv[1] = 0.0
        if sc[S_WARM] > 0.0:
            # the regressor bank restarted with new time constants: its outputs settle first
            sc[S_WARM] -= 1.0
        elif sc[S_ESTIMATE] > 0.0 and sc[S_HOLD] == 0.0:
            status = rls_update(theta, p, free, phi, yv, rsc, sc[S_MU], sc[S_LAMINF], sc[S_TRACEMAX], work, err)
            sc[S_RLS_OK] = 1.0 if status == 0 else 0.0
            gate_update(theta, sc[S_L1], sc[S_G], int(sc[S_GATE_EVERY]), sc[S_GATE_TOL], gbuf, gst, gnow)
            if status == 0:
                accumulate(stats, int(sc[S_SEG]), phi, yv)
                if stats.shape[1] > N_STAT and products and not hanging:
                    _accumulate_two_stage(stats, int(sc[S_SEG]), yf, phi, abs(sc[S_RUN]) >= sc[S_RUNMIN])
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


st_step = _entry_points(source_stamp(_credibility, _excitation, _filters, _gate, _observer, _rls, _state_estimator))

class SelfTuningLQR(PerEnvAgent):
    """Self-tuning LQR with RLS identification and an eigenvalue gate (module docstring).

    Parameters
    ----------
    obs_mode, control_dt, params
        As every agent (``agents.registry``); ``params`` gives the nominal model (l1, g, i_max,
        σ at d = 0), never the true plant of an episode.
    sigma0
        The model the agent starts from (6,), valid at the extension ``nominal_extension``:
        default ``sigma(params, 0)`` (the nominal model). A pipeline passes the hanging
        estimate of *this* plant here (with ``hold="model"`` to hold its σ1, σ6).
    prior
        Initial RLS estimate of the free parameters (6,); default ``sigma0``. With
        ``hold="model"`` the fixed entries always hold ``sigma0``'s values.
    config
        A ``SelfTuningConfig`` (``agents.self_tuning_config``: every setting, with its units
        and the checks made when the agent is built).
    **options
        ``SelfTuningConfig`` fields by name, replacing those of ``config`` (the keyword
        constructor: ``SelfTuningLQR(tau_f=0.02, fixed=())``); ``plausible_ratio`` and the
        other ``CredibilityConfig`` fields are accepted by name too. Unknown names and bad
        values raise ``InvalidOptionError`` here, not at the first sample.
    """

    def __init__(
        self,
        *,
        obs_mode: str = "sensors",
        control_dt: float = 1e-3,
        params: PlantParams | None = None,
        sigma0: ArrayLike | None = None,
        prior: ArrayLike | None = None,
        config: SelfTuningConfig | None = None,
        **options: Any,
    ) -> None:
        self.obs_dim = check_obs_mode(obs_mode)
        self.obs_mode = obs_mode
        if config is not None and not isinstance(config, SelfTuningConfig):
            raise InvalidOptionError(f"config: expected a SelfTuningConfig, found {config!r}")
        cfg = SelfTuningConfig.from_kwargs(config, **options)
        self.config = cfg
        if params is not None and not isinstance(params, PlantParams):
            raise InvalidOptionError(f"params: expected a PlantParams, found {params!r}")
        self.params = params if params is not None else PlantParams()
        validate.positive("control_dt", control_dt, "s")
        if cfg.nominal_extension > self.params.stroke:
            raise InvalidOptionError(
                f"nominal_extension: expected a value in [0, {self.params.stroke}] m, found {cfg.nominal_extension!r}"
            )
        self.control_dt = float(control_dt)
        self.dt = self.control_dt
        self.l1, self.g, self.i_max = self.params.arm_length, self.params.gravity, self.params.current_max
        self.sigma_nominal = _six("sigma0", sigma0, sigma(self.params, 0.0))
        self.prior = _six("prior", prior, self.sigma_nominal)
        self.fixed = cfg.fixed
        self._free_held = np.array([i for i in range(6) if i not in cfg.fixed], dtype=np.int64)
        if cfg.hold == "model":
            self.prior[list(cfg.fixed)] = self.sigma_nominal[list(cfg.fixed)]
        self.rls = self._new_rls(self.prior, self._initial_free())
        self.gate = EigenvalueGate(self.l1, self.g, window=cfg.gate_window, every=cfg.gate_every, tol=cfg.gate_tol)
        self.estimator = StateEstimator(cfg.tau_v, self.control_dt, math.pi if cfg.task == "hanging" else 0.0)
        tau_p = cfg.tau_f if cfg.pendulum_tau_f is None or cfg.regressor == "paper" else cfg.pendulum_tau_f
        # upright: the pendulum row's own τp; hanging (regressor (21), large swings, where the
        # quantization noise does not matter): one τf for both rows, as the paper
        self._fb_upright = packed_bank(REG_KINDS, regressor_taus(cfg.tau_f, tau_p, cfg.tau_s), self.control_dt)
        self._fb_upright_base = self._fb_upright
        self._fscale = 1.0  # the upright time constants' factor for the encoders seen (_rescale_filters)
        self._fb_hanging = packed_bank(REG_KINDS, regressor_taus(cfg.tau_f, cfg.tau_f, cfg.tau_s), self.control_dt)
        self._tau_p = tau_p
        self.fb = self._fb_upright.copy()
        self.io = np.zeros((2, N_CH))
        self.delay = max(1, int(round(3.0 * cfg.tau_s / self.control_dt)))
        # the centred Coulomb sign delays the regressor by h samples and looks 2h back (DL_* layout)
        self._sign_h = (
            max(self.delay + 1, int(round(cfg.coulomb_half_width / self.control_dt)))
            if cfg.coulomb_sign == "centred" else 0
        )
        self.dline = (np.zeros((2 * self._sign_h + 1, DL_WIDTH)) if self._sign_h
                      else np.zeros((self.delay + 1, C_F_DTH1 + 1)))
        self.phi = np.zeros((6, 2))
        self.yv = np.zeros(2)
        self.sc = np.zeros(N_SC)
        # the two-stage candidate's statistics go into the same rows, after the credibility ones
        n_stat = N_STAT + (N_TS if cfg.candidate == "two-stage" else 0)
        self.stats = np.zeros((cfg.credibility.n_segments, n_stat))
        self.gain = np.zeros(4)
        self._f = np.zeros((1, 4))
        self._x = np.zeros((4, 4))
        self._poles = np.zeros(4, dtype=np.complex128)
        self._init_observer()
        # cold cache: the design kernels compile in a second process while this one compiles
        # st_step (rip_env.jitcache.CompileHelper); nothing starts when they are cached
        with CompileHelper(
            (_lqr_kernel if cfg.design == "continuous" else _dare_eigen,)
            + ((_kalman_kernel,) if cfg.estimator == "kalman" else ()),
            "from agents.fixed_lqr import nominal_designs\n"
            f"nominal_designs({cfg.design!r}, {cfg.estimator == 'kalman'!r}, {self.control_dt!r})",
        ):
            compile_ahead(st_step, self._step_args(0.0, 0.0))
        self.nominal_gain = design_gain(self.sigma_nominal, self.l1, self.g, design=cfg.design, dt=self.control_dt)
        self.gain[:] = self.nominal_gain
        self._design_nominal_observer()
        # the kernels that begin_balance calls from Python: compiled (or loaded) now, not at the
        # catch inside a running loop (tests/test_no_midrun_compile.py)
        wrap(0.0)
        df2t_steady(self.estimator.fb.copy(), np.zeros(2), 0, 2)
        self._peers = []
        self._reset_one()

    def _initial_free(self) -> NDArray[np.int64]:
        if self.config.hold in ("first-window", "best-window"):
            return np.arange(6, dtype=np.int64)
        return self._free_held

    def _new_rls(self, theta: NDArray[np.float64], free: NDArray[np.int64]) -> RLS:
        c = self.config
        return RLS(theta, free=free, p0=c.p0, lambda0=c.lambda0, mu=c.mu, trace_max=c.trace_max)

    @property
    def task(self) -> str:
        """``config.task``: the task the episode starts in."""
        return self.config.task

    @property
    def plausible_ratio(self) -> float:
        return self.config.credibility.plausible_ratio

    # ------------------------------------------------------------------ episode state
    def _configure_sc(self, hanging: bool) -> None:
        """Configuration slots of the kernel's scalar array for the hanging or upright mode."""
        c = self.config
        sc = self.sc
        exc = c.hanging_excitation if hanging else c.excitation
        sc[S_L1], sc[S_G], sc[S_IMAX], sc[S_DT] = self.l1, self.g, self.i_max, self.dt
        sc[S_EXC_AMP], sc[S_RAMP] = exc.amplitude, exc.ramp_rate
        sc[S_TH1S], sc[S_TH1H], sc[S_TH2S], sc[S_TH2H] = (
            exc.theta1_soft, exc.theta1_hard, exc.theta2_soft, exc.theta2_hard,
        )
        sc[S_HANGING] = 1.0 if hanging else 0.0
        sc[S_REF2] = math.pi if hanging else 0.0
        sc[S_KP], sc[S_KD] = c.arm_pd
        sc[S_MU], sc[S_LAMINF], sc[S_TRACEMAX] = self.rls.mu, self.rls.lambda_inf, self.rls.trace_max
        sc[S_GATE_EVERY], sc[S_GATE_TOL] = self.gate.every, self.gate.tol
        sc[S_EWMA] = self.dt / 1.0
        sc[S_PRODUCTS] = 1.0 if c.regressor == "products" else 0.0
        sc[S_SIGNH] = self._sign_h
        sc[S_DELAY] = self.delay
        sc[S_RUNMIN] = round(self._fscale * c.coulomb_guard / self.control_dt) if self._sign_h else 0.0

    def _reset_one(self) -> None:
        c = self.config
        self._fscale = 1.0
        self._fb_upright = self._fb_upright_base
        self.rls = self._new_rls(self.prior, self._initial_free())
        self._held = c.hold == "model" or not c.fixed
        self._hold_se = math.inf  # σ1 standard error of the held values' window (hold="best-window")
        self._cand_rehold, self._cand_se = False, 0.0
        self.sc[:] = 0.0
        self._hanging = c.task == "hanging"
        self._configure_sc(self._hanging)
        self.estimator.reference = math.pi if self._hanging else 0.0
        self._regressor_filters(self._hanging)
        self.fb[:, 8:] = 0.0
        self.estimator.reset()
        self.gate.reset()
        self.stats[:] = 0.0
        self._seg_order: list[int] = [0]
        self._seg_index = 0
        self.gain[:] = self.nominal_gain
        self.sigma_design = self.sigma_nominal.copy()
        self.od[:] = self.nominal_od
        self.ox[:] = 0.0
        self._observer_on = self._kalman
        self._k = 0
        self._phase = "identify" if self._hanging else "balance"
        self._t_phase = 0.0
        self._d_design = c.nominal_extension
        self._d_tick = math.nan
        self._speed = 0.0
        self._emergency_done = False
        self._confirm = False
        self._confirm_reason = ""
        self._window_reason = ""
        self._retries = 0
        self._t_retry = -math.inf
        self._t_quiet = 0.0
        self._designed_moving = False
        self._d_ref = math.nan
        self._t_ref = 0.0
        self._t_last_design = 0.0
        self._last = (0.0, 0.0, 0.0)
        self.first_gain: NDArray[np.float64] | None = None
        self.last_verdict: Verdict | None = None
        self.events: list[dict[str, Any]] = []
        self._hist: dict[str, list[Any]] = {k: [] for k in _HIST_KEYS}
        self.n_redesigns = 0
        self._pending_start = c.start_estimation or self._hanging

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
        if self.config.nan_policy == "raise":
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
            self._start_estimation("downward identification" if self._hanging else "start")
        u = st_step(*self._step_args(th1, th2))
        self._k += 1
        if self._k % 10 == 0:
            self._supervise(d)
        if self._k % self.config.history_every == 0:
            self._record(u, d)
        return u

    def _step_args(self, th1: float, th2: float) -> tuple[Any, ...]:
        """``st_step``'s arguments for the readings θ1, θ2 [rad]."""
        r = self.rls
        g = self.gate
        est = self.estimator
        return (
            self.sc, self.fb, self.io, est.fb, est.es, est.io, est.xhat, self.gain, r.theta, r.p,
            r.free, self.phi, self.yv, r.scal, r.work, r.err, g.buf, g.st, g.now, self.dline,
            self.stats, th1, th2, self.od, self.ox, self._observer_band(),
        )

    # ------------------------------------------------------------------ hand-over (pipeline API)
    def track(self, observation: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
        """Run only the state estimator on one observation (obs_dim,); returns x̂ (4,) (a copy).

        For a pipeline in which another controller (a swing-up) drives the plant: calling this
        every sample keeps the velocity filters' history valid, so that ``enter_balance`` needs
        no filter restart. θ2 is taken from the current reference (π while hanging).
        """
        th1, th2, d, _ = self._measure(np.asarray(observation, dtype=np.float64).reshape(-1))
        est = self.estimator
        estimator_step(est.fb, est.es, est.io, th1, th2, self.sc[S_REF2], est.xhat)
        self.ox[OX_ACTIVE] = 0.0  # it missed the other controller's commands: restart it in band
        if not math.isfinite(self._d_ref):
            self._d_ref, self._t_ref = d, self.time
        return est.xhat.copy()

    def request_window(self, reason: str) -> None:
        """Open an estimation window as soon as the rules allow (in ``balance``, the pendulum
        quiet and ``settle_time`` after the last design), e.g. the commissioning's upright
        window; ``reason`` goes to ``events``."""
        self._confirm = True
        self._confirm_reason = reason

    def enter_balance(self, gain: ArrayLike, *, sigma: ArrayLike | None = None,
                      extension: float | None = None) -> None:
        """Bumpless switch into the upright balance phase with feedback gain ``gain`` (4,).

        For the hand-over from the hanging identification (this agent's ``"hanging"`` phase)
        or from an external swing-up controller at the catch. What happens:

        - θ2's reference becomes 0 (upright). The state estimator's unwrapped θ2 and its
          velocity filter are shifted by the same constant (the filters are linear, so their
          history stays valid: the velocity estimate is continuous across the switch);
        - the regressor filters and the delay line restart at the next sample (their hanging
          history holds products of the hanging angle; regressor (5) replaces (21));
        - the RLS keeps σ̂ (P and λ restart with the next window), the gate restarts, no window
          is open, the phase is ``"balance"``; the excitation is off;
        - ``sigma`` (6,) is the model behind ``gain`` (default: σ̂), ``extension`` [m] the
          length it was designed for (default: the last measured one): the extension trigger
          counts from there.

        Raises ``InvalidOptionError`` for a gain or σ that is not finite or of the wrong shape,
        or an extension outside [0, stroke] by more than ``EXTENSION_TOL`` (a reading within it
        is clipped).
        """
        f = np.asarray(gain, dtype=np.float64).reshape(-1)
        if f.shape != (4,) or not np.all(np.isfinite(f)):
            raise InvalidOptionError(f"gain: expected 4 finite numbers, found {gain!r}")
        model = _six("sigma", sigma, self.rls.theta)
        d = self._last[2] if extension is None else float(extension)
        # a measured extension travels as float32: full stroke reads 0.6000000238 m
        validate.real("extension", d, lo=-EXTENSION_TOL, hi=self.params.stroke + EXTENSION_TOL, unit="m")
        d = min(max(d, 0.0), self.params.stroke)
        sc = self.sc
        shift = sc[S_REF2]  # θ2 − 0 = (θ2 − ref) + ref
        est = self.estimator
        if est.es[E_INIT] != 0.0:
            # new deviation from upright, re-centred into [-π, π) (a swing-up may have turned
            # the pendulum over several times); the velocity filter's state gets the steady
            # state of the same constant offset added, which by linearity is the state it
            # would have had with that offset on its whole history
            delta = wrap(est.es[E_DEV2] + shift) - est.es[E_DEV2]
            est.es[E_DEV2] += delta
            z = est.fb.copy()
            z[:, 8:] = 0.0
            df2t_steady(z, np.array([0.0, delta]), 0, 2)
            est.fb[1, 8:] += z[1, 8:]
        sc[S_ESTIMATE] = 0.0
        sc[S_EXC_TARGET] = 0.0
        sc[S_EXC_CUR] = 0.0
        sc[S_STOPPED] = 0.0
        self._hanging = False
        self._regressor_filters(False)
        self._configure_sc(False)
        est.reference = 0.0
        sc[S_INIT] = 0.0  # the regressor bank restarts at steady state at the next sample
        sc[S_STEP] = 0.0
        self.gate.reset()
        self.gain[:] = f
        self.sigma_design = model.copy()
        self.ox[:] = 0.0  # the observer starts from the filters' estimate in band
        self._set_observer(model)
        self._d_design = d
        self._t_last_design = self.time
        self._pending_start = False
        self._retries = 0
        self._confirm = False  # no window opens by itself: the extension trigger (or the caller) opens one
        self._set_phase("balance")
        self.events.append({"t": self.time, "event": "enter balance", "reason": "hand-over",
                            "gain": f.tolist(), "sigma_hat": model.tolist()})

    # ------------------------------------------------------------------ supervision
    def _supervise(self, d: float) -> None:
        c = self.config
        t = self.time
        ph = self._phase
        if ph in ("balance", "settle") and not self._hanging and c.regressor == "products":
            self._rescale_filters()
        if abs(d - self._d_ref) > c.settle_band:
            self._d_ref, self._t_ref = d, t
        # extension speed over the last supervision tick, smoothed (time constant ≈ 50 ms)
        if math.isfinite(self._d_tick):
            v = abs(d - self._d_tick) / (10.0 * self.dt)
            self._speed += 0.2 * (v - self._speed)
        self._d_tick = d
        too_fast = self._speed > c.excite_speed_max
        if abs(self.estimator.xhat[2]) >= c.quiet_theta2:
            self._t_quiet = t
        # no window opens until the pendulum has stayed near upright (or hanging) for settle_time:
        # exciting a loop that is still recovering (e.g. from an emergency redesign) topples it
        quiet = t - self._t_quiet >= c.settle_time
        if ph == "balance" and not quiet:
            if abs(d - self._d_design) > c.extension_threshold:
                self.events.append({"t": t, "event": "trigger", "reason": f"extension moved {self._d_design:.3f} → {d:.3f} m"})
                self._retries = 0
                self._set_phase("settle")
        elif ph == "balance":
            reason, action = None, None
            if self._confirm and t - max(self._t_last_design, self._t_retry) >= c.settle_time:
                self._confirm = False
                reason, action = self._confirm_reason, "estimate"
            elif abs(d - self._d_design) > c.extension_threshold:
                reason, action = f"extension moved {self._d_design:.3f} → {d:.3f} m", "settle"
            elif self._designed_moving and t - self._t_ref >= c.settle_time:
                # the last design was made on a moving extension; refine it now that it rests
                self._designed_moving = False
                reason, action = "extension at rest after a design made while it moved", "estimate"
            elif c.error_threshold is not None and self.sc[S_Y2] > c.error_min_power and (
                self.sc[S_ERR2] > c.error_threshold * self.sc[S_Y2]
            ):
                reason, action = f"prediction error ratio {self.sc[S_ERR2] / self.sc[S_Y2]:.3g}", "estimate"
            elif c.retune_period is not None and t - self._t_last_design >= c.retune_period:
                reason, action = "periodic", "estimate"
            if reason is not None:
                self.events.append({"t": t, "event": "trigger", "reason": reason})
                if action == "settle":
                    self._retries = 0  # a new length: the next window excites in full again
                    self._set_phase("settle")
                else:
                    self._start_estimation(reason)
        elif ph == "settle":
            if not quiet:
                return
            if t - self._t_ref >= c.settle_time or (t - self._t_phase >= c.settle_max and not too_fast):
                self._start_estimation("extension settled" if t - self._t_ref >= c.settle_time else "settle timeout")
        elif ph in ("estimate", "identify"):
            if ph == "estimate" and too_fast:
                # a fast-moving extension makes the old gain and the estimate both stale, and the
                # excitation on top of that topples the pendulum: pause until it slows down
                self._stop_excitation()
                self.sc[S_ESTIMATE] = 0.0
                self._set_phase("settle")
                self.events.append({"t": t, "event": "window paused",
                                    "reason": f"extension moving at {self._speed:.3f} m/s"})
                return
            elapsed = t - self._t_phase
            self._advance_segment(elapsed)
            if self.sc[S_STOPPED] > 0.0:
                # the kernel latched the excitation off: an angle reached its hard bound
                self._end_estimation(False, "excitation stopped: an angle reached the excitation's hard bound")
                return
            if (
                c.auto_redesign and ph == "estimate" and not self._emergency_done
                and abs(self.estimator.xhat[2]) > c.emergency_theta2 and elapsed >= c.emergency_min_time
            ):
                # the old gain is visibly failing under the excitation: switch to the gain of the
                # current estimate now, if credible; otherwise stop exciting at once
                self._emergency_done = True
                ok, why = self._redesign_from_window(emergency=True)
                if ok:
                    # the pendulum is far out: no fade, the excitation is off from the next sample
                    self._stop_excitation()
                    self._end_estimation(True, f"emergency at |θ2| = {abs(self.estimator.xhat[2]):.3f} rad: {why}",
                                         emergency=True)
                    self._confirm = True
                    self._confirm_reason = _CONFIRM_EMERGENCY + (
                        f" at {c.retry_scale ** self._retries:g} × the excitation" if self._retries else "")
                    return
                self._stop_excitation()
                self.events.append({"t": t, "event": "emergency redesign refused", "reason": why})
                self._end_estimation(False, "emergency redesign refused, excitation stopped: " + why)
                return
            if c.auto_redesign and elapsed >= c.min_estimate_time and self.gate.converged:
                ok, why = self._redesign_from_window(emergency=False)
                if ok:
                    self._end_estimation(True, "gate converged, " + why)
                    return
                if why.startswith(_NOT_YET):
                    if not self._not_yet_logged:
                        self._not_yet_logged = True
                        self.events.append({"t": t, "event": "not yet credible", "reason": why})
                else:
                    self._stop_excitation()
                    self.events.append({"t": t, "event": "redesign refused", "reason": why})
                    self._end_estimation(False, "redesign refused, excitation stopped: " + why)
                    return
            if elapsed >= c.max_estimate_time and c.auto_redesign:
                self._end_estimation(False, "max_estimate_time reached without an accepted estimate")

    @property
    def encoder_steps(self) -> tuple[float, float]:
        """(q1, q2) [rad]: the smallest non-zero change of the θ1 and θ2 readings since the reset,
        kept by the kernel (one count of a quantized encoder; 0 for a reading that has not
        changed yet). The agent never reads the sensor settings."""
        return float(self.sc[S_Q1]), float(self.sc[S_Q2])

    def filter_scale(self) -> float:
        """The factor on the upright regressor's τf, τp (and ``coulomb_guard``) for the encoders
        seen so far: max(1, (q / q_ref)^(2/5)), q the larger of the two angle readings' smallest
        non-zero change (one count; measured by the kernel), q_ref = 2π / ``filter_reference_counts``.
        The quantization noise power of a G2-filtered column goes as q²/τ⁵ (Σh2², docs/agents.md),
        so this keeps it at the reference encoder's level. The factor in use (1 at first) until
        both readings have changed and have each stood still for ``QUANTIZED_SAMPLES`` samples
        (a reading that changes every sample is not quantized, or moves too fast for its
        smallest change to be one count); 1 with ``filter_reference_counts=None`` or with finer
        encoders than the reference."""
        ref = self.config.filter_reference_counts
        sc = self.sc
        q = max(sc[S_Q1], sc[S_Q2])
        if ref is None:
            return 1.0
        if sc[S_Q1] <= 0.0 or sc[S_Q2] <= 0.0 or min(sc[S_Z1], sc[S_Z2]) < QUANTIZED_SAMPLES:
            return self._fscale
        return max(1.0, (q * ref / (2.0 * math.pi)) ** 0.4)

    def _rescale_filters(self) -> None:
        """Restart the upright regressor bank with ``filter_scale()`` × its time constants when
        that differs from the factor in use by more than 5 % (called while no window is open;
        the kernel then skips the RLS, the gate and the statistics for 5τf while the bank's
        outputs settle)."""
        s = self.filter_scale()
        if abs(s - self._fscale) <= 0.05 * self._fscale:
            return
        c = self.config
        self._fscale = s
        # the closed-form coefficients: this runs inside the control loop (about 0.1 ms, where
        # scipy's bilinear transform takes about 9 ms for the bank: benchmarks/perf_agents.py)
        self._fb_upright = packed_bank(
            REG_KINDS, regressor_taus(s * c.tau_f, s * self._tau_p, c.tau_s), self.control_dt, closed_form=True)
        self._regressor_filters(False)
        self._configure_sc(False)
        self.sc[S_INIT] = 0.0  # the bank and the delay line restart at steady state
        self.sc[S_STEP] = 0.0
        self.sc[S_WARM] = math.ceil(5.0 * s * c.tau_f / self.control_dt)
        self.events.append({"t": self.time, "event": "filters",
                            "reason": f"encoder step {max(self.sc[S_Q1], self.sc[S_Q2]):.3g} rad: regressor "
                                      f"τf, τp × {s:.2f} ({s * c.tau_f:.3g} s, {s * self._tau_p:.3g} s)"})

    def _stop_excitation(self) -> None:
        """Excitation off from the next sample on (no fade: a refused or unsafe window)."""
        self.sc[S_EXC_TARGET] = 0.0
        self.sc[S_EXC_CUR] = 0.0
        self.sc[S_STOPPED] = 1.0

    def _advance_segment(self, elapsed: float) -> None:
        """Switch the statistics ring to a new row every ``segment_time`` of the window."""
        cred = self.config.credibility
        k = int(elapsed / cred.segment_time)
        if k == self._seg_index:
            return
        self._seg_index = k
        row = k % self.stats.shape[0]
        self.stats[row] = 0.0
        self.sc[S_SEG] = row
        self._seg_order.append(row)
        if len(self._seg_order) > self.stats.shape[0]:
            self._seg_order.pop(0)

    def _set_phase(self, ph: str) -> None:
        self._phase = ph
        self._t_phase = self.time

    def _start_estimation(self, reason: str) -> None:
        self.rls.reset(self.rls.theta)
        self.gate.reset()
        self.stats[:] = 0.0
        self._seg_order = [0]
        self._seg_index = 0
        sc = self.sc
        sc[S_SEG] = 0.0
        sc[S_STOPPED] = 0.0
        sc[S_ESTIMATE] = 1.0
        exc = self.config.hanging_excitation if self._hanging else self.config.excitation
        sc[S_EXC_AMP] = exc.amplitude * self.config.retry_scale ** self._retries
        sc[S_EXC_TARGET] = sc[S_EXC_AMP]
        sc[S_EXC_T] = 0.0
        self._d_est0 = self._d_ref
        self._emergency_done = False
        self._not_yet_logged = False
        self._window_reason = reason
        self._set_phase("identify" if self._hanging and self.first_gain is None else "estimate")
        self.events.append({"t": self.time, "event": "estimate", "reason": reason})

    def _end_estimation(self, success: bool, why: str, emergency: bool = False) -> None:
        c = self.config
        sc = self.sc
        sc[S_ESTIMATE] = 0.0
        sc[S_EXC_TARGET] = 0.0
        self._designed_moving = success and abs(self._d_ref - self._d_est0) > c.settle_band
        self._d_design = self._d_ref
        self._t_last_design = self.time
        if not success:
            # a refused estimate is no prior for the next window: back to the model in use;
            # retry later with a smaller excitation (the refusal may come from the excitation
            # toppling the old loop before the estimate was good)
            self.rls.theta[:] = self.sigma_design
            if self._retries < c.retries:
                self._retries += 1
                self._confirm = True
                self._confirm_reason = f"retry {self._retries} at {c.retry_scale ** self._retries:g} × the excitation"
                self._t_retry = self.time + c.retry_delay - c.settle_time
        elif emergency and c.emergency_backoff and self._window_reason.startswith(_CONFIRM_EMERGENCY):
            # the window confirming an emergency redesign ended in one too: the loop under the
            # new gain could not take the excitation either, so the next confirmation excites
            # less (as a retry), rather than in full again and again
            self._retries = min(self._retries + 1, c.retries)
        else:
            self._retries = 0
        if self._hanging and self.first_gain is None:
            if success:
                self.first_gain = self.gain.copy()
            self._set_phase("hanging")
        else:
            self._set_phase("balance")
        self.events.append({"t": self.time, "event": "redesign" if success else "window closed", "reason": why,
                            "gain": self.gain.tolist(), "sigma_hat": self.rls.theta.tolist()})
        if success and not emergency and self._held and self._cand_rehold:
            # hold="best-window": this window determined σ1 better than the held values' source
            self.events.append({"t": self.time, "event": "hold",
                                "reason": f"σ{[i + 1 for i in c.fixed]} held at this window's estimate (σ1 "
                                          f"standard error {self._cand_se:.3g} < {self._hold_se:.3g} A s²)",
                                "sigma_hat": self.rls.theta.tolist()})
            self._hold_se = self._cand_se
        if success and not emergency and not self._held:
            # the first window of this plant that converged and was accepted (an emergency
            # estimate is rushed): hold the fixed entries at its values from now on
            self._held = True
            self._hold_se = self._cand_se
            self.rls = self._new_rls(self.rls.theta.copy(), self._free_held)
            sc[S_MU], sc[S_LAMINF], sc[S_TRACEMAX] = self.rls.mu, self.rls.lambda_inf, self.rls.trace_max
            self.events.append({"t": self.time, "event": "hold",
                                "reason": f"σ{[i + 1 for i in c.fixed]} held at this window's estimate",
                                "sigma_hat": self.rls.theta.tolist()})
            # one more window with the fewer free parameters refines σ2, σ3 (section 7: holding
            # σ1, σ6 converges faster and with less noise than estimating all six)
            self._confirm = True
            self._confirm_reason = f"refine with σ{[i + 1 for i in c.fixed]} held"

    def plausible(self, sig: NDArray[np.float64]) -> tuple[bool, str]:
        """Whether σ̂ may be designed on at all (``agents.credibility.plausible``), and why not."""
        return plausible(sig, self.sigma_nominal, self.l1, self.plausible_ratio)

    def _design(self, sig: NDArray[np.float64]) -> tuple[NDArray[np.float64] | None, str]:
        """LQR gain on A(σ) (friction clipped at 0), verified stabilizing; (None, why) on failure."""
        s = sig.copy()
        s[3:] = np.maximum(s[3:], 0.0)
        a, b = linear_matrices(s, self.l1, self.g)
        if self.config.design == "continuous":
            # the kernel verifies the Riccati residual and that A(σ̂) − B F is stable
            status, _, _ = _lqr_kernel(a, b, Q_PAPER, R_PAPER, self._f, self._x, self._poles)
            if status != 0:
                return None, f"LQR on A(σ̂) failed (kernel status {status}: see agents.lqr._lqr_kernel)"
            return self._f[0].copy(), "ok"
        try:
            f = design_gain(s, self.l1, self.g, design="sampled", dt=self.dt)
        except ArithmeticError as e:
            return None, f"LQR on A(σ̂) failed: {e}"
        if not np.all(np.linalg.eigvals(a - b @ f.reshape(1, 4)).real < 0):
            return None, "the new gain does not stabilize A(σ̂)"
        return f, "ok"

    def try_redesign(self, sig: ArrayLike | None = None) -> tuple[bool, str]:
        """Redesign F from ``sig`` if plausible and stabilizing; returns (done, reason).

        No data check: for a model from elsewhere (the running estimate goes through the
        credibility checks of ``agents.credibility`` in the supervisor instead). Without ``sig``,
        σ̂ with the same checks as a window's redesign. The gain is unchanged when (False,
        reason) is returned.
        """
        if sig is None:
            return self._redesign_from_window(emergency=False)
        s = np.asarray(sig, dtype=np.float64).copy()
        ok, why = self.plausible(s)
        if not ok:
            return False, why
        f, why = self._design(s)
        if f is None:
            return False, why
        self._install(f, s)
        return True, "σ̂ plausible, closed loop stable"

    def _install(self, f: NDArray[np.float64], s: NDArray[np.float64]) -> None:
        self.gain[:] = f
        self.sigma_design = s.copy()
        self._set_observer(s)
        self.n_redesigns += 1

    def _redesign_from_window(self, emergency: bool) -> tuple[bool, str]:
        """Design on σ̂ and install the gain if σ̂ is credible on the window's data.

        A refusal whose reason starts with ``_NOT_YET`` means "wait for more data" (the window
        goes on); any other refusal is final for the window. In an emergency the halves need
        not agree (the old gain is failing; the estimate only has to beat the model in use).
        """
        cred = self.config.credibility
        n_recent = int(math.ceil(cred.recent_time / cred.segment_time)) + 1
        order = self._seg_order[-n_recent:]
        s = self._candidate(order, emergency)
        ok, why = self.plausible(s)
        if not ok:
            return False, why
        f, why = self._design(s)
        if f is None:
            return False, why
        verdict = assess(cred, s, f, self.sigma_design, self.gain, self.stats, order,
                         self.rls.free, self.l1, self.g, halves=not emergency)
        self.last_verdict = verdict
        if not verdict.ok:
            if verdict.reason.startswith(("half-window", "not enough")):
                return False, _NOT_YET + verdict.reason
            return False, verdict.reason
        self._install(f, s)
        self.rls.theta[:] = s
        return True, verdict.reason

    # ------------------------------------------------------------------ observer (feedback estimate)
    def _init_observer(self) -> None:
        """The observer's arrays (``_design_nominal_observer`` fills in the design).

        ``od``/``ox``: design and state arrays (``agents.observer``); ``nominal_od`` the design
        every episode starts with. With ``estimator="filter"`` they stay unused.
        """
        cfg = self.config
        self._kalman = cfg.estimator == "kalman"
        self._switch = float(cfg.observer.switch_angle)
        self._variances = cfg.observer.measurement_variances()
        self.nominal_od = np.zeros(N_OD)
        self.od = np.zeros(N_OD)
        self.ox = np.zeros(N_OX)
        self._od_new = np.zeros(N_OD)
        self._op = np.zeros((4, 4))
        self._opoles = np.zeros(4, dtype=np.complex128)
        self._observer_on = self._kalman

    def _design_nominal_observer(self) -> None:
        """``nominal_od`` and ``od``: the observer's design on ``sigma0`` (the nominal gain's model)."""
        if self._kalman:
            cfg = self.config
            self.nominal_od[:] = design_observer(self.sigma_nominal, self.l1, self.g, self.control_dt, cfg.observer).od
            self.od[:] = self.nominal_od

    def _observer_band(self) -> float:
        """The kernel's ``switch`` [rad]: the observer's band, 0 (the G1 filters) in a window,
        with ``estimator="filter"`` or after a failed observer design."""
        return self._switch if self._observer_on and self.sc[S_ESTIMATE] == 0.0 else 0.0

    def _set_observer(self, s: NDArray[np.float64]) -> None:
        """Redesign the observer on σ ``s`` (6,) (frictions clipped at 0, as the gain's design):
        called with every gain that goes into use. Should the design fail (it needs (Ad, C)
        detectable, true of every plausible σ), the G1 filters estimate until the next gain, and
        ``events`` says so; the gain is not refused for it."""
        if not self._kalman:
            return
        m = np.asarray(s, dtype=np.float64).copy()
        m[3:] = np.maximum(m[3:], 0.0)
        a, b = linear_matrices(m, self.l1, self.g)
        cfg = self.config.observer
        status, _ = _kalman_kernel(a, b, self.control_dt, float(cfg.input_noise), float(cfg.accel_noise),
                                   self._variances[0], self._variances[1], self._od_new, self._op, self._opoles)
        if status == 0:
            self.od[:] = self._od_new
            self._observer_on = True
            return
        self._observer_on = False
        self.ox[OX_ACTIVE] = 0.0
        self.events.append({"t": self.time, "event": "observer off",
                            "reason": f"observer design failed (kernel status {status}: agents.observer); G1 filters"})

    def _regressor_filters(self, hanging: bool) -> None:
        """Coefficients of the regressor bank for the hanging or the upright regressor, in place
        (the state is left alone: the caller restarts it)."""
        self.fb[:, :8] = (self._fb_hanging if hanging else self._fb_upright)[:, :8]

    def _candidate(self, order: list[int], emergency: bool) -> NDArray[np.float64]:
        """The model a window proposes (6,): the RLS σ̂, or with ``candidate="window-ls"`` the
        least-squares fit of the free entries on the window's recent samples (``order``, the
        fixed entries at σ̂'s values), which weighs them all alike where the RLS's rising λ
        leaves mostly the last second. An emergency keeps the RLS σ̂ (its window is short), and so
        does the hanging identification: with the upright settings there, its worst σ̂4, σ̂6
        errors on 20 held-out commissioning plants grew from 11 %, 3 % to 91 %, 41 %.

        With ``hold="best-window"`` and the two-stage candidate, a window with the fixed entries
        held proposes its all-free fit instead when that fit determines σ1 better (a smaller
        ``two_stage_sigma1_error``) than the window the held values come from; accepted, it
        becomes their source (``_end_estimation``). ``_cand_se`` is the σ1 standard error of
        the proposal's source (0 for one the rule cannot weigh: it is never replaced)."""
        self._cand_rehold = False
        self._cand_se = 0.0
        s = self.rls.theta.copy()
        if self.config.candidate == "rls" or emergency or self._hanging:
            return s
        if self.config.candidate == "two-stage" and len(order) >= 2:
            total = self.stats[order].sum(axis=0)
            noise = self._regressor_noise(total)
            if self.config.hold == "best-window" and self.config.fixed:
                se = two_stage_sigma1_error(total, self.l1, self.g, noise)
                if not self._held:
                    self._cand_se = se
                elif se < self._hold_se:
                    fit = two_stage_fit(total, s, np.arange(6, dtype=np.int64), self.l1, self.g, noise)
                    if fit is not None:
                        self._cand_rehold, self._cand_se = True, se
                        return fit
            fit = two_stage_fit(total, s, self.rls.free, self.l1, self.g, noise)
            if fit is not None:
                return fit
        fit = window_fit(self.stats, order, s, self.rls.free)
        return s if fit is None else fit

    def _regressor_noise(self, total: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """N·Σ_v of the two-stage Gram matrices for the samples summed in ``total`` (the arm row's
        and the pendulum row's counts; ``bias_compensation``), from the encoder steps seen in the
        data (``encoder_steps``); None when off or the regressor is the paper's."""
        if not self.config.bias_compensation or self.config.regressor != "products":
            return None
        q1, q2 = self.encoder_steps
        c = self.config
        tf, tp = self._fscale * c.tau_f, self._fscale * self._tau_p
        arm = two_stage_noise(float(total[TS_N_ARM]), q1, q2, tf, tp, self.control_dt, self.l1)[0]
        pendulum = two_stage_noise(float(total[ST_N]), q1, q2, tf, tp, self.control_dt, self.l1)[1]
        return arm, pendulum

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


_CONFIRM_EMERGENCY = "confirm the emergency redesign"
"""Reason (prefix) of the window that follows an emergency redesign."""
_NOT_YET = "not yet: "
"""Prefix of a refusal that only asks for more data (the window goes on)."""


def _six(name: str, value: ArrayLike | None, default: NDArray[np.float64]) -> NDArray[np.float64]:
    """``value`` as 6 finite floats (a copy), or a copy of ``default``."""
    if value is None:
        return np.asarray(default, dtype=np.float64).copy()
    try:
        out = np.asarray(value, dtype=np.float64).reshape(-1).copy()
    except (TypeError, ValueError):
        raise InvalidOptionError(f"{name}: expected 6 finite numbers, found {value!r}") from None
    if out.shape != (6,) or not np.all(np.isfinite(out)):
        raise InvalidOptionError(f"{name}: expected 6 finite numbers, found {value!r}")
    return out


_HIST_KEYS = ("t", "phase", "sigma_hat", "eig", "gain", "u", "excitation", "theta1", "theta2",
              "extension", "error_ratio", "forgetting", "trace")


def make(
    *, obs_mode: str, control_dt: float, params: PlantParams, task: str = "balance", **kwargs: Any
) -> PerEnvAgent:
    """Registry factory (``agents.registry``): ``task="swingup"`` gives the commissioning
    pipeline (``agents.pipeline``: hanging identification, swing-up, catch, this agent)."""
    if task == "swingup":
        from agents.pipeline import CommissioningPipeline

        return CommissioningPipeline(obs_mode=obs_mode, control_dt=control_dt, params=params, **kwargs)
    return SelfTuningLQR(obs_mode=obs_mode, control_dt=control_dt, params=params, task=task, **kwargs)
