"""The common agent interface.

Every agent satisfies stable-baselines3's ``predict`` protocol, so ``evaluate_policy``, the
benchmarks and the hardware deployment run any of them. Agents see only what a device
measures: the env's observation (``obs_mode="state"`` or ``"sensors"``), never ``info``.

Observation layouts (``rip_env.env``):

- ``"state"``:   [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s, d m, i A]  (velocities: backward differences)
- ``"sensors"``: [θ1 rad, θ2 rad, i A, d m]
"""

from __future__ import annotations

import copy
import math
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


class InvalidObservationError(ValueError):
    """An observation has the wrong shape or (under the default policy) a non-finite entry."""


class PerEnvAgent:
    """``predict`` plumbing shared by the stateful controllers of this package.

    A subclass sets ``obs_mode`` and ``obs_dim`` and implements ``_step_one(o) -> float`` (one
    observation (obs_dim,) float64 → command [A]) and ``_reset_one()``. ``predict`` accepts
    (obs_dim,) or (n, obs_dim). For n > 1 the agent keeps one independent copy of itself per
    env index (``self`` is index 0; copies are made, reset, at the first batch of that size),
    so every env of a ``VecEnv`` has its own filter and estimator state. ``episode_start``
    (n,) resets the copies where true.
    """

    obs_mode: str
    obs_dim: int
    _peers: list[Any]

    def _step_one(self, o: NDArray[np.float64]) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def _reset_one(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def reset(self) -> None:
        """Start a new episode (every env index)."""
        self._reset_one()
        for peer in getattr(self, "_peers", []):
            peer._reset_one()

    def _peer(self, j: int) -> Any:
        if j == 0:
            return self
        peers = self.__dict__.setdefault("_peers", [])
        while len(peers) < j:
            saved, self._peers = self._peers, []
            try:
                clone = copy.deepcopy(self)
            finally:
                self._peers = saved
            clone._reset_one()
            peers.append(clone)
        return peers[j - 1]

    def predict(
        self,
        observation: NDArray[np.floating[Any]],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """Current command(s) [A] for one observation (obs_dim,) or a batch (n, obs_dim)."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_dim:
            raise InvalidObservationError(
                f"observation: expected shape ({self.obs_dim},) or (n, {self.obs_dim}) for "
                f"obs_mode={self.obs_mode!r}, found shape {obs.shape}"
            )
        batch = obs.reshape(1, -1) if single else obs
        n = batch.shape[0]
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.shape[0] != n:
                raise InvalidObservationError(
                    f"episode_start: expected {n} flags, found shape {np.shape(episode_start)}"
                )
            for j in np.flatnonzero(starts):
                self._peer(int(j))._reset_one()
        out = np.empty((n, 1), dtype=np.float32)
        for j in range(n):
            out[j, 0] = self._peer(j)._step_one(batch[j])
        return (out[0] if single else out), state


class AngleReader:
    """The measured angles and extension of one observation, with one NaN policy, for the
    agents that feed back on them (``FixedLQR``, ``OracleLQR``, ``SwingUpFixedLQR``).

    The subclass sets ``obs_mode``, ``nan_policy`` (``"raise"`` or ``"hold"``) and resets
    ``_last = (0.0, 0.0)`` and ``_held = False`` with each episode.
    """

    obs_mode: str
    nan_policy: str
    _last: tuple[float, float]
    _held: bool
    """Whether the last sample's angles were held (non-finite under ``nan_policy="hold"``)."""

    def _angles(self, o: NDArray[np.float64]) -> tuple[float, float, float]:
        """(θ1 rad, θ2 rad, d m) of ``o``; non-finite angles raise ``InvalidObservationError``
        or, with ``nan_policy="hold"``, are replaced by the last finite ones."""
        if self.obs_mode == "state":
            th1, th2, d = float(o[0]), float(o[2]), float(o[4])
        else:
            th1, th2, d = float(o[0]), float(o[1]), float(o[3])
        if not (math.isfinite(th1) and math.isfinite(th2)):
            if self.nan_policy == "raise":
                raise InvalidObservationError(
                    f"observation: expected finite angles θ1, θ2, found {th1!r}, {th2!r} "
                    "(pass nan_policy='hold' to reuse the last finite sample)"
                )
            th1, th2 = self._last
            self._held = True
        else:
            self._last = (th1, th2)
            self._held = False
        return th1, th2, d
