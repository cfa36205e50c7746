"""The Kalman observer as the feedback estimate of the self-tuning agent, the pipeline and the
swing-up baseline's balance stage (issue 17): design and redesign against scipy, convergence on
the noise-free sampled plant, the ``estimator="filter"`` option reproducing the estimator from
before the observer, NaN measurements, and the option's validation."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg

import rip_env  # noqa: F401  (registers the env)
from agents.base import InvalidObservationError
from agents.observer import OX_ACTIVE, ObserverConfig
from agents.self_tuning import SelfTuningLQR
from agents.self_tuning_config import SelfTuningConfig
from agents.state_estimator import StateEstimator
from agents.swingup_agent import SwingUpFixedLQR
from rip_env.errors import InvalidOptionError
from rip_env.linear import C_OUTPUT, linear_matrices
from rip_env.params import PlantParams, sigma

P = PlantParams()
L1, G, DT = P.arm_length, P.gravity, 1e-3


def _scipy_observer(sig: np.ndarray, cfg: ObserverConfig = ObserverConfig(), dt: float = DT):
    """Ad, Bd, M of the steady-state Kalman filter, from scipy's expm and solve_discrete_are
    (independent of ``agents.lqr`` / ``agents.observer``)."""
    a, b = linear_matrices(sig, L1, G)
    bw = np.hstack([b, np.eye(4)[:, [1, 3]]])
    big = np.zeros((7, 7))
    big[:4, :4], big[:4, 4:] = a, bw
    e = scipy.linalg.expm(big * dt)
    ad, bwd = e[:4, :4], e[:4, 4:]
    w = cfg.input_noise**2 * np.outer(bwd[:, 0], bwd[:, 0]) + cfg.accel_noise**2 * bwd[:, 1:] @ bwd[:, 1:].T
    v = np.diag(cfg.measurement_variances())
    p = scipy.linalg.solve_discrete_are(ad.T, C_OUTPUT.T, w, v)
    m = p @ C_OUTPUT.T @ np.linalg.inv(C_OUTPUT @ p @ C_OUTPUT.T + v)
    return ad, bwd[:, :1], m


def _od_parts(od: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return od[:16].reshape(4, 4), od[16:20].reshape(4, 1), od[20:28].reshape(4, 2)


def _assert_design(od: np.ndarray, sig: np.ndarray) -> None:
    ad, bd, m = _scipy_observer(sig)
    ad_, bd_, m_ = _od_parts(od)
    np.testing.assert_allclose(ad_, ad, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(bd_, bd, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(m_, m, rtol=1e-7, atol=1e-9 * np.abs(m).max())


def test_observer_is_the_default_and_is_redesigned_with_every_gain() -> None:
    agent = SelfTuningLQR()
    assert agent.config.estimator == "kalman"
    _assert_design(agent.od, agent.sigma_nominal)
    # a redesign on another σ installs the observer of that σ (frictions clipped at 0, as the gain)
    sig = sigma(P, 0.5) * np.array([1.0, 1.1, 1.05, 1.0, 1.0, 1.0])
    sig[4] = -0.01  # a negative friction estimate: designed on 0
    ok, why = agent.try_redesign(sig)
    assert ok, why
    clipped = sig.copy()
    clipped[4] = 0.0
    _assert_design(agent.od, clipped)
    # a hand-over redesigns it on the model behind the handed-over gain and restarts it
    model = sigma(P, 0.3)
    agent.ox[OX_ACTIVE] = 1.0
    agent.enter_balance(agent.gain, sigma=model, extension=0.3)
    _assert_design(agent.od, model)
    assert agent.ox[OX_ACTIVE] == 0.0
    agent.reset()
    np.testing.assert_array_equal(agent.od, agent.nominal_od)


def test_observer_error_converges_on_the_noise_free_sampled_plant() -> None:
    # the agent's own sampled linear model as the plant, exact angles, the agent's commands:
    # after the bumpless entry (the observer starts from the filters' estimate) the estimation
    # error decays to round-off while the state is still far from 0
    agent = SelfTuningLQR()
    ad, bd, _ = _scipy_observer(agent.sigma_nominal)
    x = np.array([0.02, 0.3, 0.03, -0.4])
    errs, norms = [], []
    for _ in range(1200):
        u, _ = agent.predict(np.array([x[0], x[2], 0.0, 0.0]))
        errs.append(float(np.abs(agent.estimator.xhat - x).max()))
        norms.append(float(np.abs(x).max()))
        x = ad @ x + bd[:, 0] * float(u[0])
    assert agent.ox[OX_ACTIVE] == 1.0 and agent.phase == "balance"
    assert errs[0] > 0.1  # the filters start from zero velocity
    # error poles at ≈ 24 rad/s and faster: e^(-24 s⁻¹ · 1 s) ≈ 4e-11
    assert max(errs[1000:]) < 1e-9 and min(norms[1000:]) > 0.1


def test_filter_option_is_the_g1_filters_exactly() -> None:
    agent = SelfTuningLQR(estimator="filter")
    ref = StateEstimator(agent.estimator.tau_v, DT, 0.0)
    for k in range(300):
        o = np.array([0.001 * math.sin(0.03 * k), 0.002 * math.cos(0.05 * k), 0.0, 0.0])
        agent.predict(o)
        np.testing.assert_array_equal(agent.estimator.xhat, ref.update(o[0], o[1]))
    assert agent.ox[OX_ACTIVE] == 0.0


def _golden_run(**kw: object) -> tuple[np.ndarray, SelfTuningLQR]:
    env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", sensors="realistic", max_episode_steps=5000)
    obs, _ = env.reset(seed=3, options={"extension": {"profile": "ramp", "start": 0.0, "end": 0.2, "t0": 0.5,
                                                      "duration": 1.0}})
    agent = SelfTuningLQR(**kw)
    us = []
    for _ in range(3000):
        u, _ = agent.predict(obs)
        us.append(float(u[0]))
        obs, _, term, trunc, _ = env.step(u)
        assert not (term or trunc)
    env.close()
    return np.array(us), agent


def test_filter_option_reproduces_the_agent_before_the_observer() -> None:
    # the commands of the self-tuning agent before the observer existed (commit 79e6d3c, same
    # script): balance, an extension trigger, a window, a redesign; with that commit's
    # identification settings (one τf for both rows, the RLS σ̂ as the window's candidate),
    # which later became options
    us, agent = _golden_run(estimator="filter", pendulum_tau_f=None, candidate="rls", coulomb_sign="fast")
    assert [e["event"] for e in agent.events] == ["trigger", "estimate", "redesign"]
    before = [0.8745865821838379, 0.2691594958305359, 0.047935497015714645, -0.08927783370018005,
              -1.2660692930221558, -0.16032707691192627]
    np.testing.assert_allclose(us[[499, 999, 1499, 1999, 2499, 2999]], before, rtol=1e-6, atol=1e-6)
    assert float(np.abs(us).sum()) == pytest.approx(1777.7638925128267, rel=1e-6)


def test_estimation_windows_use_the_filters_so_table_3_is_unchanged() -> None:
    # a window open from the first sample (Table 3's protocol): the observer never runs, the
    # commands are those of estimator="filter" exactly
    env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", sensors="realistic", max_episode_steps=3000)
    runs = []
    for est in ("kalman", "filter"):
        obs, _ = env.reset(seed=1)
        agent = SelfTuningLQR(estimator=est, start_estimation=True, auto_redesign=False)
        us = []
        for _ in range(1500):
            u, _ = agent.predict(obs)
            us.append(float(u[0]))
            assert agent.ox[OX_ACTIVE] == 0.0
            obs, *_ = env.step(u)
        runs.append(np.array(us))
    env.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_nan_measurement_skips_the_correction() -> None:
    agent = SelfTuningLQR(nan_policy="hold")
    for k in range(200):
        agent.predict(np.array([0.001 * math.sin(0.02 * k), 0.002, 0.0, 0.0]))
    assert agent.ox[OX_ACTIVE] == 1.0
    prior = agent.ox[:4].copy()
    u, _ = agent.predict(np.array([math.nan, 0.002, 0.0, 0.0]))
    # a missing measurement: x̂ is the model's prediction for that sample
    np.testing.assert_array_equal(agent.estimator.xhat, prior)
    assert math.isfinite(float(u[0]))
    with pytest.raises(InvalidObservationError, match="expected finite"):
        SelfTuningLQR().predict(np.array([0.0, math.nan, 0.0, 0.0]))


def test_estimator_option_is_validated() -> None:
    with pytest.raises(InvalidOptionError, match=r"estimator: expected one of \['kalman', 'filter'\], found 'ekf'"):
        SelfTuningConfig(estimator="ekf")
    with pytest.raises(InvalidOptionError, match="observer: expected a ObserverConfig, found 0.3"):
        SelfTuningLQR(observer=0.3)
    cfg = SelfTuningConfig(observer=ObserverConfig(switch_angle=0.2))
    assert SelfTuningLQR(config=cfg)._switch == 0.2


def test_pipeline_balance_stage_uses_the_observer() -> None:
    from agents.registry import make_agent

    pipe = make_agent("self-tuning", task="swingup", obs_mode="sensors")
    assert pipe.tuner.config.estimator == "kalman"
    filt = make_agent("self-tuning", task="swingup", obs_mode="sensors", estimator="filter")
    assert filt.tuner.config.estimator == "filter"


def test_swingup_baseline_balance_stage_observer() -> None:
    from agents.balance_stage import kalman_balance_step

    agent = SwingUpFixedLQR(task="balance", nan_policy="hold")
    assert agent.balance.observer is not None
    _assert_design(agent.balance.od, sigma(P, 0.0))
    filt = SwingUpFixedLQR(task="balance", estimator="filter")
    assert filt.balance.observer is None
    ad, bd, _ = _scipy_observer(sigma(P, 0.0))
    x = np.array([0.01, 0.1, 0.02, -0.2])
    for _ in range(1200):
        u, _ = agent.predict(np.array([x[0], x[2], 0.0, 0.0]))
        err = np.abs(agent.estimator.xhat - x).max()
        x = ad @ x + bd[:, 0] * float(u[0])
    assert agent.phase == "balance" and agent.balance.ox[OX_ACTIVE] == 1.0
    assert err < 1e-9 < 1e-3 < np.abs(x).max()
    prior = agent.balance.ox[:4].copy()
    agent.predict(np.array([math.nan, x[2], 0.0, 0.0]))
    np.testing.assert_array_equal(agent.estimator.xhat, prior)
    # compiled equals py_func
    st = agent.balance
    e1, e2 = StateEstimator(), StateEstimator()
    ox1, ox2 = st.ox.copy() * 0.0, st.ox.copy() * 0.0
    s1, s2 = st.st.copy(), st.st.copy()
    rng = np.random.default_rng(0)
    th1, th2 = 0.0, 0.1
    for _ in range(300):
        th1 += rng.normal(0, 0.01)
        th2 += rng.normal(0, 0.02)
        a = kalman_balance_step(st.cfg, s1, e1.fb, e1.es, e1.io, e1.xhat, st.od, ox1, th1, th2, False, st.switch)
        b = kalman_balance_step.py_func(st.cfg, s2, e2.fb, e2.es, e2.io, e2.xhat, st.od, ox2, th1, th2, False,
                                        st.switch)
        assert a == pytest.approx(b, rel=1e-12, abs=1e-12)
    with pytest.raises(InvalidOptionError, match="estimator: expected one of"):
        SwingUpFixedLQR(estimator="ekf")
