"""``SwingUpFixedLQR`` (registry name ``"swingup-fixed-lqr"``): energy swing-up, catch, and a
fixed LQR designed from the nominal parameters, with a fall-back to swinging up after a miss.

Two stages share one state estimate (``agents.state_estimator``, upright reference, so a switch
restarts no filter):

- ``swing_up``: ``agents.swingup.SwingUpStage`` (energy pumping with arm centring); raises
  ``in_catch_region`` when x̂ is inside the catch region;
- ``balance``: ``agents.balance_stage.BalanceStage`` (u = −F x̂, F the LQR of Table 2's
  weights on the nominal σ at ``design_extension``: ``agents.fixed_lqr.design_gain``); raises
  ``missed`` when |θ2| > miss_theta2. Near upright x̂ is the Kalman observer's
  (``agents.observer``, on the same σ; ``estimator="kalman"``, default) or the G1 filters'
  (``estimator="filter"``).

The phase graph is data (``TRANSITIONS``), checked when the agent is built, and this class
alone decides the phase. Hysteresis: the catch window (|θ2| ≤ catch_theta2, default 0.25 rad)
lies strictly inside the miss limit (default 0.8 rad), so a pendulum caught near the window's
edge does not flip back at once. The stage's command of the sample that raises an event is
applied; the next stage runs from the next sample.

It works from any start: hanging (``task="swingup"`` or ``"hanging"``) it swings up; upright
(``task="balance"``) its first sample is inside the catch region.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents.balance_stage import BalanceConfig, BalanceStage
from agents.base import AngleReader, PerEnvAgent, check_obs_mode
from agents.fixed_lqr import design_gain
from agents.observer import ObserverConfig, check_estimator, design_observer
from agents.state_estimator import StateEstimator
from agents.supervisor import PhaseGraph
from agents.swingup import EV_NONE, EVENT_NAMES, SwingUpConfig, SwingUpStage, model_coefficients
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams, sigma

PHASES = ("swing_up", "balance")
"""The stages, in the order of their codes."""
TRANSITIONS: dict[tuple[str, str], str] = {
    ("swing_up", "in_catch_region"): "balance",
    ("balance", "missed"): "swing_up",
}
"""(phase, event) → next phase; the table of ``docs/agents.md``."""
START = "swing_up"
GRAPH = PhaseGraph(START, {"swing_up": ("in_catch_region",), "balance": ("missed",)}, TRANSITIONS)
"""The phase graph, checked when the module is imported (``agents.supervisor``)."""


class SwingUpFixedLQR(AngleReader, PerEnvAgent):
    """Swing-up, catch, fixed-gain balance, fall-back (module docstring).

    Parameters
    ----------
    obs_mode
        ``"state"`` or ``"sensors"`` (only the measured angles and extension are used).
    control_dt
        Control period [s].
    params
        Nominal plant: the model of the swing-up (unless ``model``), l1, g, i_max, and the
        LQR design (unless ``gain``).
    swing
        ``SwingUpConfig`` of the swing-up stage and its catch region.
    balance
        ``BalanceConfig`` of the balance stage (its miss limit).
    model
        The swing-up's model coefficients (``agents.swingup.model_coefficients`` layout);
        default the nominal ``model_coefficients(params)``.
    gain
        F (4,) of the balance stage; default the LQR of ``sigma(params, design_extension)``.
    design_extension
        Extension [m] of the nominal LQR design, in [0, stroke]; default 0 (as ``fixed-lqr``).
    tau_v
        Velocity filter time constant [s] of the shared estimator.
    nan_policy
        ``"raise"`` (default) or ``"hold"`` (reuse the last finite angles; the observer skips
        its correction).
    estimator
        ``"kalman"`` (default): the balance stage's x̂ near upright from the Kalman observer
        designed on ``sigma(params, design_extension)`` (also with a given ``gain``);
        ``"filter"``: the G1 velocity filters only.
    observer
        ``ObserverConfig``; default ``ObserverConfig()``.
    task
        The env's task (``"swingup"``, ``"hanging"`` or ``"balance"``): accepted so that the
        pipeline agents and this baseline take the same arguments; it changes nothing (the
        agent starts in ``swing_up`` and an upright start is caught at the first sample).
    """

    def __init__(
        self,
        *,
        obs_mode: str = "sensors",
        control_dt: float = 1e-3,
        params: PlantParams | None = None,
        swing: SwingUpConfig | None = None,
        balance: BalanceConfig | None = None,
        model: ArrayLike | None = None,
        gain: ArrayLike | None = None,
        design_extension: float = 0.0,
        tau_v: float = 3e-3,
        nan_policy: str = "raise",
        task: str = "swingup",
        estimator: str = "kalman",
        observer: ObserverConfig | None = None,
    ) -> None:
        self.obs_dim = check_obs_mode(obs_mode)
        self.obs_mode = obs_mode
        if params is not None and not isinstance(params, PlantParams):
            raise InvalidOptionError(f"params: expected a PlantParams, found {params!r}")
        self.params = params if params is not None else PlantParams()
        if nan_policy not in ("raise", "hold"):
            raise InvalidOptionError(f"nan_policy: expected 'raise' or 'hold', found {nan_policy!r}")
        if task not in ("swingup", "hanging", "balance"):
            raise InvalidOptionError(f"task: expected 'swingup', 'hanging' or 'balance', found {task!r}")
        if isinstance(control_dt, bool) or not isinstance(control_dt, (int, float)) or not (
            math.isfinite(control_dt) and control_dt > 0
        ):
            raise InvalidOptionError(f"control_dt: expected a positive number of seconds, found {control_dt!r}")
        if isinstance(design_extension, bool) or not isinstance(design_extension, (int, float)) or not (
            0.0 <= design_extension <= self.params.stroke
        ):
            raise InvalidOptionError(
                f"design_extension: expected a number in [0, {self.params.stroke}] m, found {design_extension!r}"
            )
        self.nan_policy = nan_policy
        self.task = task
        self.control_dt = float(control_dt)
        i_max = self.params.current_max
        swing = swing if swing is not None else SwingUpConfig()
        balance = balance if balance is not None else BalanceConfig()
        if isinstance(swing, SwingUpConfig) and isinstance(balance, BalanceConfig) and not (
            balance.miss_theta2 > swing.catch_theta2
        ):
            raise InvalidOptionError(
                "hysteresis: expected balance.miss_theta2 > swing.catch_theta2, found "
                f"{balance.miss_theta2!r} <= {swing.catch_theta2!r}"
            )
        self.model = np.asarray(
            model_coefficients(self.params) if model is None else model, dtype=np.float64
        )
        self.swing = SwingUpStage(self.model, i_max, swing)
        if gain is None:
            f = design_gain(sigma(self.params, design_extension), self.params.arm_length, self.params.gravity)
        else:
            f = np.asarray(gain, dtype=np.float64)
        self.estimator_kind = check_estimator(estimator)
        if observer is not None and not isinstance(observer, ObserverConfig):
            raise InvalidOptionError(f"observer: expected an ObserverConfig, found {observer!r}")
        self.observer_config = observer if observer is not None else ObserverConfig()
        design = None
        if self.estimator_kind == "kalman":
            design = design_observer(sigma(self.params, design_extension), self.params.arm_length,
                                     self.params.gravity, self.control_dt, self.observer_config)
        self.balance = BalanceStage(f, i_max, balance, observer=design,
                                    switch_angle=self.observer_config.switch_angle)
        self._stages: dict[str, Any] = {"swing_up": self.swing, "balance": self.balance}
        declared = {name: tuple(EVENT_NAMES[e] for e in st.events) for name, st in self._stages.items()}
        if declared != dict(GRAPH.events):
            raise InvalidOptionError(f"stages: expected the events of the phase graph {dict(GRAPH.events)}, found {declared}")
        # (phase, event code) → next phase, for the per-sample lookup.
        self._next = {(p, code): t for (p, e), t in TRANSITIONS.items()
                      for code, name in EVENT_NAMES.items() if name == e}
        self.estimator = StateEstimator(tau_v, self.control_dt, 0.0)
        self._peers = []
        self._reset_one()

    def _reset_one(self) -> None:
        self.estimator.reset()
        self.swing.reset()
        self.balance.reset()
        self._phase = START
        self._last = (0.0, 0.0)
        self._held = False
        self.samples = 0
        """Samples since the reset."""
        self.events: list[tuple[int, str, str]] = []
        """(sample, event, phase entered) for every switch since the reset."""

    @property
    def phase(self) -> str:
        """The active stage: ``"swing_up"`` or ``"balance"``."""
        return self._phase

    @property
    def gain(self) -> NDArray[np.float64]:
        """F (4,) of the balance stage."""
        return self.balance.gain

    def _step_one(self, o: NDArray[np.float64]) -> float:
        th1, th2, d = self._angles(o)
        self.samples += 1
        est = self.estimator
        if self._phase == "swing_up":
            stage: Any = self.swing
            u = stage.step(est, th1, th2, d)
        else:
            stage = self.balance
            u = stage.step(est, th1, th2, self._held)
        ev = int(stage.st[0])
        if ev != EV_NONE:
            nxt = self._next.get((self._phase, ev))
            if nxt is not None:
                self._phase = nxt
                if nxt == "balance":
                    self.balance.restart_observer()
                self.events.append((self.samples, EVENT_NAMES[ev], nxt))
        return u


def make(
    *, obs_mode: str, control_dt: float, params: PlantParams, task: str = "swingup", **kwargs: Any
) -> SwingUpFixedLQR:
    """Registry factory (``agents.registry``)."""
    return SwingUpFixedLQR(obs_mode=obs_mode, control_dt=control_dt, params=params, task=task, **kwargs)
