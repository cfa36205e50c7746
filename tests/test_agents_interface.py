"""The common agent interface: registry, SB3's evaluate_policy, batches and episode starts."""

from __future__ import annotations

import numpy as np
import pytest

import rip_env  # noqa: F401
from agents.base import Agent, InvalidObservationError
from agents.fixed_lqr import FixedLQR
from agents.oracle import OracleLQR
from agents.registry import make_agent
from agents.self_tuning import SelfTuningLQR
from rip_env.params import PlantParams, sigma

NAMES = ("fixed-lqr", "oracle-lqr", "self-tuning")


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
def test_registry_builds_protocol_agents(name: str, obs_mode: str) -> None:
    agent = make_agent(name, obs_mode=obs_mode)
    assert isinstance(agent, Agent)
    dim = 6 if obs_mode == "state" else 4
    a, state = agent.predict(np.zeros(dim, dtype=np.float32))
    assert a.shape == (1,) and a.dtype == np.float32 and state is None
    a, _ = agent.predict(np.zeros((1, dim), dtype=np.float32), episode_start=np.ones(1, bool))
    assert a.shape == (1, 1) and a.dtype == np.float32


@pytest.mark.parametrize("name", NAMES)
def test_evaluate_policy_keeps_pendulum_up(name: str) -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = make_vec_env(
        "RotaryPendulumExtensible-v0", n_envs=1, seed=0,
        env_kwargs={"obs_mode": "sensors", "max_episode_steps": 1500},
    )
    agent = make_agent(name, obs_mode="sensors")
    mean, _ = evaluate_policy(agent, venv, n_eval_episodes=2, deterministic=True)
    # 1.5 s alive earns at least 1.5 (reward ≥ control_dt per step alive)
    assert mean >= 1.5 * 1.9


def test_batch_keeps_one_state_per_env() -> None:
    agent = FixedLQR(obs_mode="sensors")
    single = FixedLQR(obs_mode="sensors")
    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.05, 0.05, (3, 4)).astype(np.float32)
    obs[:, 3] = 0.0
    for _ in range(5):
        a, _ = agent.predict(obs)
        b, _ = single.predict(obs[1])
        assert a.shape == (3, 1)
        assert a[1, 0] == b[0]
    # resetting env 1 only: it must then match a fresh agent
    fresh = FixedLQR(obs_mode="sensors")
    a, _ = agent.predict(obs, episode_start=np.array([False, True, False]))
    c, _ = fresh.predict(obs[1])
    assert a[1, 0] == c[0]


def test_episode_start_resets_self_tuning_state() -> None:
    agent = SelfTuningLQR(obs_mode="sensors", start_estimation=True)
    o = np.array([0.0, 0.01, 0.0, 0.0], dtype=np.float32)
    for _ in range(50):
        agent.predict(o)
    assert agent.time == pytest.approx(0.05)
    agent.predict(o[None], episode_start=np.array([True]))
    assert agent.time == pytest.approx(1e-3)


def test_oracle_redesigns_with_measured_extension() -> None:
    p = PlantParams()
    oracle = OracleLQR(obs_mode="sensors", params=p)
    oracle.predict(np.array([0.0, 0.0, 0.0, 0.4], dtype=np.float32))
    fixed = FixedLQR(obs_mode="sensors", sigma=sigma(p, np.float32(0.4)))
    np.testing.assert_allclose(oracle.gain, fixed.gain, rtol=1e-9)
    with pytest.raises(Exception, match="not an option"):
        OracleLQR(sigma=sigma(p, 0.0))


@pytest.mark.parametrize("cls", [FixedLQR, OracleLQR, SelfTuningLQR])
def test_bad_observations(cls: type) -> None:
    agent = cls(obs_mode="state")
    with pytest.raises(InvalidObservationError, match=r"expected shape \(6,\) or \(n, 6\)"):
        agent.predict(np.zeros(4))
    with pytest.raises(InvalidObservationError, match="expected finite"):
        agent.predict(np.array([np.nan, 0, 0, 0, 0, 0.0]))
    with pytest.raises(InvalidObservationError, match="episode_start"):
        agent.predict(np.zeros((2, 6)), episode_start=np.ones(3, bool))
