"""The ``balance`` stage with a miss test: u = −F x̂ on the shared estimate, and an event
when the pendulum leaves the region the gain is trusted in.

Per sample, in one compiled call: the estimator update (``agents.state_estimator``, upright
reference, the same arrays the swing-up stage updates, so a switch restarts no filter), the
command u = sat(−F x̂) [A] at ±i_max, and the miss test |θ2| > ``miss_theta2`` (x̂'s θ2,
wrapped to [-π, π)), which raises ``EV_MISSED``. The stage never switches: the supervisor
(``agents.swingup_agent``) does. The entry points are source-stamped (``rip_env.jitcache``).

With an observer (``BalanceStage(..., observer=design)``, the default of ``swingup-fixed-lqr``)
x̂ near upright is the Kalman observer's (``agents.observer.switched_step``: the G1 filters
run every sample regardless, so the swing-up's estimate stays valid; the observer takes over
bumplessly inside its band and starts again from the filters at every entry into the stage,
``restart_observer``), and its time update follows the saturated command (``kalman_balance_step``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents import filters, observer, state_estimator, validate
from agents.observer import N_OX, OX_ACTIVE, ObserverDesign, observer_predict, switched_step
from agents.state_estimator import StateEstimator, estimator_step
from agents.swingup import EV_MISSED, EV_NONE
from rip_env.errors import InvalidOptionError
from rip_env.jitcache import in_memory, source_stamp

# Configuration vector: [F (4), i_max A, miss_theta2 rad]; state: [event].
B_GAIN, B_IMAX, B_MISS = 0, 4, 5
N_BALANCE_CFG = 6


@dataclass(frozen=True)
class BalanceConfig:
    """Constants of the balance stage's miss test."""

    miss_theta2: float = 0.8
    """|θ2| [rad] from upright beyond which the catch counts as missed (raises ``missed``)."""

    def __post_init__(self) -> None:
        validate.real("BalanceConfig.miss_theta2", self.miss_theta2, lo=0.0, lo_open=True, hi=math.pi)


def _entry_points(stamp: str) -> Any:
    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def balance_step(
        cfg: NDArray[np.float64], st: NDArray[np.float64], fb: NDArray[np.float64],
        es: NDArray[np.float64], io: NDArray[np.float64], xhat: NDArray[np.float64],
        th1: float, th2: float,
    ) -> float:
        """Estimator update from θ1, θ2 [rad], u = sat(−F x̂) [A], miss test into st[0]."""
        stamp  # noqa: B018  (part of numba's cache key)
        estimator_step(fb, es, io, th1, th2, 0.0, xhat)
        u = -(cfg[0] * xhat[0] + cfg[1] * xhat[1] + cfg[2] * xhat[2] + cfg[3] * xhat[3])
        st[0] = EV_MISSED if abs(xhat[2]) > cfg[B_MISS] else EV_NONE
        i_max = cfg[B_IMAX]
        return min(max(u, -i_max), i_max)

    return balance_step


balance_step = _entry_points(source_stamp(filters, state_estimator))


def _observer_entry_points(stamp: str) -> Any:
    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def kalman_balance_step(
        cfg: NDArray[np.float64], st: NDArray[np.float64], fb: NDArray[np.float64],
        es: NDArray[np.float64], io: NDArray[np.float64], xhat: NDArray[np.float64],
        od: NDArray[np.float64], ox: NDArray[np.float64], th1: float, th2: float, held: bool,
        switch: float,
    ) -> float:
        """``balance_step`` with the observer (design ``od``, state ``ox``, band ``switch`` [rad];
        ``held``: the angles are the last finite ones, no correction)."""
        stamp  # noqa: B018  (part of numba's cache key)
        switched_step(fb, es, io, od, ox, th1, th2, 0.0, held, switch, xhat)
        u = -(cfg[0] * xhat[0] + cfg[1] * xhat[1] + cfg[2] * xhat[2] + cfg[3] * xhat[3])
        st[0] = EV_MISSED if abs(xhat[2]) > cfg[B_MISS] else EV_NONE
        i_max = cfg[B_IMAX]
        u = min(max(u, -i_max), i_max)
        observer_predict(od, ox, xhat, u)
        return u

    return kalman_balance_step


kalman_balance_step = _observer_entry_points(source_stamp(observer, state_estimator, filters))


class BalanceStage:
    """Fixed-gain balance with a miss event (module docstring).

    Parameters
    ----------
    gain
        F (4,) for u = −F x̂, x̂ = [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s].
    i_max
        Current limit [A].
    config
        ``BalanceConfig``.
    observer
        An ``agents.observer.ObserverDesign`` (on the model behind ``gain``, at the control
        period), or None: the G1 filters alone.
    switch_angle
        The observer's band |θ2| < switch_angle [rad] (``ObserverConfig.switch_angle``).
    """

    events = (EV_MISSED,)
    """The events this stage can raise."""

    def __init__(
        self, gain: ArrayLike, i_max: float, config: BalanceConfig | None = None,
        observer: ObserverDesign | None = None, switch_angle: float = 0.3,
    ) -> None:
        f = np.asarray(gain, dtype=np.float64).reshape(-1)
        if f.shape != (4,) or not np.all(np.isfinite(f)):
            raise InvalidOptionError(f"gain: expected 4 finite numbers, found {gain!r}")
        if config is None:
            config = BalanceConfig()
        if not isinstance(config, BalanceConfig):
            raise InvalidOptionError(f"config: expected a BalanceConfig, found {config!r}")
        self.config = config
        self.cfg = np.zeros(N_BALANCE_CFG)
        self.cfg[B_GAIN:B_GAIN + 4] = f
        validate.positive("i_max", i_max, "A")
        self.cfg[B_IMAX] = float(i_max)
        self.cfg[B_MISS] = config.miss_theta2
        self.st = np.zeros(1)
        if observer is not None and not isinstance(observer, ObserverDesign):
            raise InvalidOptionError(f"observer: expected an ObserverDesign or None, found {observer!r}")
        self.observer = observer
        self.od = observer.od.copy() if observer is not None else np.zeros(0)
        self.ox = np.zeros(N_OX)
        validate.real("switch_angle", switch_angle, lo=0.0, lo_open=True, hi=math.pi, unit="rad")
        self.switch = float(switch_angle)
        if not in_memory(kalman_balance_step if observer is not None else balance_step):
            # compile (or load) the kernel now, on a scratch estimator, rather than at the first
            # balance sample of a running loop (tests/test_no_midrun_compile.py); only once
            st, ox = self.st.copy(), self.ox.copy()
            self.step(StateEstimator(), 0.0, 0.0)
            self.st[:], self.ox[:] = st, ox

    @property
    def gain(self) -> NDArray[np.float64]:
        """F (4,), a view: writing it changes the gain the kernel uses."""
        return self.cfg[B_GAIN:B_GAIN + 4]

    def reset(self) -> None:
        self.st[:] = 0.0
        self.restart_observer()

    def restart_observer(self) -> None:
        """The observer starts from the filters' estimate at its next sample in band (on every
        entry into the stage: it has not seen the other stage's commands)."""
        self.ox[OX_ACTIVE] = 0.0

    def step(self, est: StateEstimator, th1: float, th2: float, held: bool = False) -> float:
        """One sample: the command [A]; ``event`` is then ``EV_MISSED`` or ``EV_NONE``.
        ``held``: θ1, θ2 [rad] are the last finite angles (the observer skips its correction)."""
        if self.observer is not None:
            return kalman_balance_step(self.cfg, self.st, est.fb, est.es, est.io, est.xhat, self.od, self.ox,
                                       th1, th2, held, self.switch)
        return balance_step(self.cfg, self.st, est.fb, est.es, est.io, est.xhat, th1, th2)

    @property
    def event(self) -> int:
        return int(self.st[0])
