"""The common agent interface.

Every agent satisfies stable-baselines3's ``predict`` protocol, so ``evaluate_policy``, the
benchmarks and the hardware deployment run any of them. Agents see only what a device
measures: the env's observation (``obs_mode="state"`` or ``"sensors"``), never ``info``.

Observation layouts (``rip_env.env``):

- ``"state"``:   [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s, d m, i A]  (velocities: backward differences)
- ``"sensors"``: [θ1 rad, θ2 rad, i A, d m]
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from rip_env.errors import InvalidOptionError

OBS_SIZES = {"state": 6, "sensors": 4}


@runtime_checkable
class Agent(Protocol):
    """``reset()`` starts an episode; ``predict`` maps an observation to a current command.

    ``predict`` accepts one observation of shape (obs_dim,) or a batch (n, obs_dim) as
    stable-baselines3's ``VecEnv`` gives it, and returns actions of shape (1,) or (n, 1)
    [A]. ``episode_start`` (shape (n,), bool) resets the agent's internal state where true.
    """

    def reset(self) -> None: ...

    def predict(
        self,
        observation: NDArray[np.floating[Any]],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]: ...


def measured(observation: NDArray[np.floating[Any]], obs_mode: str) -> tuple[float, float, float, float]:
    """(θ1 rad, θ2 rad, i A, d m) from one observation of either layout."""
    o = observation
    if obs_mode == "state":
        return float(o[0]), float(o[2]), float(o[5]), float(o[4])
    return float(o[0]), float(o[1]), float(o[2]), float(o[3])


def check_obs_mode(obs_mode: str) -> int:
    """The observation size for ``obs_mode``; raises ``InvalidOptionError`` for an unknown one."""
    if obs_mode not in OBS_SIZES:
        raise InvalidOptionError(f"obs_mode: expected one of {sorted(OBS_SIZES)}, found {obs_mode!r}")
    return OBS_SIZES[obs_mode]
