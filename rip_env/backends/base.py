"""The small interface between the env and a plant (simulated or real).

The env's step logic never asks which backend it has: it sends a current command and an
extension setpoint, and gets back a ``Measurement``: only what a device measures. A simulated
backend can also report the ``Truth`` (true state and σ) for ``info``; a hardware backend
returns ``None`` there. The backend also says what the plant's ``Limits`` are (the env's
spaces, command clamp and termination follow them: a device announces its own), whether
``reset`` can replace the plant model (``plant_overrides``), and what it adds to ``info``
(``extra_info``).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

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


class Limits(NamedTuple):
    """The plant's limits that the env's spaces, clamp and termination are built on."""

    current_max: float
    """Current clamp i_max [A]: the action space is [−i_max, i_max]."""
    stroke: float
    """Extension travel [m]."""
    arm_travel: float
    """|θ1| beyond this ends an episode [rad]."""


class Backend(Protocol):
    """A plant the env can drive. ``control_dt`` is fixed at construction."""

    control_dt: float
    """Sample period [s]."""
    plant_overrides: bool
    """Whether ``reset`` accepts ``params``/``sensors`` and any initial state (a simulated
    plant); the env refuses the reset options ``params``, ``randomize``, ``sensors`` and
    ``state`` for a backend without them."""

    def limits(self) -> Limits:
        """The plant's current, extension and arm limits (a device: as it announced them)."""
        ...

    def extra_info(self) -> dict[str, Any]:
        """Entries this backend adds to the env's ``info`` of a step without ``Truth``
        (hardware: ``{"link": counters}``)."""
        ...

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
