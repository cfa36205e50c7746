"""The upright regressor's time constants scaled to the encoders seen
(``SelfTuningConfig.filter_reference_counts``, ``SelfTuningLQR.filter_scale``).

- the kernel's encoder step (the smallest non-zero change of each reading) is one count of a
  quantized stream; the factor is (q / q_ref)^(2/5), 1 for the reference encoder, finer ones,
  ideal readings or with the option off;
- a coarse encoder restarts the bank once, while no window is open, with the scaled τf, τp and
  Coulomb guard, and the kernel then skips the RLS and the statistics for 5τf;
- the option is validated.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.self_tuning import S_Q1, S_Q2, S_RUNMIN, S_WARM, SelfTuningLQR
from agents.self_tuning_config import SelfTuningConfig
from rip_env.errors import InvalidOptionError

DT = 1e-3


def _drive(counts: int | None, n: int = 400, **kw: object) -> SelfTuningLQR:
    """The agent after n samples of a small arm and pendulum motion read by encoders of
    ``counts`` per revolution (None: unquantized readings)."""
    agent = SelfTuningLQR(obs_mode="sensors", **kw)
    agent.reset()
    t = np.arange(n) * DT
    th1 = 0.02 * np.sin(2 * np.pi * 1.3 * t)
    th2 = 0.01 * np.sin(2 * np.pi * 0.9 * t + 0.5)
    if counts is not None:
        q = 2 * np.pi / counts
        th1, th2 = q * np.round(th1 / q), q * np.round(th2 / q)
    for a, b in zip(th1, th2):
        agent.predict(np.array([a, b, 0.0, 0.0], dtype=np.float32))
    return agent


@pytest.mark.parametrize("counts", [1024, 512, 4096, 16384])
def test_encoder_step_and_factor(counts: int) -> None:
    agent = _drive(counts)
    q = 2 * np.pi / counts
    assert agent.sc[S_Q1] == pytest.approx(q, rel=1e-3) and agent.sc[S_Q2] == pytest.approx(q, rel=1e-3)
    assert agent.filter_scale() == pytest.approx(max(1.0, (4096 / counts) ** 0.4), rel=1e-3)


def test_coarse_encoder_restarts_the_bank_once_with_scaled_filters() -> None:
    agent = _drive(1024)
    s = (4096 / 1024) ** 0.4  # 1.74
    events = [e for e in agent.events if e["event"] == "filters"]
    assert len(events) == 1 and f"× {s:.2f}" in events[0]["reason"]
    assert agent._fscale == pytest.approx(s, rel=1e-3)
    # the bank's coefficients are those of the scaled time constants, the guard is scaled
    ref = SelfTuningLQR(obs_mode="sensors", tau_f=0.03 * agent._fscale, pendulum_tau_f=0.06 * agent._fscale)
    np.testing.assert_allclose(agent.fb[:, :8], ref.fb[:, :8], rtol=1e-12)
    assert agent.sc[S_RUNMIN] == round(agent._fscale * 0.09 / DT)
    # a new episode starts from the configured filters again
    agent.reset()
    assert agent._fscale == 1.0
    np.testing.assert_array_equal(agent.fb[:, :8], SelfTuningLQR(obs_mode="sensors").fb[:, :8])


def test_reference_encoder_ideal_readings_and_the_option_off_keep_the_filters() -> None:
    base = SelfTuningLQR(obs_mode="sensors").fb[:, :8]
    for agent in (_drive(4096), _drive(None), _drive(1024, filter_reference_counts=None)):
        assert agent.filter_scale() == pytest.approx(1.0, abs=1e-3)
        assert not any(e["event"] == "filters" for e in agent.events)
        np.testing.assert_array_equal(agent.fb[:, :8], base)


def test_the_kernel_waits_for_the_restarted_bank() -> None:
    agent = SelfTuningLQR(obs_mode="sensors")
    agent.reset()
    q = 2 * np.pi / 1024
    k = 0
    while not any(e["event"] == "filters" for e in agent.events):
        t = k * DT
        th1 = q * round(0.02 * math.sin(2 * math.pi * 1.3 * t) / q)
        th2 = q * round(0.01 * math.sin(2 * math.pi * 0.9 * t + 0.5) / q)
        agent.predict(np.array([th1, th2, 0.0, 0.0], dtype=np.float32))
        k += 1
        assert k < 2000
    warm = agent.sc[S_WARM]
    assert warm == math.ceil(5 * agent._fscale * 0.03 / DT)
    # while the bank settles the RLS does not move, even with a window open
    agent._start_estimation("test")
    theta = agent.rls.theta.copy()
    for j in range(20):
        agent.predict(np.array([0.001 * j, 0.0015, 0.0, 0.0], dtype=np.float32))
    np.testing.assert_array_equal(agent.rls.theta, theta)
    assert agent.sc[S_WARM] == warm - 20


def test_filter_reference_counts_is_validated() -> None:
    assert SelfTuningConfig().filter_reference_counts == 4096
    for bad in (0, 1, 4096.0, "4096", True):
        with pytest.raises(InvalidOptionError, match="filter_reference_counts"):
            SelfTuningConfig(filter_reference_counts=bad)


def test_fast_unquantized_readings_are_not_taken_for_a_coarse_encoder() -> None:
    # readings that change by several milliradians every sample (their smallest change so far
    # is larger than a 4096-count step) but never stand still: not quantized, no restart
    agent = SelfTuningLQR(obs_mode="sensors")
    agent.reset()
    t = np.arange(2000) * DT
    th1 = 0.3 * np.sin(2 * np.pi * 0.7 * t) + 0.1 * np.sin(2 * np.pi * 3.1 * t + 0.4)
    th2 = 0.05 * np.sin(2 * np.pi * 1.3 * t + 1.0) + 0.02 * np.sin(2 * np.pi * 4.3 * t)
    for k in range(12):  # past the first supervision tick
        agent.predict(np.array([th1[k], th2[k], 0.0, 0.0], dtype=np.float32))
    assert agent.sc[S_Q1] > 2 * np.pi / 4096  # the smallest change so far: more than a count
    for k in range(12, t.size):
        agent.predict(np.array([th1[k], th2[k], 0.0, 0.0], dtype=np.float32))
    assert agent.filter_scale() == 1.0
    assert not any(e["event"] == "filters" for e in agent.events)
