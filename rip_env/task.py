"""The tasks over measurements: observation, reward and termination, written once.

The single env (any backend, simulated or hardware), the vector env and the device emulator
turn measurements into (observation, reward, terminated) with the compiled kernels of this
module, so the task logic exists in one place. The kernels work on plain floats and on a small
float64 configuration vector ``cfg`` (layout below, built by ``task_config``). They are numba
kernels: ``observation``, ``reward``, ``terminated`` and ``task_step`` are called by the
compiled callers (inlined by LLVM into the vector env's batch loop); ``evaluate`` and ``write_observation`` are
their cached entry points for Python (the single env). With ``NUMBA_DISABLE_JIT=1`` the same
code runs as Python with the same results (slower); ``kernel.py_func`` is the uncompiled
reference path.

A measurement is ``(θ1 rad, θ2 rad wrapped, i A, d m)`` as ``rip_env.backends.base.Measurement``
reports it. The observation, reward and termination follow the env's class docstring:

    θ̇1 ≈ (θ1 − θ1_prev) / control_dt,   θ̇2 ≈ wrap(θ2 − θ2_prev) / control_dt
    cost   = w1·θ1² + w2·Δθ2² + wi·u²,   Δθ2 = θ2 (balance, swingup) or wrap(θ2 − π) (hanging)
    reward = control_dt · (2 − min(cost, 1))
    terminated = |θ1| > arm_travel  or  (balance and |θ2| > theta2_limit)

The measured θ2 is already wrapped to [-π, π), so Δθ2 = θ2 is the wrapped angle from upright
in the swing-up task as well: hanging costs min(π², 1) = 1, upright at rest 0. The swing-up
task is the balance task's reward without its θ2 termination.

``cfg`` layout (indices ``T_*``):
[control_dt s, w1, w2, wi, theta2_limit rad, arm_travel rad, task code (``TASK_CODES``:
0.0 hanging, 1.0 balance, 2.0 swingup), state observation (1.0: 6-vector "state" mode, 0.0:
4-vector "sensors" mode)].
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env.jitcache import source_stamp
from rip_env import vecmath
from rip_env.vecmath import wrap_angle

T_DT, T_W1, T_W2, T_WI, T_THETA2_LIMIT, T_ARM_TRAVEL, T_TASK, T_STATE_OBS = range(8)
N_TASK_COEFFS = 8

TASK_HANGING, TASK_BALANCE, TASK_SWINGUP = 0.0, 1.0, 2.0
TASK_CODES: dict[str, float] = {
    "hanging": TASK_HANGING, "balance": TASK_BALANCE, "swingup": TASK_SWINGUP,
}
"""The task code of ``cfg[T_TASK]`` for each task name (``rip_env.env.TASKS``)."""

# Called by compiled callers, which LLVM inlines them into (rip_env.simd). Not cached: their
# code is cached as part of the entry points below and of the batch loop.
_inline = numba.njit(nogil=True, error_model="numpy")


def task_config(
    control_dt: float,
    reward_weights: tuple[float, float, float],
    theta2_limit: float,
    arm_travel: float,
    task: str,
    state_obs: bool,
) -> NDArray[np.float64]:
    """The ``cfg`` vector of the kernels (layout in the module docstring), shape (8,).

    Parameters
    ----------
    control_dt
        Sample period [s] of the backward differences and of the reward scaling.
    reward_weights
        (w1 [1/rad²], w2 [1/rad²], wi [1/A²]).
    theta2_limit, arm_travel
        Termination bounds on |θ2| and |θ1| [rad].
    task
        ``"balance"`` (θ2 = 0 target, |θ2| terminates), ``"hanging"`` (θ2 = π target) or
        ``"swingup"`` (θ2 = 0 target, no θ2 termination); a ``KeyError`` for another name
        (the env validates its ``task`` argument first).
    state_obs
        ``True`` for the 6-vector "state" observation, ``False`` for the 4-vector "sensors" one.
    """
    cfg = np.empty(N_TASK_COEFFS)
    cfg[T_DT] = control_dt
    cfg[T_W1], cfg[T_W2], cfg[T_WI] = reward_weights
    cfg[T_THETA2_LIMIT] = theta2_limit
    cfg[T_ARM_TRAVEL] = arm_travel
    cfg[T_TASK] = TASK_CODES[task]
    cfg[T_STATE_OBS] = 1.0 if state_obs else 0.0
    return cfg


TaskCoefficients = tuple[float, float, float, float, float, float, float, float]
"""The ``N_TASK_COEFFS`` task coefficients as a tuple, in the order of the ``T_*`` indices."""


@_inline
def task_tuple(cfg: NDArray[np.float64]) -> TaskCoefficients:
    """The configuration vector ``cfg`` (length ``N_TASK_COEFFS``) as a tuple."""
    return cfg[0], cfg[1], cfg[2], cfg[3], cfg[4], cfg[5], cfg[6], cfg[7]


@_inline
def observation(
    cfg: NDArray[np.float64],
    theta1: float,
    rate1: float,
    theta2: float,
    rate2: float,
    current: float,
    extension: float,
    obs: NDArray[np.float32],
) -> None:
    """Write the observation into ``obs`` (length 6 or 4, float32).

    "state": [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s, d m, i A]; "sensors": [θ1, θ2, i, d].
    """
    if cfg[T_STATE_OBS] != 0.0:
        obs[0] = theta1
        obs[1] = rate1
        obs[2] = theta2
        obs[3] = rate2
        obs[4] = extension
        obs[5] = current
    else:
        obs[0] = theta1
        obs[1] = theta2
        obs[2] = current
        obs[3] = extension


@_inline
def rates(
    t: TaskCoefficients, prev_theta1: float, prev_theta2: float, theta1: float, theta2: float
) -> tuple[float, float]:
    """Backward-difference rates (θ̇1, θ̇2) [rad/s] from the previous and the new measured
    angles [rad], one ``control_dt`` apart (θ2's difference wrapped)."""
    dt = t[T_DT]
    return (theta1 - prev_theta1) / dt, wrap_angle(theta2 - prev_theta2) / dt


@_inline
def reward(t: TaskCoefficients, theta1: float, theta2: float, u: float) -> float:
    """Per-step reward from the measured angles θ1, θ2 [rad] and the applied command u [A]."""
    dev = theta2 if t[T_TASK] != TASK_HANGING else wrap_angle(theta2 - math.pi)
    cost = t[T_W1] * theta1 * theta1 + t[T_W2] * dev * dev + t[T_WI] * u * u
    return t[T_DT] * (2.0 - min(cost, 1.0))


@_inline
def terminated(t: TaskCoefficients, theta1: float, theta2: float) -> bool:
    """Whether the measured angles θ1, θ2 [rad] end the episode."""
    return (abs(theta1) > t[T_ARM_TRAVEL]) | (
        (t[T_TASK] == TASK_BALANCE) & (abs(theta2) > t[T_THETA2_LIMIT])
    )


@_inline
def task_step(
    cfg: NDArray[np.float64],
    prev_theta1: float,
    prev_theta2: float,
    theta1: float,
    theta2: float,
    current: float,
    extension: float,
    u: float,
    obs: NDArray[np.float32],
) -> tuple[float, bool]:
    """One task step: write the observation into ``obs`` and return (reward, terminated).

    ``prev_*`` are the angles [rad] of the previous measurement (one ``control_dt`` earlier),
    ``theta1, theta2, current, extension`` the new measurement [rad, rad, A, m] and ``u`` the
    applied (saturated) command [A].
    """
    t = task_tuple(cfg)
    rate1, rate2 = rates(t, prev_theta1, prev_theta2, theta1, theta2)
    observation(cfg, theta1, rate1, theta2, rate2, current, extension, obs)
    return reward(t, theta1, theta2, u), terminated(t, theta1, theta2)


def _entry_points(stamp: str) -> tuple[Any, Any]:
    """Build the cached Python entry points (``stamp``: see ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def evaluate(
        cfg: NDArray[np.float64],
        prev_theta1: float,
        prev_theta2: float,
        theta1: float,
        theta2: float,
        current: float,
        extension: float,
        u: float,
        obs: NDArray[np.float32],
    ) -> tuple[float, bool]:
        """``task_step``, called from Python: write the observation, return (reward, terminated)."""
        stamp  # noqa: B018  (part of numba's cache key)
        return task_step(cfg, prev_theta1, prev_theta2, theta1, theta2, current, extension, u, obs)

    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def write_observation(
        cfg: NDArray[np.float64],
        theta1: float,
        rate1: float,
        theta2: float,
        rate2: float,
        current: float,
        extension: float,
        obs: NDArray[np.float32],
    ) -> None:
        """``observation``, called from Python (the first observation after a reset)."""
        stamp  # noqa: B018  (part of numba's cache key)
        observation(cfg, theta1, rate1, theta2, rate2, current, extension, obs)

    return evaluate, write_observation


evaluate, write_observation = _entry_points(source_stamp(vecmath))
