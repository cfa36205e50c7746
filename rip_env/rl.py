"""``RotaryPendulumExtensibleRL-v0``: the env as the shipped learned policies were trained on it.

``gym.make("RotaryPendulumExtensibleRL-v0")`` is ``RotaryPendulumExtensible-v0`` with the
settings of ``agents/config/ppo.yml``: a 10 ms control period (10 physics steps of 1 ms),
the ``"state"`` observation, realistic sensors, 20 s episodes, and the observation multiplied
by the fixed factors ``OBS_SCALE`` (``ScaledObservation``). The action is the motor current
[A] in [-10, 10], as in training: the shipped SB3 zips were trained on that action space, and
``PPO.load(zip, env=...)`` checks that both spaces match. So::

    import gymnasium as gym, rip_env
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    env = gym.make("RotaryPendulumExtensibleRL-v0")
    model = PPO.load("agents/models/ppo.zip", env=env, device="cpu")
    evaluate_policy(model, env, n_eval_episodes=10)   # ≈ 40 per 20 s episode (upright)

Every keyword argument of the base env passes through (``episode_seconds=5``,
``params={"torque_constant": 0.45}``, ...); ``obs_scale`` replaces the factors.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from rip_env.errors import InvalidOptionError

RL_ENV_ID = "RotaryPendulumExtensibleRL-v0"
OBS_SCALE: tuple[float, ...] = (1.0, 0.2, 5.0, 0.5, 2.0, 0.1)
"""Factors on [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s, d m, i A] (``agents/config/ppo.yml``)."""
RL_DEFAULTS: dict[str, Any] = {
    "obs_mode": "state",
    "control_dt": 0.01,
    "physics_dt": 0.001,
    "sensors": "realistic",
    "episode_seconds": 20.0,
}
"""Base-env keyword arguments of ``RL_ENV_ID`` (the training env of the shipped models)."""


class ScaledObservation(
    gym.ObservationWrapper[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]],
    gym.utils.RecordConstructorArgs,
):
    """Multiply each observation component by a fixed factor (no running statistics).

    A fixed scale keeps the exported policy a pure function of the observation: the scale is
    folded into the first layer (``agents.numpy_policy``), and nothing needs to be carried
    between training and deployment but the weights.
    """

    def __init__(self, env: gym.Env[Any, Any], scale: Sequence[float]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, scale=[float(v) for v in scale])
        gym.ObservationWrapper.__init__(self, env)
        s = np.asarray(scale, dtype=np.float64)
        box = env.observation_space
        if not isinstance(box, spaces.Box) or s.shape != box.shape or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise InvalidOptionError(
                f"obs_scale: expected {getattr(box, 'shape', '?')} positive finite factors, found {list(scale)!r}"
            )
        self.scale = s
        self.observation_space = spaces.Box(
            (box.low * s).astype(np.float32), (box.high * s).astype(np.float32), dtype=np.float32
        )

    def observation(self, observation: NDArray[np.float32]) -> NDArray[np.float32]:
        return (observation * self.scale).astype(np.float32)


def make_rl_env(obs_scale: Sequence[float] = OBS_SCALE, **kwargs: Any) -> gym.Env[Any, Any]:
    """The entry point of ``RL_ENV_ID``: the base env with ``RL_DEFAULTS`` (``kwargs`` win),
    wrapped in ``ScaledObservation(obs_scale)``."""
    from rip_env.env import RotaryPendulumExtensibleEnv

    env = RotaryPendulumExtensibleEnv(**{**RL_DEFAULTS, **kwargs})
    return ScaledObservation(env, obs_scale)
