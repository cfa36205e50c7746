"""rip_env: rotary (Furuta) inverted pendulum with an extensible link.

``import rip_env`` registers ``RotaryPendulumExtensible-v0`` (the plant; 20 s episodes at any
control period, ``episode_seconds``) and ``RotaryPendulumExtensibleRL-v0`` (the same at 10 ms
with the scaled observation that the shipped SB3 models take, ``rip_env.rl``) with Gymnasium;
``gym.make("rip_env:RotaryPendulumExtensible-v0")`` imports it for you.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from rip_env.errors import InvalidActionError, InvalidOptionError, InvalidParameterError
from rip_env.jitcache import install_compile_notice
from rip_env.linear import linear_matrices, linearize
from rip_env.params import TABLE1_SIGMA, PlantParams, SensorParams, params_from_sigma, sigma

from rip_env.rl import RL_ENV_ID

ENV_ID = "RotaryPendulumExtensible-v0"
EPISODE_SECONDS = 20.0
"""Default episode length [s] of simulated time, at every control period."""
MAX_EPISODE_STEPS = 20_000
"""Steps of a default episode at the default 1 ms control period (``EPISODE_SECONDS / 1e-3``);
``env.spec.max_episode_steps`` gives it for the env's own period."""


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent)."""
    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="rip_env.env:RotaryPendulumExtensibleEnv",
            vector_entry_point="rip_env.vector:RotaryPendulumExtensibleVectorEnv",
            # No TimeLimit from the registry: the env truncates after episode_seconds, so the
            # horizon follows control_dt (the env's spec reports the step count).
            max_episode_steps=None,
        )
    if RL_ENV_ID not in registry:
        register(id=RL_ENV_ID, entry_point="rip_env.rl:make_rl_env", max_episode_steps=None)


register_envs()
# Before any kernel of rip_env or agents compiles: the one-line first-use notice (rip_env.jitcache).
install_compile_notice()

__all__ = [
    "ENV_ID",
    "EPISODE_SECONDS",
    "MAX_EPISODE_STEPS",
    "RL_ENV_ID",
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
