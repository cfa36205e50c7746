"""Bias-compensated least squares of the two-stage candidate (``agents.bias_compensation``,
``SelfTuningConfig(bias_compensation=True)``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from agents.bias_compensation import noise_gains, two_stage_noise
from agents.filters import discrete_filter
from agents.credibility import ST_N
from agents.self_tuning import TS_N_ARM, SelfTuningLQR, two_stage_fit
from agents.self_tuning_config import SelfTuningConfig
from rip_env.errors import InvalidOptionError
from tests.test_self_tuning_coulomb_sign import _G, _L1, _TRUTH, _two_stage_stats


def test_compensation_removes_the_attenuation_of_a_noisy_column() -> None:
    """Errors in variables: white noise of known variance on G2θ1 (σ1's column in the arm row,
    σ3's in the pendulum row) attenuates the two-stage least-squares estimate; subtracting
    N·Σ_v from the Gram matrices gives it back unbiased."""
    n, s = 20000, 2.5  # G2θ1 spread 5 rad/s², noise 2.5 rad/s²: attenuation ≈ 25 / 31.25
    stats = _two_stage_stats(n, 0, ddth1_noise=s).sum(axis=0)
    free = np.arange(6)
    plain = two_stage_fit(stats, _TRUTH, free, _L1, _G)
    arm, pend = np.zeros((9, 9)), np.zeros((3, 3))
    arm[0, 0] = n * s * s
    pend[1, 1] = n * s * s * _L1 * _L1 / 4.0
    comp = two_stage_fit(stats, _TRUTH, free, _L1, _G, (arm, pend))
    assert plain is not None and comp is not None
    assert plain[0] < 0.9 * _TRUTH[0], plain / _TRUTH  # attenuated (≈ 0.82; σ2, σ3 then ≈ 1.2-1.5 ×)
    assert abs(plain[1] / _TRUTH[1] - 1) > 0.2 and abs(plain[2] / _TRUTH[2] - 1) > 0.1
    # compensated: σ1, σ6 within 1 %; σ2, σ3, σ4 within their scatter over seeds (≈ ±5 %)
    np.testing.assert_allclose(comp[[0, 5]], _TRUTH[[0, 5]], rtol=0.01)
    np.testing.assert_allclose(comp[[1, 2, 3]], _TRUTH[[1, 2, 3]], rtol=0.05)
    # no noise: the compensation with a zero Σ_v is the plain fit
    z = two_stage_fit(stats, _TRUTH, free, _L1, _G, (0 * arm, 0 * pend))
    np.testing.assert_array_equal(z, plain)


@pytest.mark.parametrize("tau", [0.01, 0.03, 0.06])
def test_noise_gains_are_the_variance_of_filtered_white_noise(tau: float) -> None:
    """Σh1², Σh2² against the sample variance of G1, G2 of a long white sequence, Σh1h2 ≈ 0."""
    dt = 1e-3
    e = np.random.default_rng(0).normal(0.0, 1.0, 400000)
    s11, s22, s12 = noise_gains(tau, dt)
    v = [np.var(lfilter(*discrete_filter(k, tau, dt), e)[5000:]) for k in (1, 2)]
    assert v[0] == pytest.approx(s11, rel=0.02)
    assert v[1] == pytest.approx(s22, rel=0.02)
    assert abs(s12) < 1e-6 * math.sqrt(s11 * s22)


def test_two_stage_noise_scales_with_the_count_and_the_samples() -> None:
    q = 2 * math.pi / 4096
    arm, pend = two_stage_noise(1000, q, q, 0.03, 0.06, 1e-3, _L1)
    arm2, pend2 = two_stage_noise(2000, 2 * q, q, 0.03, 0.06, 1e-3, _L1)
    _, s22, _ = noise_gains(0.03, 1e-3)
    assert arm[0, 0] == pytest.approx(1000 * q * q / 12 * s22)
    assert arm2[0, 0] == pytest.approx(8 * arm[0, 0])  # twice the samples, twice the step
    assert arm2[3, 3] == pytest.approx(2 * arm[3, 3])  # the pendulum encoder's step unchanged
    assert pend2[1, 1] == pytest.approx(8 * pend[1, 1])
    assert np.count_nonzero(two_stage_noise(1000, 0.0, 0.0, 0.03, 0.06, 1e-3, _L1)[0]) == 0


def test_quantization_step_is_one_count_from_the_readings() -> None:
    q = 2 * math.pi / 4096
    t = np.arange(3000) * 1e-3
    th1, th2 = 0.3 * np.sin(2 * np.pi * 1.3 * t), 0.05 * np.sin(2 * np.pi * 0.7 * t + 1)
    agent = SelfTuningLQR(obs_mode="sensors", bias_compensation=True, nan_policy="hold")
    agent.reset()
    assert agent.encoder_steps == (0.0, 0.0)
    for a, b in zip(np.round(th1 / q) * q, np.round(th2 / q) * q):
        agent.predict(np.array([a, b, 0.0, 0.0], dtype=np.float32))
    assert agent.encoder_steps == pytest.approx((q, q), rel=1e-3)
    agent.reset()
    for a, b in zip(th1, th2):
        agent.predict(np.array([a, b, 0.0, 0.0], dtype=np.float32))
    assert max(agent.encoder_steps) < 1e-3 * q  # noise-free readings: about no correction
    agent.predict(np.array([math.nan, math.nan, 0.0, 0.0], dtype=np.float32))  # held: changes nothing
    assert max(agent.encoder_steps) < 1e-3 * q


def test_the_agent_finds_the_step_and_the_option_is_validated() -> None:
    import gymnasium as gym

    import rip_env  # noqa: F401  (registers the env)

    count = 2 * math.pi / 4096
    for sensors in ("realistic", "ideal"):
        env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", sensors=sensors)
        agent = SelfTuningLQR(obs_mode="sensors", bias_compensation=True)
        obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, 0.02, 0.0]})
        agent.reset()
        for _ in range(300):
            obs, *_ = env.step(agent.predict(obs)[0])
        q1, q2 = agent.encoder_steps
        total = np.zeros(agent.stats.shape[1])
        total[ST_N], total[TS_N_ARM] = 1000.0, 1000.0
        noise = agent._regressor_noise(total)
        assert noise is not None
        # N·Σ_v: the arm row's with the samples the Coulomb guard let in, the pendulum row's with all
        total[TS_N_ARM] = 500.0
        half = agent._regressor_noise(total)
        assert half is not None
        np.testing.assert_allclose(half[0], 0.5 * noise[0], rtol=1e-12)
        np.testing.assert_array_equal(half[1], noise[1])
        if sensors == "realistic":  # one count of the 4096-count encoders
            assert q1 == pytest.approx(count, rel=1e-3) and q2 == pytest.approx(count, rel=1e-3)
        else:  # noise-free: a step far below a count, Σ_v below 1e-4 of the realistic one
            assert 0 < q1 < 0.01 * count and 0 < q2 < 0.01 * count
    assert SelfTuningLQR(obs_mode="sensors")._regressor_noise(total) is None  # off by default
    with pytest.raises(InvalidOptionError, match="bias_compensation"):
        SelfTuningConfig(bias_compensation="yes")
    with pytest.raises(InvalidOptionError, match="bias_compensation: expected candidate='two-stage'"):
        SelfTuningConfig(bias_compensation=True, candidate="window-ls")
    with pytest.raises(InvalidOptionError, match="bias_compensation: expected candidate='two-stage'"):
        SelfTuningConfig(bias_compensation=True, regressor="paper")
