"""Episode length in seconds: the horizon follows control_dt in gym.make, gym.make_vec (every
mode) and the class itself; plain-dict params and sensors (issue 13, points 2 and 10)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rip_env
from rip_env import ENV_ID, InvalidOptionError, PlantParams, SensorParams
from rip_env.env import RotaryPendulumExtensibleEnv

# Hanging at rest with no command: nothing moves, so only truncation ends the episode.
HANGING = {"task": "hanging", "sensors": "ideal"}


def _steps_to_truncation(env: gym.Env, limit: int = 100_000) -> tuple[int, float]:
    env.reset(seed=0)
    zero = np.zeros(1, dtype=np.float32)
    for k in range(1, limit + 1):
        _, _, terminated, truncated, info = env.step(zero)
        assert not terminated
        if truncated:
            return k, float(info["time"])
    raise AssertionError("no truncation")


@pytest.mark.parametrize("dt, steps", [(1e-3, 20_000), (0.01, 2_000), (0.02, 1_000)])
def test_spec_max_episode_steps_follows_control_dt(dt: float, steps: int) -> None:
    env = gym.make(ENV_ID, control_dt=dt)
    assert env.spec is not None and env.spec.max_episode_steps == steps
    assert env.unwrapped.max_episode_steps == steps


def test_default_episode_is_20_simulated_seconds_at_20_ms() -> None:
    env = gym.make(ENV_ID, control_dt=0.02, **HANGING)
    assert _steps_to_truncation(env) == (1000, pytest.approx(20.0))
    # and again after the reset (the counter restarts)
    assert _steps_to_truncation(env)[0] == 1000


def test_episode_seconds_and_an_explicit_step_limit() -> None:
    assert _steps_to_truncation(gym.make(ENV_ID, control_dt=0.01, episode_seconds=0.5, **HANGING))[0] == 50
    # the class itself truncates too (no TimeLimit needed)
    assert _steps_to_truncation(RotaryPendulumExtensibleEnv(control_dt=0.01, episode_seconds=0.5, **HANGING))[0] == 50
    # gymnasium's max_episode_steps can shorten an episode, as a TimeLimit does
    env = gym.make(ENV_ID, control_dt=0.01, max_episode_steps=30, **HANGING)
    assert env.spec.max_episode_steps == 30 and _steps_to_truncation(env)[0] == 30
    # episode_seconds=None: only an explicit limit ends it
    env = gym.make(ENV_ID, episode_seconds=None, max_episode_steps=25_000, **HANGING)
    assert _steps_to_truncation(env)[0] == 25_000


@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
def test_vector_env_truncates_at_the_same_step(mode: str) -> None:
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, control_dt=0.02,
                       episode_seconds=0.4, **HANGING)
    vec.reset(seed=0)
    zero = np.zeros((2, 1), dtype=np.float32)
    for k in range(1, 21):
        _, _, terminated, truncated, _ = vec.step(zero)
        assert not terminated.any()
        assert truncated.all() == (k == 20), k
    if mode == "vector_entry_point":
        assert vec.unwrapped.max_episode_steps == 20 and vec.spec.max_episode_steps == 20
    vec.close()


def test_vector_env_default_horizon_follows_control_dt() -> None:
    vec = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point", control_dt=0.02)
    assert vec.unwrapped.max_episode_steps == 1000 and vec.spec.max_episode_steps == 1000
    vec = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point", max_episode_steps=50)
    assert vec.unwrapped.max_episode_steps == 50


@pytest.mark.parametrize(
    "seconds, match",
    [(0.0, "found 0.0"), (-1.0, "found -1.0"), (0.0155, r"multiple of control_dt = 0.01 s, found 0.0155"),
     ("20", "found '20'"), (float("inf"), "found inf")],
)
def test_bad_episode_seconds(seconds: object, match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        gym.make(ENV_ID, control_dt=0.01, episode_seconds=seconds)


def test_params_and_sensors_as_plain_dicts() -> None:
    env = gym.make(ENV_ID, params={"torque_constant": 0.4}, sensors={"current_noise_std": 0.05})
    assert env.unwrapped.params == PlantParams().replace(torque_constant=0.4)
    assert env.unwrapped.sensor_params == SensorParams().replace(current_noise_std=0.05)
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       params={"torque_constant": 0.4})
    assert vec.unwrapped._envs[1].params.torque_constant == 0.4


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"params": {"torque_konstant": 0.4}}, r"params: unknown PlantParams field\(s\) \['torque_konstant'\]"),
        ({"sensors": {"noise": 0.1}}, r"sensors: unknown SensorParams field\(s\) \['noise'\]"),
        ({"params": {"arm_inertia": -1.0}}, r"params: .*arm_inertia"),
        ({"params": [0.4]}, r"params: expected a PlantParams or a mapping of its fields, found \[0.4\]"),
    ],
)
def test_bad_dict_params_name_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        gym.make(ENV_ID, **kwargs)
