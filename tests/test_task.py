"""The task's termination rule at its boundaries: strictly beyond the limit ends the episode.

The env's docstring (and ``rip_env.task``) say: terminated = |θ1| > arm_travel or (balance and
|θ2| > theta2_limit). A measurement exactly on a limit is still alive. That matters at the wrap:
with theta2_limit = π ("only the arm ends the episode") a hanging pendulum's encoder reads
exactly −π, which must not end a balance episode.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rip_env.env import RotaryPendulumExtensibleEnv
from rip_env.task import evaluate, task_config

LIMIT, TRAVEL = 0.5, 2.0


def _terminated(kernel: object, theta1: float, theta2: float, task: str = "balance") -> bool:
    cfg = task_config(1e-3, (0.01, 1.0, 0.01), LIMIT, TRAVEL, task, True)
    obs = np.zeros(6, dtype=np.float32)
    _, term = kernel(cfg, theta1, theta2, theta1, theta2, 0.0, 0.0, 0.0, obs)  # type: ignore[operator]
    return bool(term)


@pytest.mark.parametrize("kernel", [evaluate, evaluate.py_func], ids=["jit", "python"])
def test_a_measurement_on_a_limit_is_alive_and_one_ulp_beyond_ends_the_episode(kernel: object) -> None:
    for sign in (1.0, -1.0):
        # θ2 on / beyond theta2_limit (balance task)
        assert not _terminated(kernel, 0.0, sign * LIMIT)
        assert _terminated(kernel, 0.0, sign * math.nextafter(LIMIT, math.inf))
        # θ1 on / beyond arm_travel (every task)
        for task in ("balance", "hanging", "swingup"):
            assert not _terminated(kernel, sign * TRAVEL, 0.0, task)
            assert _terminated(kernel, sign * math.nextafter(TRAVEL, math.inf), 0.0, task)
    # the hanging and swing-up tasks ignore θ2
    for task in ("hanging", "swingup"):
        assert not _terminated(kernel, 0.0, math.pi, task)


def test_balance_episode_with_limit_pi_survives_an_encoder_reading_of_minus_pi() -> None:
    # Realistic encoders (4096 counts) quantize θ2 = π to count 2048, wrapped to exactly −π:
    # |θ2| == theta2_limit, on the boundary, so the episode goes on.
    env = RotaryPendulumExtensibleEnv(sensors="realistic", theta2_limit=math.pi)
    obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, math.pi, 0.0]})
    on_boundary = 0
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated and not truncated
        on_boundary += float(obs[2]) == np.float32(-math.pi)
    assert on_boundary == 200  # the boundary really was exercised at every step
    assert abs(info["state"][2] - math.pi) < 1e-6  # still hanging at rest
