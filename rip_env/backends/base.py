"""The small interface between the env and a plant (simulated or real).

The env's step logic never asks which backend it has: it sends a current command and an
extension setpoint, and gets back a ``Measurement``: only what a device measures. A simulated
backend can also report the ``Truth`` (true state and σ) for ``info``; a hardware backend
returns ``None`` there.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from rip_env.params import PlantParams, SensorParams


class Measurement(NamedTuple):
    """One sample as a device reports it."""

    time: float
    """Device time [s] since reset."""
    theta1: float
    """Arm angle from its encoder [rad]."""
    theta2: float
    """Pendulum angle from its encoder, wrapped to [-π, π), 0 upright [rad]."""
    current: float
    """Measured motor current [A]."""
    extension: float
    """Measured extension d [m]."""
    flags: int = 0
    """Device status bits (0 in simulation; see docs/protocol.md)."""


class Truth(NamedTuple):
    """What only a simulator knows."""

    state: NDArray[np.float64]
    """x = [θ1 rad, θ̇1 rad/s, θ2 rad (unwrapped), θ̇2 rad/s]."""
    extension: float
    """True extension d [m]."""
    extension_rate: float
    """ḋ [m/s]."""
    current: float
    """True motor current [A]."""


class Backend(Protocol):
    """A plant the env can drive. ``control_dt`` is fixed at construction."""

    control_dt: float
    """Sample period [s]."""

    def reset(
        self,
        rng: np.random.Generator,
        initial_state: NDArray[np.float64],
        extension: float,
        params: PlantParams | None = None,
        sensors: SensorParams | None = None,
    ) -> Measurement:
        """Bring the plant to ``initial_state`` = [θ1, θ̇1, θ2, θ̇2] at extension d [m] and
        return the first measurement. ``params``/``sensors`` replace the plant model (simulation
        only; a hardware backend raises if they are given)."""
        ...

    def step(self, current_command: float, extension_target: float) -> Measurement:
        """Hold ``current_command`` [A] and drive towards ``extension_target`` [m] for one
        control period; return the measurement at its end."""
        ...

    def truth(self) -> Truth | None:
        """The true state, or ``None`` where it is not known (hardware)."""
        ...

    def close(self) -> None:
        """Release the plant (hardware: motor current to zero, close the port)."""
        ...
