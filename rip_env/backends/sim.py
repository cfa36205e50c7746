"""The simulated backend: the nonlinear plant of ``rip_env.dynamics`` behind the sensor model."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from rip_env.backends.base import Measurement, Truth
from rip_env.dynamics import advance
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams, SensorParams, kernel_coefficients
from rip_env.sensors import measure, sensor_coefficients

_NOISE_BLOCK = 4096


def substeps(control_dt: float, physics_dt: float) -> int:
    """Physics steps per control period; raises unless control_dt is an integer multiple."""
    for name, v in (("control_dt", control_dt), ("physics_dt", physics_dt)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0 or v != v:
            raise ValueError(f"{name}: expected a positive number of seconds, found {v!r}")
    n = round(control_dt / physics_dt)
    if n < 1 or abs(n * physics_dt - control_dt) > 1e-9 * control_dt:
        raise ValueError(
            f"control_dt must be an integer multiple of physics_dt={physics_dt} s, "
            f"found control_dt={control_dt} s ({control_dt / physics_dt:.6g} physics steps)"
        )
    return int(n)


class SimBackend:
    """Simulated plant: RK4 at ``physics_dt`` with the command held over ``control_dt``."""

    def __init__(
        self,
        params: PlantParams,
        sensors: SensorParams,
        control_dt: float = 1e-3,
        physics_dt: float = 1e-3,
    ) -> None:
        self.n_sub = substeps(control_dt, physics_dt)
        self.control_dt = float(control_dt)
        self.physics_dt = float(physics_dt)
        self.params = params
        self.sensors = sensors
        self._c = kernel_coefficients(params)
        self._sc = sensor_coefficients(sensors)
        self._x = np.zeros(4)
        self._ext = np.zeros(3)
        self._current = 0.0
        self._steps = 0
        self._out = np.zeros(4)
        self._prev = np.zeros(4)
        self._rng = np.random.default_rng()
        self._noise = np.zeros(0)
        self._k = 0

    def reset(
        self,
        rng: np.random.Generator,
        initial_state: NDArray[np.float64],
        extension: float,
        params: PlantParams | None = None,
        sensors: SensorParams | None = None,
    ) -> Measurement:
        if params is not None:
            self.params = params
            self._c = kernel_coefficients(params)
        if sensors is not None:
            self.sensors = sensors
            self._sc = sensor_coefficients(sensors)
        if not 0.0 <= extension <= self.params.stroke:
            raise InvalidOptionError(
                f"initial extension: expected a value in [0, {self.params.stroke}] m, found {extension!r}"
            )
        self._rng = rng
        self._x[:] = initial_state
        self._ext[:] = (extension, 0.0, 0.0)
        self._current = 0.0
        self._steps = 0
        self._refill()
        measure(self._sc, self._x, self._current, self._ext[0], self._draw(), self._out)
        self._prev[:] = self._out
        return self._measurement()

    def _refill(self) -> None:
        self._noise = self._rng.standard_normal(_NOISE_BLOCK)
        self._k = 0

    def _draw(self) -> float:
        if self._k == _NOISE_BLOCK:
            self._refill()
        v = self._noise[self._k]
        self._k += 1
        return float(v)

    def _measurement(self) -> Measurement:
        o = self._prev if self.sensors.delay_samples else self._out
        return Measurement(self._steps * self.control_dt, o[0], o[1], o[2], o[3], 0)

    def step(self, current_command: float, extension_target: float) -> Measurement:
        self._current = advance(
            self._c, self._x, self._ext, self._current, current_command, extension_target,
            self.physics_dt, self.n_sub,
        )
        self._steps += 1
        if self.sensors.delay_samples:
            self._prev[:] = self._out
        measure(self._sc, self._x, self._current, self._ext[0], self._draw(), self._out)
        return self._measurement()

    def truth(self) -> Truth:
        return Truth(self._x.copy(), float(self._ext[0]), float(self._ext[1]), float(self._current))

    def close(self) -> None:
        return None
