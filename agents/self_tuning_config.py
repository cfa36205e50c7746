"""``SelfTuningConfig``: every setting of ``agents.self_tuning.SelfTuningLQR``, validated once.

A frozen dataclass: every field is checked in ``__post_init__`` (type, range, consistency),
so that a bad setting fails when the agent is built with an ``InvalidOptionError`` naming the
field, what was expected and what was found, never at sample 9 on hardware. The agent's
keyword constructor builds one from its keyword arguments (``SelfTuningLQR(tau_f=0.02)`` is
``SelfTuningLQR(config=SelfTuningConfig(tau_f=0.02))``); settings that depend on the plant
(``nominal_extension`` against the stroke) are checked by the agent against its ``params``.

Nested configurations: ``excitation`` and ``hanging_excitation`` (``agents.excitation``),
``credibility`` (``agents.credibility``), ``observer`` (``agents.observer``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from agents import validate as v
from agents.credibility import CredibilityConfig
from agents.excitation import ExcitationConfig
from agents.observer import ESTIMATORS, ObserverConfig
from rip_env.errors import InvalidOptionError

TASKS = ("balance", "hanging")
HOLDS = ("model", "first-window", "best-window")
REGRESSORS = ("paper", "products")
DESIGNS = ("continuous", "sampled")
CANDIDATES = ("rls", "window-ls", "two-stage")
COULOMB_SIGNS = ("auto", "fast", "centred")
NAN_POLICIES = ("raise", "hold")


def _hanging_excitation() -> ExcitationConfig:
    return ExcitationConfig(amplitude=2.0, theta2_soft=0.8, theta2_hard=1.4, theta1_soft=1.0, theta1_hard=2.0)


@dataclass(frozen=True)
class SelfTuningConfig:
    """Settings of the self-tuning agent (units in the field docs; ``SelfTuningLQR`` for the rules)."""

    task: str = "balance"
    """``"balance"`` (start upright) or ``"hanging"`` (start with the downward identification)."""
    fixed: tuple[int, ...] = (0, 5)
    """Indices of σ held fixed in the upright windows (default σ1, σ6, section 7); () frees all."""
    hold: str = "best-window"
    """Where the fixed entries' values come from. ``"first-window"``: the first estimation window
    of the episode (the hanging identification, or the first upright window) estimates all six;
    the later windows hold the fixed entries at that window's estimate, i.e. at values
    identified on *this* plant. ``"best-window"`` (default): as ``"first-window"``, and every
    later accepted window with the fixed entries held also fits all six on its recent samples;
    when that fit's standard error of σ1 (``agents.self_tuning.two_stage_sigma1_error``) is
    smaller than that of the window the held values come from, the window proposes the all-free
    fit and, accepted, becomes their source (σ1 and σ6 do not change with the extension; σ̂3's
    error is about 6.5 × the held σ1's, docs/agents.md). Only with ``candidate="two-stage"``
    (otherwise as ``"first-window"``); a hanging identification's values are never replaced.
    ``"model"``: they are held at the model the agent was built with (``sigma0``) from the
    start; right when ``sigma0`` was identified on this plant (e.g. the hanging estimate handed
    over by a pipeline), wrong when it is the nominal model of a plant that differs (issue 11)."""
    tau_f: float = 0.03
    """Regressor filter time constant τf [s] (Table 3: 0.01-0.03)."""
    pendulum_tau_f: float | None = 0.06
    """Filter time constant τp of the pendulum row of the "products" regressor [s]; None: τf.
    That row's output is 0, so it may have a filter of its own (``agents.self_tuning.
    regressor_taus``); a slower one takes the encoder-quantization noise out of its θ̈2 column,
    which otherwise shrinks σ̂2, σ̂3 and σ̂5 together (docs/agents.md, issue 11). Not used by the
    "paper" regressor, whose pendulum row is made of products of the τf-filtered signals."""
    filter_reference_counts: int | None = 4096
    """Encoder counts per revolution that ``tau_f``, ``pendulum_tau_f`` and ``coulomb_guard`` are
    set for (the env's default encoders). With coarser encoders, measured from the data (the
    smallest change of each reading), the upright regressor's time constants are scaled by
    (q / q_ref)^(2/5) (``SelfTuningLQR.filter_scale``), the bank restarted while no window is
    open; None: never scaled. Only with ``regressor="products"``; the hanging identification
    keeps its filters."""
    tau_v: float = 3e-3
    """Velocity filter time constant of the feedback state [s] (the G1 filters of
    ``agents.state_estimator``: the estimator with ``estimator="filter"``, and away from upright
    and during estimation windows with ``estimator="kalman"``)."""
    estimator: str = "kalman"
    """Feedback state estimate: ``"kalman"`` (the steady-state Kalman observer of
    ``agents.observer`` on the model behind the gain in use, redesigned with every gain) or
    ``"filter"`` (the G1 velocity filters alone, the estimator before the observer). The
    regressor keeps its own filters either way."""
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    """Noise model and switching angle of the observer (``estimator="kalman"``)."""
    regressor: str = "products"
    """``"products"`` or ``"paper"`` (``agents.self_tuning.build_regressor``)."""
    tau_s: float = 1e-3
    """Time constant of the fast derivative filters inside the product terms [s]."""
    coulomb_sign: str = "auto"
    """How the "products" regressor's Coulomb column takes sgn θ̇1: ``"auto"`` (the default) is
    ``"centred"`` with the "products" regressor and ``"fast"`` with the "paper" one. ``"fast"``: the sign of the
    fast (τs) velocity, the last non-zero sign held while the encoder does not move (it lags at
    every velocity reversal until the arm has moved back by one count). ``"centred"``: the sign
    of θ1(t + h) − θ1(t − h) with h = ``coulomb_half_width`` (0 where equal), for which the whole
    regressor is delayed by h (the RLS and the credibility statistics see the instant k − h);
    at a reversal it changes sign within about one count's worth of the arm's travel (docs/
    agents.md, "σ̂2, σ̂3 on the upright start"). Only with ``regressor="products"``."""
    coulomb_half_width: float = 0.01
    """h of ``coulomb_sign="centred"`` [s] (rounded to samples, at least 3τs/T + 1)."""
    coulomb_guard: float = 0.09
    """With ``coulomb_sign="centred"``: the two-stage candidate's arm-row fit takes only the
    samples whose centred sgn θ̇1 has kept its (non-zero) value for at least this long [s]
    (rounded to samples; 0: every sample, the agent before this option). Where the arm rests or
    reverses, the Coulomb term is not σ6·sgn θ̇1 (a resting arm's friction takes any value in
    [−σ6, σ6]; the sign lags at a reversal), and the regressor's τf filters carry that error
    for a few τf. The default, 3τf of the default τf, was picked on the tuning family
    (``benchmarks/mismatch.py --variants guard30,…,guard200``; docs/agents.md)."""
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)
    """Excitation of the upright windows."""
    hanging_excitation: ExcitationConfig = field(default_factory=_hanging_excitation)
    """Excitation of the hanging identification (wider angle bounds)."""
    candidate: str = "two-stage"
    """The model a converged window proposes (default ``"two-stage"``, below): ``"window-ls"`` (least squares on the window's
    recent samples, from the credibility statistics; ``agents.self_tuning.SelfTuningLQR.
    _candidate``) or ``"rls"`` (the RLS σ̂ (16)-(19) as it stands, mostly the window's last
    second), or ``"two-stage"`` (the window's recent samples in two stages: the pendulum's
    equation with its acceleration as the output for σ3/σ2 and σ5/σ2, then the arm's equation with
    θ̈2 eliminated for the scale; ``agents.self_tuning.two_stage_fit``; with the "products"
    regressor, else as "window-ls"). An emergency redesign always takes the RLS σ̂."""
    bias_compensation: bool = False
    """Bias-compensated least squares in the two-stage candidate (``agents.bias_compensation``):
    subtract the encoder-quantization noise's share N·Σ_v (white, q²/12 per sample, through the
    G1, G2 filters) from the Gram matrices before solving, q per encoder the smallest non-zero
    change of its reading seen (one count; about 0 with noise-free sensors). Only with
    ``candidate="two-stage"`` and the "products" regressor."""
    p0: float = 1e2
    """Initial RLS covariance p0·I at each window."""
    lambda0: float = 0.98
    """Initial forgetting factor λ(0) of a window, in (0, 1]."""
    mu: float = 2e-3
    """Forgetting recursion constant μ of (19), in (0, 1]."""
    trace_max: float | None = None
    """Cap on tr P (None: 10·nf·p0)."""
    gate_window: int = 1000
    """Eigenvalue gate window [samples]."""
    gate_every: int = 10
    """Evaluate the eigenvalues every this many samples."""
    gate_tol: float = 0.02
    """Relative eigenvalue tolerance of the gate, in (0, 1)."""
    min_estimate_time: float = 2.0
    """Shortest estimation window [s]."""
    max_estimate_time: float = 20.0
    """Longest estimation window [s]."""
    extension_threshold: float = 0.03
    """Extension change since the last design that triggers a re-tuning [m]."""
    nominal_extension: float = 0.0
    """Extension at which ``sigma0`` holds [m] (checked against the plant's stroke)."""
    excite_speed_max: float = 0.1
    """No window opens or stays open while the extension moves faster than this [m/s]."""
    emergency_theta2: float = 0.10
    """|θ2| [rad] in a window from which the running estimate's gain is installed at once."""
    quiet_theta2: float = 0.05
    """No window opens before |θ2| has stayed below this [rad] for ``settle_time``."""
    emergency_min_time: float = 0.5
    """Earliest time in a window for the emergency rule [s]."""
    settle_band: float = 2e-3
    """The extension is at rest while it stays within this band [m]."""
    settle_time: float = 0.3
    """... for this long [s]."""
    settle_max: float = 1.0
    """Longest wait for the extension to settle before a window opens anyway [s]."""
    error_threshold: float | None = None
    """Prediction-error trigger (relative), or None (off)."""
    error_min_power: float = 0.05
    """Filtered current power below which the prediction-error trigger stays quiet [A²]."""
    retune_period: float | None = None
    """Periodic re-tuning [s], or None."""
    retries: int = 2
    """Windows retried after a refused or stopped one (each at ``retry_scale`` × the previous
    excitation amplitude), before the agent keeps its gain until the next trigger."""
    retry_scale: float = 0.5
    """Excitation amplitude factor per retry, in (0, 1]."""
    emergency_backoff: bool = True
    """A window confirming an emergency redesign that itself ends in an emergency redesign counts
    as a retry: the next confirmation excites at ``retry_scale`` × the previous amplitude (down to
    ``retry_scale ** retries``); an accepted converged window restores the full amplitude. False:
    every confirmation excites in full (a plant on which the full excitation drives |θ2| past
    ``emergency_theta2`` under any gain then never closes a window normally)."""
    retry_delay: float = 1.0
    """Wait after a refused or stopped window before the retry [s]."""
    start_estimation: bool = False
    """Open an estimation window at the first sample (section 5's experiment)."""
    auto_redesign: bool = True
    """Redesign on convergence; False keeps estimating (Table 3's fixed-length run)."""
    design: str = "continuous"
    """``"continuous"`` (the compiled Hamiltonian redesign) or ``"sampled"``."""
    arm_pd: tuple[float, float] = (10.0, 1.5)
    """(kp A/rad, kd A s/rad) of the arm loop in the hanging identification."""
    nan_policy: str = "raise"
    """``"raise"`` or ``"hold"`` for non-finite observations."""
    history_every: int = 10
    """Record the history every this many samples."""
    credibility: CredibilityConfig = field(default_factory=CredibilityConfig)
    """When a candidate model may be designed on (``agents.credibility``)."""

    def __post_init__(self) -> None:
        v.choice("task", self.task, TASKS)
        v.choice("hold", self.hold, HOLDS)
        v.choice("regressor", self.regressor, REGRESSORS)
        v.choice("design", self.design, DESIGNS)
        v.choice("candidate", self.candidate, CANDIDATES)
        v.choice("coulomb_sign", self.coulomb_sign, COULOMB_SIGNS)
        if self.coulomb_sign == "auto":
            object.__setattr__(self, "coulomb_sign", "centred" if self.regressor == "products" else "fast")
        if self.coulomb_sign == "centred" and self.regressor != "products":
            raise InvalidOptionError(
                f"coulomb_sign: expected 'fast' with regressor={self.regressor!r} (the centred sign is "
                f"a channel of the 'products' regressor), found {self.coulomb_sign!r}"
            )
        v.choice("nan_policy", self.nan_policy, NAN_POLICIES)
        v.choice("estimator", self.estimator, ESTIMATORS)
        try:
            fixed = tuple(self.fixed)
        except TypeError:
            raise InvalidOptionError(f"fixed: expected a tuple of indices in [0, 5], found {self.fixed!r}") from None
        if (
            any(isinstance(i, bool) or not isinstance(i, int) or not 0 <= i <= 5 for i in fixed)
            or len(set(fixed)) != len(fixed) or len(fixed) >= 6
        ):
            raise InvalidOptionError(
                f"fixed: expected distinct indices in [0, 5], not all of them, found {self.fixed!r}"
            )
        object.__setattr__(self, "fixed", tuple(sorted(fixed)))
        for name in ("tau_f", "tau_v", "tau_s", "p0", "min_estimate_time", "max_estimate_time",
                     "extension_threshold", "excite_speed_max", "coulomb_half_width", "emergency_theta2", "quiet_theta2", "settle_band",
                     "settle_time", "settle_max"):
            v.positive(name, getattr(self, name))
        for name in ("emergency_min_time", "error_min_power", "nominal_extension", "coulomb_guard"):
            v.non_negative(name, getattr(self, name))
        v.real("lambda0", self.lambda0, lo=0.0, hi=1.0, lo_open=True)
        v.real("mu", self.mu, lo=0.0, hi=1.0, lo_open=True)
        v.real("gate_tol", self.gate_tol, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        v.optional_positive("trace_max", self.trace_max)
        v.optional_positive("pendulum_tau_f", self.pendulum_tau_f, "s")
        if self.filter_reference_counts is not None:
            v.integer("filter_reference_counts", self.filter_reference_counts, lo=2)
        v.optional_positive("error_threshold", self.error_threshold)
        v.optional_positive("retune_period", self.retune_period, "s")
        v.integer("gate_every", self.gate_every, lo=1)
        v.integer("gate_window", self.gate_window, lo=2 * self.gate_every)
        v.integer("history_every", self.history_every, lo=1)
        v.integer("retries", self.retries, lo=0)
        v.real("retry_scale", self.retry_scale, lo=0.0, hi=1.0, lo_open=True)
        v.positive("retry_delay", self.retry_delay, "s")
        v.boolean("start_estimation", self.start_estimation)
        v.boolean("auto_redesign", self.auto_redesign)
        v.boolean("emergency_backoff", self.emergency_backoff)
        v.boolean("bias_compensation", self.bias_compensation)
        if self.bias_compensation and (self.candidate != "two-stage" or self.regressor != "products"):
            raise InvalidOptionError(
                "bias_compensation: expected candidate='two-stage' and regressor='products' (it corrects the "
                f"two-stage fit), found candidate={self.candidate!r}, regressor={self.regressor!r}"
            )
        if self.min_estimate_time > self.max_estimate_time:
            raise InvalidOptionError(
                f"min_estimate_time: expected <= max_estimate_time = {self.max_estimate_time!r} s, "
                f"found {self.min_estimate_time!r}"
            )
        try:
            kp, kd = self.arm_pd
        except (TypeError, ValueError):
            raise InvalidOptionError(f"arm_pd: expected (kp, kd), two numbers >= 0, found {self.arm_pd!r}") from None
        v.non_negative("arm_pd[0] (kp)", kp)
        v.non_negative("arm_pd[1] (kd)", kd)
        object.__setattr__(self, "arm_pd", (float(kp), float(kd)))
        v.instance("excitation", self.excitation, ExcitationConfig)
        v.instance("hanging_excitation", self.hanging_excitation, ExcitationConfig)
        v.instance("credibility", self.credibility, CredibilityConfig)
        v.instance("observer", self.observer, ObserverConfig)

    @classmethod
    def from_kwargs(cls, base: SelfTuningConfig | None = None, **kwargs: Any) -> SelfTuningConfig:
        """``base`` (default: the defaults) with ``kwargs`` replaced; unknown names are an error.

        ``plausible_ratio`` (a field of ``CredibilityConfig``) is accepted here too, for the
        callers of the keyword constructor from before the credibility checks.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        cred_known = {f.name for f in dataclasses.fields(CredibilityConfig)}
        cred = {k: kwargs.pop(k) for k in list(kwargs) if k not in known and k in cred_known}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise InvalidOptionError(
                f"SelfTuningLQR: unknown option(s) {unknown}; expected some of {sorted(known | cred_known)}"
            )
        for name in ("excitation", "hanging_excitation", "credibility", "observer"):
            if name in kwargs and kwargs[name] is None:
                del kwargs[name]
        cfg = base if base is not None else cls()
        if cred:
            kwargs["credibility"] = dataclasses.replace(kwargs.get("credibility", cfg.credibility), **cred)
        return dataclasses.replace(cfg, **kwargs)
