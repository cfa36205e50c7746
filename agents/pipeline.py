"""The commissioning pipeline: hanging identification → swing-up → catch → self-tuning balance.

``make_agent("self-tuning", task="swingup")`` (or ``task="hanging"``) builds it. Told only the
nominal parameters, it meets a rig as the paper's experiment does (section 6, then 7):

1. ``identify``: the pendulum hangs; the self-tuning agent's hanging identification (regressor
   (21), an arm PD holding θ1 near 0 while the excitation runs, every σ free) estimates σ̂ of
   *this* plant, and the first upright gain is designed from it. The stage raises
   ``identified`` (a credible σ̂ and a stabilizing gain) or ``not_identified`` (the window closed
   without one: the identification starts again; the pendulum keeps hanging).
2. ``swing_up``: energy swing-up (``agents.swingup``) on the model from σ̂ at the measured
   extension (``model_coefficients``: σ̂ with the nominal extension's d-dependence); raises
   ``in_catch_region`` inside the catch window (angle and energy), tested every sample.
3. ``balance``: the self-tuning agent balances with the gain designed from σ̂ (``enter_balance``:
   a bumpless hand-over, the state estimate is the one the swing-up used), holds σ1 and σ6 at
   the values *identified hanging* and re-tunes σ2, σ3 when the extension changes. It raises
   ``missed`` when |θ2| exceeds ``miss_theta2``: swing up again, with the same model.

``phase`` is the active stage, and inside ``balance`` the self-tuning agent's own phase
(``balance``, ``settle``, ``estimate``). ``identified`` holds the hanging estimate (None before).
With ``upright_window`` the pipeline opens one upright estimation window once the pendulum has
balanced for ``upright_delay`` s after the first catch (commissioning); ``commissioned`` is
true once that window has closed.

One state estimate (the self-tuning agent's ``StateEstimator``) serves every stage, so no
switch restarts a velocity filter. The phase graph is data (``GRAPH``, ``agents.supervisor``),
printed in ``docs/agents.md``; only the supervisor switches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import PerEnvAgent, check_obs_mode
from agents.self_tuning import SelfTuningLQR
from agents.supervisor import PhaseGraph, Supervisor
from agents.swingup import EV_IN_CATCH_REGION, SwingUpConfig, SwingUpStage, model_coefficients
from agents import validate
from rip_env.errors import InvalidOptionError, InvalidParameterError
from rip_env.params import PlantParams

GRAPH = PhaseGraph(
    initial="identify",
    events={
        "identify": ("identified", "not_identified"),
        "swing_up": ("in_catch_region",),
        "balance": ("missed",),
    },
    transitions={
        ("identify", "identified"): "swing_up",
        ("identify", "not_identified"): "identify",
        ("swing_up", "in_catch_region"): "balance",
        ("balance", "missed"): "swing_up",
    },
)
"""The commissioning phase graph (module docstring; the table of ``docs/agents.md``)."""


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of the pipeline itself (the stages have their own configurations)."""

    miss_theta2: float = 0.8
    """|θ2| [rad] from upright beyond which the balance has missed (> the catch window)."""
    upright_window: bool = False
    """Open one upright estimation window after the first catch (commissioning)."""
    upright_delay: float = 2.0
    """Balance this long [s] after the catch before that window opens."""

    def __post_init__(self) -> None:
        validate.real("PipelineConfig.miss_theta2", self.miss_theta2, lo=0.0, hi=math.pi, unit="rad")
        validate.positive("PipelineConfig.upright_delay", self.upright_delay, "s")
        validate.boolean("PipelineConfig.upright_window", self.upright_window)


class CommissioningPipeline(PerEnvAgent):
    """Identification, swing-up, catch and self-tuning balance (module docstring).

    Parameters
    ----------
    obs_mode, control_dt, params
        As every agent; ``params`` is the nominal model the pipeline starts from.
    swing
        ``SwingUpConfig`` of the swing-up and its catch window.
    pipeline
        ``PipelineConfig``.
    task
        ``"swingup"`` or ``"hanging"``: the env starts hanging.
    **self_tuning
        Options of the self-tuning agent (``agents.self_tuning_config.SelfTuningConfig``
        fields); its task is ``"hanging"`` and it holds σ1, σ6 from the hanging estimate.
    """

    def __init__(
        self,
        *,
        obs_mode: str = "sensors",
        control_dt: float = 1e-3,
        params: PlantParams | None = None,
        swing: SwingUpConfig | None = None,
        pipeline: PipelineConfig | None = None,
        task: str = "swingup",
        **self_tuning: Any,
    ) -> None:
        self.obs_dim = check_obs_mode(obs_mode)
        self.obs_mode = obs_mode
        if task not in ("swingup", "hanging"):
            raise InvalidOptionError(f"task: expected 'swingup' or 'hanging' (the pipeline starts hanging), found {task!r}")
        if params is not None and not isinstance(params, PlantParams):
            raise InvalidOptionError(f"params: expected a PlantParams, found {params!r}")
        self.params = params if params is not None else PlantParams()
        self.task = task
        self.control_dt = float(control_dt)
        self.swing_config = swing if swing is not None else SwingUpConfig()
        if not isinstance(self.swing_config, SwingUpConfig):
            raise InvalidOptionError(f"swing: expected a SwingUpConfig, found {swing!r}")
        self.config = pipeline if pipeline is not None else PipelineConfig()
        if not isinstance(self.config, PipelineConfig):
            raise InvalidOptionError(f"pipeline: expected a PipelineConfig, found {pipeline!r}")
        if not self.config.miss_theta2 > self.swing_config.catch_theta2:
            raise InvalidOptionError(
                "hysteresis: expected pipeline.miss_theta2 > swing.catch_theta2, found "
                f"{self.config.miss_theta2!r} <= {self.swing_config.catch_theta2!r}"
            )
        if "task" in self_tuning:
            raise InvalidOptionError("task: the pipeline's self-tuning stage always starts hanging")
        self.tuner = SelfTuningLQR(obs_mode=obs_mode, control_dt=control_dt, params=self.params,
                                   task="hanging", **self_tuning)
        # the swing-up stage is built from the hanging estimate inside the running loop; one on
        # the nominal model now compiles (or loads) its kernel before (tests/test_no_midrun_compile.py)
        SwingUpStage(model_coefficients(self.params, self.tuner.sigma_nominal, 0.0), self.params.current_max,
                     self.swing_config)
        self.supervisor = Supervisor(GRAPH)
        self._peers = []
        self._reset_one()

    # ------------------------------------------------------------------ episode state
    def _reset_one(self) -> None:
        self.tuner._reset_one()
        self.supervisor.reset()
        self.swing: SwingUpStage | None = None
        self.identified: NDArray[np.float64] | None = None
        """The hanging estimate σ̂ (6,) of this plant, once identified."""
        self.identified_extension = math.nan
        self._k = 0
        self._t_enter = 0.0
        self._t_catch: float | None = None
        self._window_requested = False
        self._window_events = 0
        self._events_seen = 0
        self._t_window = 0.0
        self.commissioned = False
        self.durations: dict[str, float] = {}

    @property
    def time(self) -> float:
        """Agent time since the episode start [s]."""
        return self._k * self.control_dt

    @property
    def stage(self) -> str:
        """The active stage of ``GRAPH``."""
        return self.supervisor.stage

    @property
    def phase(self) -> str:
        """The active stage, and inside ``balance`` the self-tuning agent's phase."""
        st = self.supervisor.stage
        return self.tuner.phase if st == "balance" else st

    @property
    def sigma_hat(self) -> NDArray[np.float64]:
        """The self-tuning agent's σ̂ (6,)."""
        return self.tuner.sigma_hat

    @property
    def gain(self) -> NDArray[np.float64]:
        """The balance gain F (4,) in use (the nominal one before the identification)."""
        return self.tuner.gain

    @property
    def events(self) -> list[tuple[float, str, str, str]]:
        """The supervisor's log: (time [s], stage, event, next stage)."""
        return self.supervisor.log

    # ------------------------------------------------------------------ per sample
    def _step_one(self, o: NDArray[np.float64]) -> float:
        self._k += 1
        stage = self.supervisor.stage
        if stage == "swing_up":
            th1, th2, d, _ = self.tuner._measure(o)
            swing = self.swing
            assert swing is not None  # built on "identified"; not user input
            u = swing.step(self.tuner.estimator, th1, th2, d)
            if swing.event == EV_IN_CATCH_REGION:
                self._switch("in_catch_region", d)
            return u
        u = self.tuner._step_one(o)
        if stage == "identify":
            if self.tuner.phase == "hanging":
                self._identification_done()
        elif abs(self.tuner.estimator.xhat[2]) > self.config.miss_theta2:
            self._switch("missed", self.tuner._last[2])
        elif self.config.upright_window and not self.commissioned:
            self._commissioning_window()
        return u

    def _identification_done(self) -> None:
        t = self.time
        tuner = self.tuner
        d = tuner._last[2]
        why = ""
        if tuner.first_gain is not None:
            s = tuner.sigma_hat
            try:
                model = model_coefficients(self.params, s, min(max(d, 0.0), self.params.stroke))
            except InvalidParameterError as e:
                why = str(e)
            else:
                self.identified = s
                self.identified_extension = d
                self.swing = SwingUpStage(model, self.params.current_max, self.swing_config)
                # the estimator's θ2 reference becomes upright for the swing-up and the balance
                tuner.enter_balance(tuner.first_gain, sigma=s, extension=d)
                self.durations["identify"] = t
                self._switch("identified", d)
                return
        else:
            why = "the identification window closed without a credible estimate"
        tuner.events.append({"t": t, "event": "identification repeated", "reason": why})
        self._switch("not_identified", d)
        tuner._start_estimation("hanging identification, again")

    def _switch(self, event: str, d: float) -> None:
        t = self.time
        target = self.supervisor.raise_event(t, event)
        if target == "balance":
            # re-centre θ2 (the swing-up may have turned the pendulum over) and start the
            # balance with the gain in use; the extension trigger counts from here
            self.tuner.enter_balance(self.tuner.gain, sigma=self.tuner.sigma_design, extension=d)
            if self._t_catch is None:
                self._t_catch = t
                self.durations["swing_up"] = t - self.durations.get("identify", 0.0)
        elif target == "swing_up" and self.swing is not None:
            self.swing.reset()
        self._t_enter = t

    def _commissioning_window(self) -> None:
        tuner = self.tuner
        t = self.time
        if not self._window_requested:
            if tuner.phase == "balance" and t - self._t_enter >= self.config.upright_delay:
                self._window_requested = True
                self._window_events = len(tuner.events)
                self._t_window = t
                tuner.request_window("commissioning: upright window")
            return
        n = len(tuner.events)
        if n != self._events_seen:
            self._events_seen = n
            closed = any(e["event"] in ("redesign", "window closed") for e in tuner.events[self._window_events:])
            if closed:
                self.commissioned = True
                self.durations["upright_window"] = t - self._t_window

    # ------------------------------------------------------------------ results
    def summary(self) -> dict[str, Any]:
        """What commissioning identified (the fields of ``agents.rig.Rig``)."""
        tuner = self.tuner
        if self.identified is None:
            raise InvalidOptionError("summary: expected an identified plant, found none (the pipeline has not identified it)")
        windows = [e for e in tuner.events if e["event"] in ("redesign", "window closed")]
        upright = [e for e in tuner.events[self._window_events:] if e["event"] == "redesign"]
        sig_up = np.asarray(upright[-1]["sigma_hat"]) if upright else None
        estimates = np.array([e["sigma_hat"] for e in windows]) if windows else np.zeros((0, 6))
        spread = (np.ptp(estimates, axis=0) / np.maximum(np.abs(estimates).mean(axis=0), 1e-12)).tolist() \
            if len(estimates) > 1 else None
        verdict = tuner.last_verdict
        fit: dict[str, Any] = {
            "windows": [{"t": e["t"], "event": e["event"], "reason": e["reason"], "sigma_hat": e["sigma_hat"]}
                        for e in windows],
            "relative_spread": spread,
            "last_verdict": None if verdict is None else {"ok": bool(verdict.ok), "reason": verdict.reason},
        }
        # frictions that came out negative are clipped at 0, as the gain's design does (a
        # negative friction is not physical); fit.windows keeps the raw estimates
        def model(s: NDArray[np.float64]) -> list[float]:
            out = np.asarray(s, dtype=np.float64).copy()
            out[3:] = np.maximum(out[3:], 0.0)
            return out.tolist()

        return {
            "sigma": model(sig_up if sig_up is not None else self.identified),
            "extension": float(tuner._d_design),
            "sigma_hanging": model(self.identified),
            "sigma_upright": None if sig_up is None else model(sig_up),
            "fixed": list(tuner.fixed),
            "gain": tuner.gain.tolist(),
            "fit": fit,
            "durations": dict(self.durations),
        }


def make(*, obs_mode: str, control_dt: float, params: PlantParams, **kwargs: Any) -> CommissioningPipeline:
    """Registry factory (``make_agent("self-tuning", task="swingup")`` lands here)."""
    return CommissioningPipeline(obs_mode=obs_mode, control_dt=control_dt, params=params, **kwargs)
