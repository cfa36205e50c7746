"""A plain nominal LQR with filtered velocities: the benchmark's own reference agent.

It exists so that the benchmark pipeline and its tests run without the project's agents
(``agents.fixed_lqr`` and friends); it is not one of the compared agents and no preset lists
it. The gain is python-control's continuous LQR on the linear model (9)-(10) at d = 0
(Q = diag(1, 1, 100, 1), r = 1: Table 2's design); velocities are backward differences of
the measured angles through a first-order low-pass filter of time constant ``tau`` [s].
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from agents.base import check_obs_mode, measured
from rip_env.errors import InvalidOptionError
from rip_env.linear import linearize
from rip_env.params import PlantParams

REFERENCE_AGENT = "reference-lqr"
"""The name ``benchmarks/run.py --agents`` knows this agent by."""


class ReferenceLQR:
    """u = −F x̂ with x̂ = [θ1, filtered θ̇1, θ2, filtered θ̇2] from the measured angles.

    Parameters
    ----------
    obs_mode
        ``"state"`` or ``"sensors"`` (only the measured angles are used in either).
    control_dt
        Control period [s].
    params
        Plant parameters the gain is designed from, at ``extension`` [m].
    tau
        Time constant of the velocity low-pass filter [s].
    """

    def __init__(
        self,
        *,
        obs_mode: str = "sensors",
        control_dt: float = 1e-3,
        params: PlantParams | None = None,
        extension: float = 0.0,
        tau: float = 0.01,
    ) -> None:
        check_obs_mode(obs_mode)
        if not (isinstance(control_dt, (int, float)) and control_dt > 0):
            raise InvalidOptionError(f"control_dt: expected a positive period [s], found {control_dt!r}")
        if not (isinstance(tau, (int, float)) and tau > 0):
            raise InvalidOptionError(f"tau: expected a positive time constant [s], found {tau!r}")
        self.obs_mode = obs_mode
        self.control_dt = float(control_dt)
        self.params = params if params is not None else PlantParams()
        a, b = linearize(self.params, extension)
        k, _, _ = control.lqr(a, b, np.diag([1.0, 1.0, 100.0, 1.0]), np.array([[1.0]]))
        self.gain: NDArray[np.float64] = np.asarray(k, dtype=float).reshape(4)
        """F [A/rad, A s/rad, A/rad, A s/rad] for u = −F x."""
        self._alpha = math.exp(-self.control_dt / float(tau))
        self._i_max = self.params.current_max
        self._prev = (0.0, 0.0)
        self._vel = (0.0, 0.0)
        self._started = False

    def reset(self) -> None:
        """Forget the previous angles and velocity estimates."""
        self._started = False
        self._vel = (0.0, 0.0)

    def _act(self, obs: NDArray[np.floating[Any]]) -> float:
        th1, th2, _, _ = measured(obs, self.obs_mode)
        if not self._started:
            self._prev, self._started = (th1, th2), True
        dt, a = self.control_dt, self._alpha
        # Wrap the pendulum difference so a reading across ±π does not look like a jump.
        d2 = (th2 - self._prev[1] + math.pi) % (2.0 * math.pi) - math.pi
        v1 = a * self._vel[0] + (1.0 - a) * (th1 - self._prev[0]) / dt
        v2 = a * self._vel[1] + (1.0 - a) * d2 / dt
        self._prev, self._vel = (th1, th2), (v1, v2)
        f = self.gain
        u = -(f[0] * th1 + f[1] * v1 + f[2] * th2 + f[3] * v2)
        return min(max(u, -self._i_max), self._i_max)

    def predict(
        self,
        observation: NDArray[np.floating[Any]],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """Current command [A], shape (1,), for one observation (this agent is not batched)."""
        obs = np.asarray(observation)
        if obs.ndim != 1:
            raise InvalidOptionError(
                f"observation: expected one observation of shape (obs_dim,), found shape {obs.shape}"
            )
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        return np.array([self._act(obs)], dtype=np.float32), state
