"""make_agent(name, env=env): the agent takes the env's settings; mismatches raise (issue 13, point 6)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents.registry import AgentEnvMismatchError, make_agent
from rip_env import ENV_ID, PlantParams
from rip_env.errors import InvalidOptionError


def test_agent_takes_obs_mode_control_dt_and_params_from_the_env() -> None:
    p = PlantParams().replace(torque_constant=0.45)
    env = gym.make(ENV_ID, control_dt=0.01, obs_mode="state", params=p)
    agent = make_agent("fixed-lqr", env=env)
    assert agent.obs_mode == "state" and agent.control_dt == pytest.approx(0.01)
    assert make_agent("fixed-lqr", env).obs_mode == "state"  # env positional too
    # the same agent built by hand, designed from the same plant: same command
    ref = make_agent("fixed-lqr", obs_mode="state", control_dt=0.01, params=p)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(agent.predict(obs)[0], ref.predict(obs)[0])


def test_self_tuning_on_a_10_ms_state_env_balances() -> None:
    # the case: before, make_agent("self-tuning", obs_mode="state") assumed 1 ms and fell
    env = gym.make(ENV_ID, control_dt=0.01, episode_seconds=3.0)
    agent = make_agent("self-tuning", env=env)
    obs, _ = env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, _ = env.step(agent.predict(obs)[0])
    assert truncated and not terminated


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"obs_mode": "sensors"}, r"obs_mode: expected the env's 'state', found 'sensors'"),
        ({"control_dt": 1e-3}, r"control_dt: expected the env's 0.01, found 0.001"),
        ({"params": PlantParams().replace(torque_constant=0.4)}, r"params: expected the env's PlantParams\("),
        ({"task": "hanging"}, r"task: expected the env's 'balance', found 'hanging'"),
    ],
)
def test_mismatching_values_name_both(kwargs: dict, match: str) -> None:
    env = gym.make(ENV_ID, control_dt=0.01)
    with pytest.raises(AgentEnvMismatchError, match=match):
        make_agent("fixed-lqr", env=env, **kwargs)
    # matching values are fine
    make_agent("fixed-lqr", env=env, obs_mode="state", control_dt=0.01)


def test_vector_env_and_observation_wrappers() -> None:
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", control_dt=0.005)
    assert make_agent("fixed-lqr", env=vec).control_dt == pytest.approx(0.005)
    rl = gym.make("RotaryPendulumExtensibleRL-v0")  # scaled observation: not what agents read
    with pytest.raises(InvalidOptionError, match="found a wrapper that changes it"):
        make_agent("fixed-lqr", env=rl)
    assert make_agent("fixed-lqr", env=rl.unwrapped).control_dt == pytest.approx(0.01)


def test_the_env_task_goes_to_a_factory_that_declares_it(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    import types

    from agents import registry

    seen: dict[str, object] = {}
    mod = types.ModuleType("_task_agents")

    def make(*, obs_mode: str, control_dt: float, params: PlantParams, task: str) -> object:
        seen.update(obs_mode=obs_mode, control_dt=control_dt, task=task)
        return object()

    mod.make = make  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "_task_agents", mod)
    monkeypatch.setitem(registry.AGENTS, "task-aware", "_task_agents:make")
    make_agent("task-aware", env=gym.make(ENV_ID, task="hanging", control_dt=0.002))
    assert seen == {"obs_mode": "state", "control_dt": 0.002, "task": "hanging"}
    # a factory without a task parameter is not handed one (nor refused)
    assert make_agent("fixed-lqr", env=gym.make(ENV_ID, task="hanging")).obs_mode == "state"
