"""A manual ``reset()`` of the vector env clears pending autoresets (against ``SyncVectorEnv``).

With ``AutoresetMode.NEXT_STEP`` an env that was terminated or truncated at step k resets in
step k + 1 (reward 0, the first observation of the new episode). A manual ``reset()`` in
between starts every env afresh, so the step after it is an ordinary step for all envs: it must
not autoreset again. Gymnasium's ``SyncVectorEnv`` over single envs is the independent
reference (its ``reset`` clears its ``_autoreset_envs``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import rip_env  # noqa: F401  (registers the env)
from rip_env.vector import RotaryPendulumExtensibleVectorEnv

ENV_ID = "RotaryPendulumExtensible-v0"
N, HORIZON = 4, 12


def _compare(r1: tuple[Any, ...], r2: tuple[Any, ...]) -> None:
    for x1, x2, name in zip(r1[:4], r2[:4], ("obs", "reward", "terminated", "truncated")):
        np.testing.assert_array_equal(x1, x2, err_msg=name)


def test_step_after_manual_reset_across_truncation_is_ordinary() -> None:
    vec = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point",
                       max_episode_steps=HORIZON)
    assert isinstance(vec, RotaryPendulumExtensibleVectorEnv)
    sync = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="sync", max_episode_steps=HORIZON)
    a = np.zeros((N, 1), dtype=np.float32)
    try:
        np.testing.assert_array_equal(vec.reset(seed=3)[0], sync.reset(seed=3)[0])
        for k in range(HORIZON):
            r1, r2 = vec.step(a), sync.step(a)
            _compare(r1, r2)
        # every env was truncated at the last step (and none fell from near upright in 12 ms)
        assert r1[3].all() and not r1[2].any()
        # A manual reset now, instead of the autoreset the next step would have done.
        o1, _ = vec.reset(seed=11)
        o2, _ = sync.reset(seed=11)
        np.testing.assert_array_equal(o1, o2)
        for k in range(3):
            r1, r2 = vec.step(a), sync.step(a)
            _compare(r1, r2)
            # an ordinary step of a live episode earns at least control_dt (an autoreset earns 0)
            assert (r1[1] >= 1e-3).all(), f"step {k} after reset: rewards {r1[1]}"
            assert not r1[2].any() and not r1[3].any()
    finally:
        vec.close()
        sync.close()


def test_manual_reset_after_termination_also_clears_the_autoreset() -> None:
    # Env 0 falls (terminated) while the others are still alive; then a manual reset.
    vec = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point", theta2_limit=0.1)
    sync = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="sync", theta2_limit=0.1)
    opts = {"state": np.array([[0.0, 0.0, 0.095, 1.0]] + [[0.0, 0.0, 0.0, 0.0]] * (N - 1))}
    a = np.zeros((N, 1), dtype=np.float32)
    try:
        vec.reset(seed=0, options=opts)
        for k in range(200):
            r1 = vec.step(a)
            if r1[2].any():
                break
        assert r1[2][0] and not r1[2][1:].any(), r1[2]
        o1, _ = vec.reset(seed=5)
        o2, _ = sync.reset(seed=5)
        np.testing.assert_array_equal(o1, o2)
        r1, r2 = vec.step(a), sync.step(a)
        _compare(r1, r2)
        assert (r1[1] >= 1e-3).all(), r1[1]
    finally:
        vec.close()
        sync.close()
