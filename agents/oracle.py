"""``OracleLQR``: the upper bound, an LQR redesigned from σ(params, d) at the measured extension d.

It knows the geometry (the ``PlantParams`` it is given), so at every measured extension d it
can compute σ(params, d) and redesign; what a self-tuning controller has to estimate, the
oracle reads off the plant's construction. It is an upper bound only when ``params`` are the
plant's true parameters: given the nominal ones on a plant that differs, it is a gain-scheduled
nominal LQR. The benchmark therefore builds it from the episode's true parameters in every
family that changes the plant (``benchmarks.episode.TRUTH_AGENTS``; its rows say "told: true
plant"), and from the nominal ones elsewhere, where they are the truth. It still sees only the observation
(measured angles and d), so it runs unchanged on the hardware backend as long as the given
params describe the device. Redesigns happen when the measured d has moved by more than
``redesign_tol`` [m] since the last one (a compiled eigenvector-method LQR, tens of µs); with
``estimator="kalman"`` (default) the Kalman observer (``agents.observer``) is redesigned on the
same σ at the same time (compiled ZOH and discrete eigenvector method, tens of µs more).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.fixed_lqr import Q_PAPER, R_PAPER, FixedLQR
from agents.lqr import _lqr_kernel, raise_for_status
from agents.observer import _kalman_kernel, raise_for_kalman_status
from rip_env.errors import InvalidOptionError
from rip_env.linear import linear_matrices
from rip_env.params import PlantParams, sigma


class OracleLQR(FixedLQR):
    """LQR on σ(params, d_measured), redesigned as d moves (see module docstring).

    Parameters are those of ``FixedLQR`` (``sigma``/``gain`` are not accepted) plus
    ``redesign_tol`` [m]. ``design="continuous"`` only (the compiled redesign path).
    """

    def __init__(self, *, redesign_tol: float = 1e-3, **kwargs: Any) -> None:
        for k in ("sigma", "gain"):
            if k in kwargs:
                raise InvalidOptionError(f"OracleLQR: {k!r} is not an option (the oracle designs from params)")
        if not (isinstance(redesign_tol, (int, float)) and math.isfinite(redesign_tol) and redesign_tol > 0):
            raise InvalidOptionError(f"redesign_tol: expected a positive number of metres, found {redesign_tol!r}")
        super().__init__(**kwargs)
        if self.design != "continuous":
            raise InvalidOptionError(f"OracleLQR design: expected 'continuous', found {self.design!r}")
        self.redesign_tol = float(redesign_tol)
        self._d_design = math.nan
        self._f = np.zeros((1, 4))
        self._x = np.zeros((4, 4))
        self._poles = np.zeros(4, dtype=np.complex128)
        self._p = np.zeros((4, 4))
        self._opoles = np.zeros(4, dtype=np.complex128)
        self._v = self.observer_config.measurement_variances()
        self.n_redesigns = 0

    def _reset_one(self) -> None:
        super()._reset_one()
        self._d_design = math.nan

    def redesign(self, d: float) -> None:
        """Set the gain (and the observer) to the designs of σ(params, d), d [m] (clipped to the stroke)."""
        d = min(max(d, 0.0), self.params.stroke)
        a, b = linear_matrices(sigma(self.params, d), self.l1, self.g)
        status, _, _ = _lqr_kernel(a, b, Q_PAPER, R_PAPER, self._f, self._x, self._poles)
        raise_for_status(status)
        if self._kalman:
            cfg = self.observer_config
            status, _ = _kalman_kernel(
                a, b, self.control_dt, float(cfg.input_noise), float(cfg.accel_noise), self._v[0], self._v[1],
                self.od, self._p, self._opoles,
            )
            raise_for_kalman_status(status)
        self.gain[:] = self._f[0]
        self._d_design = d
        self.n_redesigns += 1

    def _step_one(self, o: NDArray[np.float64]) -> float:
        th1, th2, d = self._angles(o)
        if math.isfinite(d) and not abs(d - self._d_design) <= self.redesign_tol:
            self.redesign(d)
        return self._feedback(th1, th2)


def make(*, obs_mode: str, control_dt: float, params: PlantParams, **kwargs: Any) -> OracleLQR:
    """Registry factory (``agents.registry``)."""
    return OracleLQR(obs_mode=obs_mode, control_dt=control_dt, params=params, **kwargs)
