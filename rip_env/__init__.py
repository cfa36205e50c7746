"""rip_env: rotary (Furuta) inverted pendulum with an extensible link.

``import rip_env`` registers ``RotaryPendulumExtensible-v0`` with Gymnasium;
``gym.make("rip_env:RotaryPendulumExtensible-v0")`` imports it for you.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from rip_env.errors import InvalidActionError, InvalidOptionError, InvalidParameterError
from rip_env.linear import linear_matrices, linearize
from rip_env.params import TABLE1_SIGMA, PlantParams, SensorParams, params_from_sigma, sigma

ENV_ID = "RotaryPendulumExtensible-v0"
MAX_EPISODE_STEPS = 20_000
"""Default TimeLimit: 20 s at the default 1 ms control period."""


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent)."""
    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="rip_env.env:RotaryPendulumExtensibleEnv",
            vector_entry_point="rip_env.vector:RotaryPendulumExtensibleVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
        )


register_envs()

__all__ = [
    "ENV_ID",
    "MAX_EPISODE_STEPS",
    "TABLE1_SIGMA",
    "InvalidActionError",
    "InvalidOptionError",
    "InvalidParameterError",
    "PlantParams",
    "SensorParams",
    "linear_matrices",
    "linearize",
    "params_from_sigma",
    "register_envs",
    "sigma",
]
