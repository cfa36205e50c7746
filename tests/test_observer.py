"""The Kalman observer of ``agents.observer``: its design against independent solvers, its
convergence on the noise-free linear plant, NaN handling, and the agents' estimator option."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg

from agents import filters, observer, state_estimator
from agents.base import InvalidObservationError
from agents.fixed_lqr import FixedLQR, design_gain
from agents.lqr import zoh
from agents.observer import (
    OX_ACTIVE,
    ObserverConfig,
    design_observer,
    observer_correct,
    observer_predict,
)
from agents.oracle import OracleLQR
from rip_env.errors import InvalidOptionError
from rip_env.jitcache import source_stamp
from rip_env.linear import C_OUTPUT, linear_matrices
from rip_env.params import PlantParams, sigma

L1, G, DT = 0.435, 9.81, 1e-3


def _reference_noise(sig: np.ndarray, cfg: ObserverConfig, dt: float) -> tuple[np.ndarray, ...]:
    """Ad, W, V of the module docstring, built with scipy's expm (independent of the kernel)."""
    a, b = linear_matrices(sig, L1, G)
    bw = np.hstack([b, np.eye(4)[:, [1, 3]]])
    ad, bwd = zoh(a, bw, dt)
    w = cfg.input_noise**2 * np.outer(bwd[:, 0], bwd[:, 0]) + cfg.accel_noise**2 * bwd[:, 1:] @ bwd[:, 1:].T
    v = np.diag(cfg.measurement_variances())
    return ad, bwd[:, :1], w, v


@pytest.mark.parametrize("d", [0.0, 0.3, 0.6])
@pytest.mark.parametrize("cfg", [ObserverConfig(), ObserverConfig(input_noise=1.0, accel_noise=3.0,
                                                                   counts_per_rev=(1024, 2048))])
def test_gain_equals_python_control_dlqe_and_scipy(d: float, cfg: ObserverConfig) -> None:
    sig = sigma(PlantParams(), d)
    des = design_observer(sig, L1, G, DT, cfg)
    ad, bd, w, v = _reference_noise(sig, cfg, DT)
    np.testing.assert_allclose(des.ad, ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(des.bd, bd, rtol=1e-12, atol=1e-15)
    # python-control's dlqe returns the predictor gain L = Ad P Cᵀ (C P Cᵀ + V)⁻¹ = Ad M
    l_ref, p_ref, e_ref = control.dlqe(ad, np.eye(4), C_OUTPUT, w, v)
    np.testing.assert_allclose(ad @ des.gain, l_ref, rtol=1e-8, atol=1e-9 * np.abs(l_ref).max())
    np.testing.assert_allclose(des.covariance, p_ref, rtol=1e-8, atol=1e-9 * np.abs(p_ref).max())
    p_scipy = scipy.linalg.solve_discrete_are(ad.T, C_OUTPUT.T, w, v)
    np.testing.assert_allclose(des.covariance, p_scipy, rtol=1e-8, atol=1e-9 * np.abs(p_scipy).max())
    m_ref = p_scipy @ C_OUTPUT.T @ np.linalg.inv(C_OUTPUT @ p_scipy @ C_OUTPUT.T + v)
    np.testing.assert_allclose(des.gain, m_ref, rtol=1e-8, atol=1e-9 * np.abs(m_ref).max())
    # same error poles (compared through the characteristic polynomial: pairs sort unstably)
    np.testing.assert_allclose(np.poly(des.poles).real, np.poly(e_ref).real, rtol=1e-8, atol=1e-10)
    assert np.all(np.abs(des.poles) < 1.0)


def test_error_converges_on_noise_free_plant() -> None:
    # the sampled linear plant itself, exact measurements, a stabilizing sampled LQR on the
    # estimate: the estimation error from a wrong initial estimate decays like the poles say
    sig = sigma(PlantParams(), 0.4)
    des = design_observer(sig, L1, G, DT)
    f = design_gain(sig, L1, G, design="sampled", dt=DT)
    od, ox, xf = des.od.copy(), np.zeros(6), np.zeros(4)
    ox[OX_ACTIVE] = 1.0
    x = np.array([0.05, -0.2, 0.03, 0.1])
    ox[:4] = 0.0  # the observer starts at zero
    errs = []
    for _ in range(1500):
        observer_correct(od, ox, x[0], x[2], False, xf)
        errs.append(float(np.abs(xf - x).max()))
        u = float(np.clip(-f @ xf, -4.0, 4.0))
        observer_predict(od, ox, xf, u)
        x = des.ad @ x + des.bd[:, 0] * u
    rate = float(np.max(np.abs(des.poles)))
    assert errs[0] > 1e-2
    assert errs[-1] < 1e-12
    # after 0.5 s the error is within a few times the slowest pole's decay
    assert errs[500] <= 50.0 * errs[0] * rate**500


def test_missing_measurement_is_a_pure_prediction() -> None:
    des = design_observer(sigma(PlantParams(), 0.0), L1, G, DT)
    ox = np.array([0.01, 0.2, -0.02, 0.3, 1.0, 1.0])
    xf = np.zeros(4)
    observer_correct(des.od, ox, math.nan, math.nan, True, xf)
    np.testing.assert_array_equal(xf, ox[:4])
    observer_predict(des.od, ox, xf, 0.5)
    np.testing.assert_allclose(ox[:4], des.ad @ xf + des.bd[:, 0] * 0.5, rtol=1e-14)


def test_theta2_innovation_wraps() -> None:
    des = design_observer(sigma(PlantParams(), 0.0), L1, G, DT)
    ox = np.array([0.0, 0.0, math.pi - 0.001, 0.0, 1.0, 1.0])
    a, b = np.zeros(4), np.zeros(4)
    observer_correct(des.od, ox, 0.0, -math.pi + 0.001, False, a)  # 2 mrad across the wrap
    ox2 = np.array([0.0, 0.0, -0.001, 0.0, 1.0, 1.0])
    observer_correct(des.od, ox2, 0.0, 0.001, False, b)
    np.testing.assert_allclose(a[[1, 3]], b[[1, 3]], rtol=1e-9)


def _run(agent, obs_seq):  # type: ignore[no-untyped-def]
    return [float(agent.predict(o)[0][0]) for o in obs_seq]


def test_agents_default_to_the_observer_and_switch_back() -> None:
    for cls in (FixedLQR, OracleLQR):
        assert cls().estimator_kind == "kalman"
        assert cls(estimator="filter").estimator_kind == "filter"
    # with estimator="filter" the commands are those of the G1 filters alone
    obs = [np.array([0.001 * k, 0.002 * math.sin(0.01 * k), 0.0, 0.0]) for k in range(200)]
    a_f, a_k = FixedLQR(estimator="filter"), FixedLQR()
    ref = FixedLQR(estimator="filter")
    u_f, u_k = _run(a_f, obs), _run(a_k, obs)
    from agents.fixed_lqr import feedback_step

    est = ref.estimator
    u_ref = [feedback_step(est.fb, est.es, est.io, est.xhat, ref.gain, o[0], o[1], 0.0, ref.i_max) for o in obs]
    np.testing.assert_array_equal(u_f, np.float32(u_ref))  # predict returns float32
    assert not np.allclose(u_k, u_f)


def test_bad_estimator_options() -> None:
    with pytest.raises(InvalidOptionError, match=r"estimator: expected one of \('kalman', 'filter'\)"):
        FixedLQR(estimator="luenberger")
    with pytest.raises(InvalidOptionError, match="observer: expected an ObserverConfig"):
        FixedLQR(observer={"input_noise": 1.0})
    with pytest.raises(InvalidOptionError, match="counts_per_rev"):
        ObserverConfig(counts_per_rev=(4096, 0))
    with pytest.raises(InvalidOptionError, match="accel_noise"):
        ObserverConfig(accel_noise=-1.0)
    with pytest.raises(InvalidOptionError, match="switch_angle"):
        ObserverConfig(switch_angle=0.0)
    with pytest.raises(InvalidOptionError, match="at least one positive"):
        ObserverConfig(input_noise=0.0, accel_noise=0.0)


def test_nan_measurement_policies() -> None:
    good = np.array([0.0, 0.01, 0.0, 0.0])
    bad = np.array([math.nan, 0.01, 0.0, 0.0])
    agent = FixedLQR()
    agent.predict(good)
    with pytest.raises(InvalidObservationError, match="finite angles"):
        agent.predict(bad)
    hold = FixedLQR(nan_policy="hold")
    for _ in range(5):
        hold.predict(good)
    pred = hold.ox[:4].copy()
    u = hold.predict(bad)[0][0]
    assert math.isfinite(u)
    # the held sample used the observer's prediction, not the stale measurement
    np.testing.assert_array_equal(hold.estimator.xhat, pred)
    assert u == pytest.approx(float(np.clip(-hold.gain @ pred, -hold.i_max, hold.i_max)), rel=1e-6)


def test_switches_to_filters_away_from_upright_and_back() -> None:
    agent = FixedLQR(observer=ObserverConfig(switch_angle=0.1))
    for th2 in (0.0, 0.02, 0.05):
        agent.predict(np.array([0.0, th2, 0.0, 0.0]))
    assert agent.ox[OX_ACTIVE] == 1.0
    agent.predict(np.array([0.0, 0.2, 0.0, 0.0]))
    assert agent.ox[OX_ACTIVE] == 0.0
    # outside the band x̂ is the filters' estimate: θ2 is the measured angle itself
    assert agent.estimator.xhat[2] == pytest.approx(0.2)
    agent.predict(np.array([0.0, 0.05, 0.0, 0.0]))
    assert agent.ox[OX_ACTIVE] == 1.0


def test_oracle_redesigns_the_observer_with_the_gain() -> None:
    agent = OracleLQR()
    agent.predict(np.array([0.0, 0.0, 0.0, 0.5]))
    ref = design_observer(sigma(PlantParams(), 0.5), L1, G, DT)
    np.testing.assert_allclose(agent.od, ref.od, rtol=1e-12)


def test_kernels_are_source_stamped() -> None:
    from agents.fixed_lqr import kalman_feedback_step

    stamp = source_stamp(observer, state_estimator, filters)
    assert [c.cell_contents for c in kalman_feedback_step.py_func.__closure__] == [stamp]
    assert [c.cell_contents for c in observer.switched_step.py_func.__closure__] == [
        source_stamp(state_estimator, filters)
    ]
