"""``FixedLQR``: the paper's optimal regulator with a gain designed once.

u = −F x̂ with F from the LQR of (9)-(10) on a given σ (default Table 1 at d = 0, i.e.
``sigma(params, 0)``), Q = diag(1, 1, 100, 1), r = 1 (Table 2). The command saturates at ±i_max.
x̂ comes from the measured angles and the applied command through the steady-state Kalman
observer of ``agents.observer`` on the sampled model at the same σ (``estimator="kalman"``,
default; the G1 velocity filters of ``agents.state_estimator`` away from upright), or from the
G1 velocity filters alone (``estimator="filter"``, the estimator before the observer).

For a batch of n observations the agent keeps one estimator state per env index
(``agents.base.PerEnvAgent``).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents.base import AngleReader, PerEnvAgent, check_obs_mode
from agents import filters, observer, state_estimator
from agents.lqr import lqr, sampled_lqr
from agents.observer import (
    N_OD, N_OX, ObserverConfig, _kalman_kernel, check_estimator, design_observer, observer_predict,
    switched_step,
)
from agents.state_estimator import StateEstimator, estimator_step
from rip_env.errors import InvalidOptionError
from rip_env.jitcache import CompileHelper, compile_ahead, source_stamp
from rip_env.linear import linear_matrices
from rip_env.params import PlantParams
from rip_env.params import sigma as sigma_at

Q_PAPER = np.diag([1.0, 1.0, 100.0, 1.0])
"""Q of Table 2 and (22), for x = [θ1, θ̇1, θ2, θ̇2]."""
R_PAPER = np.eye(1)
"""r = 1 of Table 2."""


def design_gain(
    sig: ArrayLike, l1: float, g: float, *, q: NDArray[np.float64] = Q_PAPER,
    r: NDArray[np.float64] = R_PAPER, design: str = "continuous", dt: float = 1e-3,
) -> NDArray[np.float64]:
    """LQR gain F (4,) for u = −F x on the model A(σ), B(σ) of (9).

    ``design``: ``"continuous"`` (the paper's, Hamiltonian eigenvector method) or ``"sampled"``
    (digital LQR for a ZOH input at ``dt`` minimizing the same continuous cost).
    """
    a, b = linear_matrices(sig, l1, g)
    if design == "continuous":
        f, _, _ = lqr(a, b, q, r)
    elif design == "sampled":
        f, _, _ = sampled_lqr(a, b, q, r, dt)
    else:
        raise InvalidOptionError(f"design: expected 'continuous' or 'sampled', found {design!r}")
    return np.ascontiguousarray(f.reshape(-1))


def nominal_designs(design: str | None, kalman: bool, dt: float) -> None:
    """The gain (``design_gain`` with ``design``, ``dt`` [s]; none for None) and, with ``kalman``,
    the observer (``design_observer`` at ``dt``) on the nominal plant
    (``rip_env.params.sigma(PlantParams(), 0)``), results discarded: what an agent's
    ``rip_env.jitcache.CompileHelper`` runs so that the design kernels compile, for the argument
    types the agent's own designs pass, in a second process."""
    p = PlantParams()
    sig = sigma_at(p, 0.0)
    if design is not None:
        design_gain(sig, p.arm_length, p.gravity, design=design, dt=dt)
    if kalman:
        design_observer(sig, p.arm_length, p.gravity, dt)


def _entry_points(stamp: str) -> Any:
    """``feedback_step``, keyed by ``stamp`` (the sources it compiles in: ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True)
    def feedback_step(
        fb: NDArray[np.float64], es: NDArray[np.float64], io: NDArray[np.float64],
        xhat: NDArray[np.float64], gain: NDArray[np.float64], th1: float, th2: float,
        ref2: float, i_max: float,
    ) -> float:
        """Estimator update and u = sat(−F x̂) [A] in one compiled call."""
        stamp  # part of numba's cache key: see rip_env.jitcache
        estimator_step(fb, es, io, th1, th2, ref2, xhat)
        u = -(gain[0] * xhat[0] + gain[1] * xhat[1] + gain[2] * xhat[2] + gain[3] * xhat[3])
        return min(max(u, -i_max), i_max)

    return feedback_step


feedback_step = _entry_points(source_stamp(filters, state_estimator))


def _entry_points(stamp: str):  # type: ignore[no-untyped-def]
    """The observer feedback kernel (``stamp``: see ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True)
    def kalman_feedback_step(
        fb: NDArray[np.float64], es: NDArray[np.float64], io: NDArray[np.float64],
        xhat: NDArray[np.float64], gain: NDArray[np.float64], od: NDArray[np.float64],
        ox: NDArray[np.float64], th1: float, th2: float, held: bool, switch: float, i_max: float,
    ) -> float:
        """Observer correction, u = sat(−F x̂) [A] and the observer's prediction in one call."""
        stamp  # noqa: B018  (part of numba's cache key)
        switched_step(fb, es, io, od, ox, th1, th2, 0.0, held, switch, xhat)
        u = -(gain[0] * xhat[0] + gain[1] * xhat[1] + gain[2] * xhat[2] + gain[3] * xhat[3])
        u = min(max(u, -i_max), i_max)
        observer_predict(od, ox, xhat, u)
        return u

    return kalman_feedback_step


kalman_feedback_step = _entry_points(source_stamp(observer, state_estimator, filters))


class FixedLQR(AngleReader, PerEnvAgent):
    """Fixed-gain LQR on estimated state.

    Parameters
    ----------
    obs_mode
        ``"state"`` or ``"sensors"`` (only the measured angles are used in either).
    control_dt
        Control period [s].
    params
        Nominal plant (l1, g, i_max and, unless ``sigma`` is given, σ at d = 0).
    sigma
        σ (6,) to design from; default ``sigma(params, 0)`` (Table 1 for the default plant).
    gain
        Use this F (4,) directly instead of designing one.
    tau_v
        Velocity filter time constant [s] (``agents.state_estimator``).
    design
        ``"continuous"`` or ``"sampled"`` (``design_gain``).
    nan_policy
        ``"raise"`` (default): a non-finite angle raises ``InvalidObservationError``;
        ``"hold"``: the last finite angles are reused for that sample by the velocity filters,
        and the observer skips its correction (x̂ is its prediction).
    estimator
        ``"kalman"`` (default): the observer of ``agents.observer``, designed on the same σ
        at ``control_dt``; ``"filter"``: the G1 velocity filters only.
    observer
        ``ObserverConfig`` (noise model, switching angle); default ``ObserverConfig()``.
    """

    def __init__(
        self,
        *,
        obs_mode: str = "sensors",
        control_dt: float = 1e-3,
        params: PlantParams | None = None,
        sigma: ArrayLike | None = None,
        gain: ArrayLike | None = None,
        tau_v: float = 3e-3,
        design: str = "continuous",
        nan_policy: str = "raise",
        estimator: str = "kalman",
        observer: ObserverConfig | None = None,
    ) -> None:
        self.obs_dim = check_obs_mode(obs_mode)
        self.obs_mode = obs_mode
        self.params = params if params is not None else PlantParams()
        if nan_policy not in ("raise", "hold"):
            raise InvalidOptionError(f"nan_policy: expected 'raise' or 'hold', found {nan_policy!r}")
        self.nan_policy = nan_policy
        self.control_dt = float(control_dt)
        self.design = design
        self.l1, self.g = self.params.arm_length, self.params.gravity
        self.i_max = self.params.current_max
        self.sigma_design = (
            np.asarray(sigma, dtype=np.float64).copy() if sigma is not None else sigma_at(self.params, 0.0)
        )
        if gain is not None:
            f = np.asarray(gain, dtype=np.float64).reshape(-1)
            if f.shape != (4,) or not np.all(np.isfinite(f)):
                raise InvalidOptionError(f"gain: expected 4 finite numbers, found {gain!r}")
            self.gain = f.copy()
        else:
            self.gain = np.zeros(4)
        self.estimator = StateEstimator(tau_v, self.control_dt, 0.0)
        self.estimator_kind = check_estimator(estimator)
        if observer is not None and not isinstance(observer, ObserverConfig):
            raise InvalidOptionError(f"observer: expected an ObserverConfig, found {observer!r}")
        self.observer_config = observer if observer is not None else ObserverConfig()
        self._kalman = self.estimator_kind == "kalman"
        self._kernel = kalman_feedback_step if self._kalman else feedback_step
        self.od = np.zeros(N_OD)
        self.ox = np.zeros(N_OX)
        self._switch = float(self.observer_config.switch_angle)
        self._last = (0.0, 0.0)
        self._held = False
        self._peers = []
        # cold cache: the observer's design kernel compiles in a second process while this one
        # designs the gain and compiles the feedback kernel (rip_env.jitcache.CompileHelper)
        with CompileHelper(
            (_kalman_kernel,) if self._kalman else (),
            f"from agents.fixed_lqr import nominal_designs\nnominal_designs(None, True, {self.control_dt!r})",
        ):
            if gain is None:
                self.gain[:] = design_gain(self.sigma_design, self.l1, self.g, design=design, dt=self.control_dt)
            compile_ahead(self._kernel, self._feedback_args(0.0, 0.0))
        self.observer = (
            design_observer(self.sigma_design, self.l1, self.g, self.control_dt, self.observer_config)
            if self._kalman else None
        )
        if self.observer is not None:
            self.od[:] = self.observer.od

    def _reset_one(self) -> None:
        self.estimator.reset()
        self.ox[:] = 0.0
        self._last = (0.0, 0.0)

    def _feedback_args(self, th1: float, th2: float) -> tuple[Any, ...]:
        """The feedback kernel's (``self._kernel``) arguments for the readings θ1, θ2 [rad]."""
        est = self.estimator
        if self._kalman:
            return (est.fb, est.es, est.io, est.xhat, self.gain, self.od, self.ox, th1, th2,
                    self._held, self._switch, self.i_max)
        return (est.fb, est.es, est.io, est.xhat, self.gain, th1, th2, 0.0, self.i_max)

    def _feedback(self, th1: float, th2: float) -> float:
        return self._kernel(*self._feedback_args(th1, th2))

    def _step_one(self, o: NDArray[np.float64]) -> float:
        th1, th2, _ = self._angles(o)
        return self._feedback(th1, th2)


def make(*, obs_mode: str, control_dt: float, params: PlantParams, **kwargs: Any) -> FixedLQR:
    """Registry factory (``agents.registry``)."""
    return FixedLQR(obs_mode=obs_mode, control_dt=control_dt, params=params, **kwargs)
