"""The commissioning pipeline (agents.pipeline): graph, hand-overs and a closed loop from
hanging to balanced on a plant that differs from the nominal one."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rip_env
from agents.base import InvalidObservationError
from agents.pipeline import GRAPH, CommissioningPipeline, PipelineConfig
from agents.registry import make_agent
from agents.swingup import SwingUpConfig
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams, sigma


def test_registry_builds_the_pipeline_for_the_swingup_task():
    agent = make_agent("self-tuning", task="swingup")
    assert isinstance(agent, CommissioningPipeline)
    assert agent.phase == "identify" and agent.identified is None
    assert not isinstance(make_agent("self-tuning"), CommissioningPipeline)


def test_graph_rows():
    assert GRAPH.rows() == [
        ("identify", "identified", "swing_up"),
        ("identify", "not_identified", "identify"),
        ("swing_up", "in_catch_region", "balance"),
        ("balance", "missed", "swing_up"),
    ]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task": "balance"}, "task"),
        ({"pipeline": PipelineConfig(miss_theta2=0.2)}, "hysteresis"),
        ({"swing": "fast"}, "SwingUpConfig"),
        ({"pipeline": {"miss_theta2": 1}}, "PipelineConfig"),
        ({"retune_period": "5"}, "retune_period"),
    ],
)
def test_bad_configuration_raises_at_construction(kwargs, match):
    with pytest.raises(InvalidOptionError, match=match):
        CommissioningPipeline(**kwargs)


@pytest.mark.parametrize("field, value", [("miss_theta2", -1.0), ("miss_theta2", math.nan),
                                          ("upright_delay", 0.0), ("upright_window", 1)])
def test_pipeline_config_fields_are_checked(field, value):
    with pytest.raises(InvalidOptionError, match=field):
        PipelineConfig(**{field: value})


def test_non_finite_observation_raises():
    agent = CommissioningPipeline()
    with pytest.raises(InvalidObservationError):
        agent.predict(np.array([0.0, math.nan, 0.0, 0.0], dtype=np.float32))


def _run(params: dict, seconds: float, **agent_kwargs):
    env = gym.make(rip_env.ENV_ID, obs_mode="sensors", task="swingup", max_episode_steps=int(seconds * 1000))
    agent = make_agent("self-tuning", task="swingup", **agent_kwargs)
    obs, info = env.reset(seed=3, options={"params": params})
    agent.reset()
    phases = []
    for _ in range(int(seconds * 1000)):
        obs, _, terminated, truncated, info = env.step(agent.predict(obs)[0])
        if not phases or phases[-1] != agent.phase:
            phases.append(agent.phase)
        if terminated or truncated:
            break
    return env, agent, info, phases, terminated


@pytest.mark.slow
def test_hanging_to_balanced_on_a_mismatched_plant():
    # pendulum +30 %, kτ −20 %, arm friction ×1.8: the nominal model is well off
    p = PlantParams()
    params = {"base_mass": p.base_mass * 1.3, "extension_mass": p.extension_mass * 1.3,
              "base_inertia": p.base_inertia * 1.3, "extension_inertia": p.extension_inertia * 1.3,
              "torque_constant": p.torque_constant * 0.8, "arm_viscous": p.arm_viscous * 1.8,
              "arm_coulomb": p.arm_coulomb * 1.8}
    env, agent, info, phases, terminated = _run(params, 12.0, pipeline=PipelineConfig(upright_window=True))
    assert not terminated
    assert phases[:3] == ["identify", "swing_up", "balance"], phases
    true0 = sigma(env.unwrapped.episode_params, 0.0)
    err = np.abs(agent.identified - true0) / true0
    assert np.all(err[:3] < 0.05), err
    assert abs(math.remainder(float(info["state"][2]), 2 * math.pi)) < 0.1
    assert agent.commissioned
    s = agent.summary()
    clipped = agent.identified.copy()
    clipped[3:] = np.maximum(clipped[3:], 0.0)
    assert s["sigma_hanging"] == clipped.tolist() and len(s["gain"]) == 4
    assert set(s["durations"]) >= {"identify", "swing_up", "upright_window"}
    # the balance holds σ1, σ6 at the values identified hanging, not the nominal ones
    assert agent.sigma_hat[0] == pytest.approx(agent.identified[0], rel=1e-12)
    assert agent.sigma_hat[5] == pytest.approx(agent.identified[5], rel=1e-12)


def test_missed_catch_swings_up_again():
    agent = CommissioningPipeline()
    agent._step_one(np.array([0.0, math.pi, 0.0, 0.0]))
    # pretend the identification has happened and the pendulum was caught
    s = sigma(PlantParams(), 0.0)
    agent.tuner.first_gain = agent.tuner.gain.copy()
    agent.tuner.rls.theta[:] = s
    agent.tuner._set_phase("hanging")
    agent._identification_done()
    assert agent.stage == "swing_up" and agent.identified is not None
    agent._switch("in_catch_region", 0.0)
    assert agent.stage == "balance"
    # the pendulum falls past miss_theta2: back to the swing-up on the next sample
    for _ in range(30):
        agent._step_one(np.array([0.0, 1.2, 0.0, 0.0]))
        if agent.stage == "swing_up":
            break
    assert agent.stage == "swing_up"
    assert [e[2] for e in agent.events] == ["identified", "in_catch_region", "missed"]


def test_identification_without_a_credible_estimate_repeats():
    agent = CommissioningPipeline()
    agent._step_one(np.array([0.0, math.pi, 0.0, 0.0]))
    agent.tuner._set_phase("hanging")  # the window closed, first_gain is None
    agent._identification_done()
    assert agent.stage == "identify" and agent.identified is None
    assert agent.tuner.phase == "identify"
    assert agent.events[-1][2] == "not_identified"


def test_graph_matches_the_docs():
    from tests.docs_tables import phase_table

    assert phase_table("Commissioning pipeline (`agents/pipeline.py`)") == dict(GRAPH.transitions)
