"""The pendulum row's own regressor filter (``pendulum_tau_f``) and the bias it removes (issue 11).

Two checks:

- the kernel's regressor against an independent computation with ``scipy.signal.lfilter`` of
  the same filters (12)-(13): the pendulum row (second column of Φ) is the τp-filtered
  pendulum equation, the arm row stays τf-filtered;
- errors-in-variables: with a quantized pendulum encoder (4096 counts/rev) and a small
  excitation, σ̂2 and σ̂3 shrink together when the pendulum row shares the arm row's τf (the
  quantization noise in its θ̈2 column acts as a penalty on their common scale); with the
  slower pendulum-row filter they come out within the tolerance.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.signal import lfilter, lfilter_zi

import rip_env  # noqa: F401  (registers the env)
from agents.excitation import ExcitationConfig
from agents.filters import discrete_filter
from agents.self_tuning import SelfTuningLQR
from agents.self_tuning_config import SelfTuningConfig
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams, sigma

DT = 1e-3
L1, G = 0.435, 9.81


def _filt(kind: int, tau: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """G_kind(τ) of the record x, from its steady state at x[0] (G1, G2 of a constant are 0)."""
    b, a = discrete_filter(kind, tau, DT)
    if kind == 0:
        return lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])[0]
    return lfilter(b, a, x - x[0])


def _reference_rows(th1: NDArray[np.float64], th2: NDArray[np.float64], tau_f: float, tau_p: float,
                    tau_s: float = 1e-3) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(arm-row entries σ1..σ4, pendulum-row entries σ2, σ3, σ5) of the "products" regressor, (n, 4), (n, 3).

    Written from the equations of motion, independently of the kernel: each row is G0 of its
    equation, linear parts filtered exactly (G2θ), the nonlinear remainders filtered as products
    of fast (τs) derivatives, every signal delayed by the fast filters' 3τs lag.
    """
    d = int(round(3 * tau_s / DT))

    def delay(v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate((np.full(d, v[0]), v[:-d]))

    w1, b1 = _filt(1, tau_s, th1), _filt(2, tau_s, th1)
    w2, b2 = _filt(1, tau_s, th2), _filt(2, tau_s, th2)
    s, c = np.sin(delay(th2)), np.cos(delay(th2))
    arm = np.stack((
        delay(_filt(2, tau_f, th1)),
        _filt(0, tau_f, s * s * b1 + 2 * s * c * w1 * w2),
        L1 * (_filt(0, tau_f, s * w2 * w2 + (1 - c) * b2) - delay(_filt(2, tau_f, th2))) / 2,
        delay(_filt(1, tau_f, th1)),
    ), axis=1)
    pend = np.stack((
        delay(_filt(2, tau_p, th2)) - _filt(0, tau_p, s * c * w1 * w1),
        -L1 * (delay(_filt(2, tau_p, th1)) - _filt(0, tau_p, (1 - c) * b1)) / 2 - G * _filt(0, tau_p, s),
        delay(_filt(1, tau_p, th2)),
    ), axis=1)
    return arm, pend


@pytest.mark.parametrize("tau_p", [0.06, None])
def test_regressor_rows_match_an_independent_filter_computation(tau_p: float | None) -> None:
    t = np.arange(3000) * DT
    th1 = 0.3 * np.sin(2 * np.pi * 0.7 * t) + 0.1 * np.sin(2 * np.pi * 3.1 * t + 0.4)
    th2 = 0.05 * np.sin(2 * np.pi * 1.3 * t + 1.0) + 0.02 * np.sin(2 * np.pi * 4.3 * t)
    # the fast Coulomb sign: the regressor delayed by the fast filters' lag alone (the centred
    # sign's: tests/test_self_tuning_coulomb_sign.py)
    agent = SelfTuningLQR(obs_mode="sensors", tau_f=0.03, pendulum_tau_f=tau_p, coulomb_sign="fast")
    agent.reset()
    phi = np.zeros((t.size, 6, 2))
    for k in range(t.size):
        agent.predict(np.array([th1[k], th2[k], 0.0, 0.0], dtype=np.float32))
        phi[k] = agent.phi
    th1_32, th2_32 = th1.astype(np.float32).astype(np.float64), th2.astype(np.float32).astype(np.float64)
    arm, pend = _reference_rows(th1_32, th2_32, 0.03, 0.03 if tau_p is None else tau_p)
    k0 = 500  # past the start-up transients
    np.testing.assert_allclose(phi[k0:, :4, 0], arm[k0:], rtol=0, atol=1e-6 * np.abs(arm).max())
    np.testing.assert_allclose(phi[k0:, [1, 2, 4], 1], pend[k0:], rtol=0, atol=1e-6 * np.abs(pend).max())
    if tau_p is not None:
        # and the pendulum row is not the τf-filtered one
        _, pend_f = _reference_rows(th1_32, th2_32, 0.03, 0.03)
        assert np.abs(phi[k0:, 1, 1] - pend_f[k0:, 0]).max() > 0.05 * np.abs(pend_f[:, 0]).max()


def _window_estimate(pendulum_tau_f: float | None, seed: int) -> NDArray[np.float64]:
    """Relative error of σ̂ after 8 s of one estimation window on the default plant at d = 0.45 m,
    realistic sensors, a 0.5 A excitation, the gain and σ1, σ6 from the true σ; the fast Coulomb
    sign, with which these figures were measured (the centred one removes most of what is left:
    docs/agents.md)."""
    d = 0.45
    s_true = np.asarray(sigma(PlantParams(), d))
    env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", max_episode_steps=10**6,
                   extension={"profile": "constant", "value": d})
    agent = SelfTuningLQR(obs_mode="sensors", sigma0=s_true, nominal_extension=d, hold="model",
                          start_estimation=True, auto_redesign=False, pendulum_tau_f=pendulum_tau_f,
                          excitation=ExcitationConfig(amplitude=0.5), coulomb_sign="fast")
    obs, info = env.reset(seed=seed)
    agent.reset()
    for _ in range(8000):
        action, _ = agent.predict(obs)
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
    return (agent.sigma_hat - info["sigma"]) / info["sigma"]


def test_pendulum_row_filter_removes_the_quantization_shrinkage() -> None:
    shared = _window_estimate(None, seed=0)
    own = _window_estimate(0.06, seed=0)
    # one filter for both rows: σ̂2, σ̂3 shrink together (measured −18 %, −17 %)
    assert shared[1] < -0.12 and shared[2] < -0.12, shared
    assert abs(shared[1] - shared[2]) < 0.02, shared
    # the pendulum row's own filter halves that (measured −9.5 %, −9.3 %)
    assert abs(own[1]) < 0.6 * abs(shared[1]) and abs(own[2]) < 0.6 * abs(shared[2]), (own, shared)


def test_pendulum_tau_f_is_validated() -> None:
    with pytest.raises(InvalidOptionError, match="pendulum_tau_f: expected None or a finite number > 0"):
        SelfTuningConfig(pendulum_tau_f=-0.1)
    with pytest.raises(InvalidOptionError, match="pendulum_tau_f"):
        SelfTuningLQR(pendulum_tau_f="0.06")


def test_window_fit_is_least_squares_on_the_chosen_segments() -> None:
    from agents.credibility import N_STAT, accumulate, window_fit

    rng = np.random.default_rng(1)
    truth = np.array([0.11, 0.06, 0.16, 0.03, 0.01, 0.1])
    stats = np.zeros((4, N_STAT))
    rows: dict[int, list[tuple[NDArray[np.float64], NDArray[np.float64]]]] = {r: [] for r in range(4)}
    for r in range(4):
        for _ in range(150):
            phi = rng.normal(size=(6, 2))
            y = phi.T @ (truth * (1.0 + 0.5 * r)) + 0.01 * rng.normal(size=2)
            accumulate(stats, r, phi, y)
            rows[r].append((phi, y))
    order, free, held = [3, 1], np.array([1, 2, 3, 4]), truth.copy()
    a = np.vstack([p.T for r in order for p, _ in rows[r]])
    b = np.concatenate([y for r in order for _, y in rows[r]])
    ref = held.copy()
    ref[free] = np.linalg.lstsq(a[:, free], b - a[:, [0, 5]] @ held[[0, 5]], rcond=None)[0]
    np.testing.assert_allclose(window_fit(stats, order, held, free), ref, rtol=1e-6)
    assert window_fit(stats, [2], held, free) is None  # one segment is no window
    with pytest.raises(InvalidOptionError, match=r"candidate: expected one of \['rls', 'window-ls', 'two-stage'\]"):
        SelfTuningConfig(candidate="batch")


def test_hanging_identification_keeps_one_filter_and_upright_gets_the_pendulum_row_filter() -> None:
    from agents.filters import packed_bank
    from agents.self_tuning import REG_KINDS, regressor_taus

    agent = SelfTuningLQR(obs_mode="sensors", task="hanging", tau_f=0.03, pendulum_tau_f=0.06)
    one = packed_bank(REG_KINDS, regressor_taus(0.03, 0.03, 1e-3), DT)
    own = packed_bank(REG_KINDS, regressor_taus(0.03, 0.06, 1e-3), DT)
    np.testing.assert_array_equal(agent.fb[:, :8], one[:, :8])
    agent.enter_balance(agent.nominal_gain)
    np.testing.assert_array_equal(agent.fb[:, :8], own[:, :8])
    agent.reset()  # back to the hanging start
    np.testing.assert_array_equal(agent.fb[:, :8], one[:, :8])
    upright = SelfTuningLQR(obs_mode="sensors", tau_f=0.03, pendulum_tau_f=0.06)
    np.testing.assert_array_equal(upright.fb[:, :8], own[:, :8])
