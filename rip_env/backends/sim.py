"""The simulated backend: the nonlinear plant of ``rip_env.dynamics`` behind the sensor model.

Each control period is one call of the fused kernel ``rip_env.core.sim_step``: the plant
kernel ``rip_env.dynamics.advance`` then ``rip_env.core.sense`` (sensors and delay), the two
kernels the vector env runs for each of its envs. Without JIT (``NUMBA_DISABLE_JIT=1``) the
results are the same, only slower.

Sensor noise: each measurement takes the next uniform u of the env's generator and turns it
into a standard normal with ``rip_env.sensors.normal_quantile`` (the reset's measurement
draws one with numpy, each step's inside the kernel, through ``rip_env.bitgen``: one stream).
The random stream of an episode depends only on the seed and the step count.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from rip_env.backends.base import Limits, Measurement, Truth
from rip_env.bitgen import generator_pointers
from rip_env.core import sim_step
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams, SensorParams, kernel_coefficients
from rip_env.sensors import measure_uniform, sensor_coefficients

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


class SimState(NamedTuple):
    """References to the arrays and values that make up a ``SimBackend``'s state.

    The vector env resets each of its envs through a single env and copies this state into
    its batch arrays (layout in ``rip_env.core``); the arrays are the backend's own, not copies.
    """

    c: NDArray[np.float64]
    """Plant coefficients (``rip_env.params.kernel_coefficients``), shape (16,)."""
    sc: NDArray[np.float64]
    """Sensor coefficients (``rip_env.sensors.sensor_coefficients``), shape (9,)."""
    x: NDArray[np.float64]
    """True state [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s]."""
    ext: NDArray[np.float64]
    """True extension [d m, ḋ m/s, d̈ m/s²]."""
    current: float
    """True motor current [A]."""
    steps: int
    """Control periods since reset."""
    out: NDArray[np.float64]
    """Newest sensor sample [θ1 rad, θ2 rad, i A, d m]."""
    held: NDArray[np.float64]
    """Previous sensor sample (reported instead of ``out`` when ``delay``)."""
    delay: bool
    """Whether measurements reach the host one control period late."""
    rng: np.random.Generator
    """The generator the noise comes from (the env's)."""


class SimBackend:
    """Simulated plant: RK4 at ``physics_dt`` with the command held over ``control_dt``."""

    plant_overrides = True
    """``reset`` takes a new plant model and any initial state."""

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
        self._delay = bool(sensors.delay_samples)
        self._x = np.zeros(4)
        self._ext = np.zeros(3)
        self._current = 0.0
        self._steps = 0
        self._out = np.zeros(4)
        self._prev = np.zeros(4)
        self._rng = np.random.default_rng()
        self._rng_fn, self._rng_state = generator_pointers(self._rng)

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
            self._delay = bool(sensors.delay_samples)
        if not 0.0 <= extension <= self.params.stroke:
            raise InvalidOptionError(
                f"initial extension: expected a value in [0, {self.params.stroke}] m, found {extension!r}"
            )
        self._rng = rng
        self._rng_fn, self._rng_state = generator_pointers(rng)
        self._x[:] = initial_state
        self._ext[:] = (extension, 0.0, 0.0)
        self._current = 0.0
        self._steps = 0
        measure_uniform(self._sc, self._x, self._current, self._ext[0], rng.random(), self._out)
        self._prev[:] = self._out
        o = self._out
        return Measurement(0.0, float(o[0]), float(o[1]), float(o[2]), float(o[3]), 0)

    def step(self, current_command: float, extension_target: float) -> Measurement:
        self._current, th1, th2, i, d = sim_step(
            self._c, self._sc, self._x, self._ext, self._current, current_command,
            extension_target, self.physics_dt, self.n_sub, self._rng_fn, self._rng_state,
            self._out, self._prev, self._delay,
        )
        self._steps += 1
        return Measurement(self._steps * self.control_dt, th1, th2, i, d, 0)

    def limits(self) -> Limits:
        """The limits of the plant model in use (``params``)."""
        p = self.params
        return Limits(p.current_max, p.stroke, p.arm_travel)

    def extra_info(self) -> dict[str, Any]:
        """Nothing: the env's ``info`` takes the ``Truth`` instead."""
        return {}

    def truth(self) -> Truth:
        return Truth(self._x.copy(), float(self._ext[0]), float(self._ext[1]), self._current)

    def state(self) -> SimState:
        """The backend's state arrays and values (see ``SimState``), by reference."""
        return SimState(
            self._c, self._sc, self._x, self._ext, self._current, self._steps, self._out,
            self._prev, self._delay, self._rng,
        )

    def __setstate__(self, state: dict[str, object]) -> None:
        """A copy (``copy.deepcopy``, pickle) draws from its own generator: take its addresses
        afresh (the copied ones point into the original's; ``rip_env.bitgen``)."""
        self.__dict__.update(state)
        self._rng_fn, self._rng_state = generator_pointers(self._rng)

    def close(self) -> None:
        return None
