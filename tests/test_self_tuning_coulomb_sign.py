"""The centred Coulomb sign of the "products" regressor (``coulomb_sign="centred"``, issue 11).

- the kernel's regressor against an independent ``scipy.signal.lfilter`` computation: with the
  centred sign every entry is the default regressor delayed by h − D more samples, and the
  Coulomb column is G0(τf) of sign(θ1(k) − θ1(k − 2h)) (0 where equal), on a quantized arm angle
  with velocity reversals (where the default's held fast-velocity sign lags);
- the option is validated at construction.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.signal import lfilter, lfilter_zi

from agents.filters import discrete_filter
from agents.self_tuning import SelfTuningLQR
from agents.self_tuning_config import SelfTuningConfig
from rip_env.errors import InvalidOptionError

DT = 1e-3
TAU_F, TAU_P, TAU_S = 0.03, 0.06, 1e-3
Q = 2 * np.pi / 4096  # one count of a 4096-count encoder [rad]


def _filt(kind: int, tau: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
    b, a = discrete_filter(kind, tau, DT)
    if kind == 0:
        return lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])[0]
    return lfilter(b, a, x - x[0])


def _delay(v: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    return np.concatenate((np.full(n, v[0]), v[:-n])) if n else v


def _run(th1: NDArray[np.float64], th2: NDArray[np.float64], **kw: object) -> NDArray[np.float64]:
    agent = SelfTuningLQR(obs_mode="sensors", tau_f=TAU_F, pendulum_tau_f=TAU_P, tau_s=TAU_S, **kw)
    agent.reset()
    phi = np.zeros((th1.size, 6, 2))
    for k in range(th1.size):
        agent.predict(np.array([th1[k], th2[k], 0.0, 0.0], dtype=np.float32))
        phi[k] = agent.phi
    return phi


def test_centred_sign_regressor_matches_an_independent_filter_computation() -> None:
    t = np.arange(4000) * DT
    th1 = Q * np.round((0.05 * np.sin(2 * np.pi * 1.1 * t) + 0.01 * np.sin(2 * np.pi * 4.0 * t)) / Q)
    th2 = 0.002 * np.sin(2 * np.pi * 1.3 * t + 1.0)  # tiny: the product terms stay negligible
    th1 = th1.astype(np.float32).astype(np.float64)
    th2 = th2.astype(np.float32).astype(np.float64)
    h, d = 10, 3  # coulomb_half_width = 10 ms; the fast filters' lag 3τs/T
    centred = _run(th1, th2, coulomb_sign="centred", coulomb_half_width=h * DT)
    fast = _run(th1, th2, coulomb_sign="fast")
    diff = th1 - _delay(th1, 2 * h)
    sign_ref = _filt(0, TAU_F, np.sign(diff))
    k0 = 500
    scale = np.abs(sign_ref).max()
    np.testing.assert_allclose(centred[k0:, 5, 0], sign_ref[k0:], rtol=0, atol=1e-6 * scale)
    # the fast sign (held fast velocity) lags at the reversals: visibly different
    assert np.abs(fast[k0:, 5, 0] - sign_ref[k0:]).max() > 0.2 * scale
    # every linear entry is delayed by h samples (the default's by D)
    for tau, row, col, kind, x in ((TAU_F, 0, 0, 2, th1), (TAU_F, 3, 0, 1, th1), (TAU_P, 4, 1, 1, th2)):
        ref = _filt(kind, tau, x)
        sc = np.abs(ref).max()
        np.testing.assert_allclose(centred[k0:, row, col], _delay(ref, h)[k0:], rtol=0, atol=1e-6 * sc)
        np.testing.assert_allclose(fast[k0:, row, col], _delay(ref, d)[k0:], rtol=0, atol=1e-6 * sc)


def test_coulomb_sign_is_validated() -> None:
    with pytest.raises(InvalidOptionError, match=r"coulomb_sign: expected one of \['auto', 'fast', 'centred'\]"):
        SelfTuningConfig(coulomb_sign="central")
    # "auto" (the default) is the centred sign with the products regressor, the fast one with
    # the paper's (which has no centred channel)
    assert SelfTuningConfig().coulomb_sign == "centred"
    assert SelfTuningConfig(regressor="paper").coulomb_sign == "fast"
    with pytest.raises(InvalidOptionError, match="coulomb_sign: expected 'fast' with regressor='paper'"):
        SelfTuningLQR(coulomb_sign="centred", regressor="paper")
    with pytest.raises(InvalidOptionError, match="coulomb_half_width"):
        SelfTuningConfig(coulomb_half_width=0.0)


_L1, _G = 0.435, 9.81
_TRUTH = np.array([0.12, 0.06, 0.15, 0.04, 0.01, 0.09])


def _two_stage_stats(n: int, seed: int, ddth2_noise: float = 0.6, rows: int = 2,
                     current_noise: float = 0.0, ddth1_noise: float = 0.0) -> np.ndarray:
    """Statistics (rows, N_STAT + N_TS) of n synthetic samples that satisfy the pendulum's and the
    arm's equations of ``_TRUTH`` exactly, then noise (``ddth2_noise`` × its spread) on G2θ2,
    (``current_noise`` × its spread) on the current and white noise of standard deviation
    ``ddth1_noise`` [rad/s²] on G2θ1 (in both rows: errors in variables)."""
    from agents.credibility import N_STAT, accumulate
    from agents.self_tuning import (
        C_DDTH1, C_DTH1, C_DTH2, C_I, C_P13, C_P22F, C_P23F, C_PSF, N_CH, N_TS, _accumulate_two_stage,
    )

    l1, g, truth = _L1, _G, _TRUTH
    r, q = truth[2] / truth[1], truth[4] / truth[1]
    rng = np.random.default_rng(seed)
    ddth1, ps, dth2 = rng.normal(0, 5, n), rng.normal(0, 0.03, n), rng.normal(0, 1.0, n)
    p12, p13, p22, p23 = (rng.normal(0, 0.05, n) for _ in range(4))
    dth1, sgn = rng.normal(0, 1, n), np.sign(rng.normal(size=n))
    ddth2 = p22 + r * (l1 / 2 * (ddth1 - p23) + g * ps) - q * dth2  # the pendulum's equation
    i = (truth[0] * ddth1 + truth[1] * p12 + truth[2] * l1 / 2 * (p13 - ddth2) + truth[3] * dth1
         + truth[5] * sgn)  # the arm's
    noisy = ddth2 + rng.normal(0, ddth2_noise * np.std(ddth2), n)
    i = i + rng.normal(0, current_noise * np.std(i), n)
    ddth1 = ddth1 + rng.normal(0, ddth1_noise, n) if ddth1_noise > 0 else ddth1
    stats = np.zeros((rows, N_STAT + N_TS))
    yf, phi, y = np.zeros(N_CH), np.zeros((6, 2)), np.zeros(2)
    for k in range(n):
        yf[C_DDTH1], yf[C_P23F], yf[C_PSF], yf[C_DTH2] = ddth1[k], p23[k], ps[k], dth2[k]
        yf[C_P13], yf[C_P22F], yf[C_DTH1], yf[C_I] = p13[k], p22[k], dth1[k], i[k]
        phi[:] = 0.0
        phi[0, 0], phi[1, 0], phi[2, 0] = ddth1[k], p12[k], l1 * (p13[k] - noisy[k]) / 2
        phi[3, 0], phi[5, 0] = dth1[k], sgn[k]
        phi[1, 1], phi[2, 1], phi[4, 1] = noisy[k] - p22[k], -l1 * (ddth1[k] - p23[k]) / 2 - g * ps[k], dth2[k]
        y[0] = i[k]
        row = k * rows // n
        accumulate(stats, row, phi, y)
        _accumulate_two_stage(stats, row, yf, phi, True)
    return stats


def test_two_stage_fit_is_unbiased_by_noise_in_the_pendulum_acceleration() -> None:
    """Synthetic regressor signals that satisfy both equations exactly, then noise on G2θ2 (the
    quantized pendulum angle's acceleration): the joint least squares shrinks σ2, σ3 together,
    the two-stage fit (σ3/σ2, σ5/σ2 with G2θ2 as the output, the scale from the arm's equation
    with θ̈2 eliminated) recovers the truth."""
    from agents.credibility import window_fit
    from agents.self_tuning import two_stage_fit

    l1, g, truth = _L1, _G, _TRUTH
    stats = _two_stage_stats(20000, 3)
    prior = truth * 1.3
    for free in (np.arange(6), np.array([1, 2, 3, 4])):
        held = prior.copy()
        held[[i for i in range(6) if i not in free]] = truth[[i for i in range(6) if i not in free]]
        joint = window_fit(stats, [0, 1], held, free)
        two = two_stage_fit(stats.sum(axis=0), held, free, l1, g)
        assert two is not None and joint is not None
        keep = [0, 1, 2, 3, 5]
        np.testing.assert_allclose(two[keep], truth[keep], rtol=0.01)
        assert abs(two[4] / truth[4] - 1) < 0.25  # σ5's column is weak: its standard error is ≈ 7 %
        assert joint[2] < 0.95 * truth[2] and joint[1] < 0.95 * truth[1], joint / truth  # shrunk
    # σ2, σ3 or σ5 held: not a two-stage problem (the agent falls back to the window's least squares)
    assert two_stage_fit(stats.sum(axis=0), truth, np.array([0, 2, 3, 4, 5]), l1, g) is None
    with pytest.raises(InvalidOptionError, match=r"candidate: expected one of \['rls', 'window-ls', 'two-stage'\]"):
        SelfTuningConfig(candidate="iv")


def test_sigma1_standard_error_follows_the_scatter_of_the_estimate() -> None:
    """``two_stage_sigma1_error``: about the spread of σ̂1 over independent windows, and half as
    large with four times the samples (hold="best-window" compares windows by it)."""
    from agents.self_tuning import two_stage_fit, two_stage_sigma1_error

    free = np.arange(6)
    est, se = [], []
    for seed in range(10):
        stats = _two_stage_stats(3000, seed, current_noise=0.3).sum(axis=0)
        est.append(two_stage_fit(stats, _TRUTH, free, _L1, _G)[0])
        se.append(two_stage_sigma1_error(stats, _L1, _G))
    spread = float(np.std(est, ddof=1))
    assert 0.5 < float(np.median(se)) / spread < 2.0, (se, spread)
    big = two_stage_sigma1_error(_two_stage_stats(12000, 0, current_noise=0.3).sum(axis=0), _L1, _G)
    assert big / se[0] == pytest.approx(0.5, rel=0.2)
    assert two_stage_sigma1_error(np.zeros_like(stats), _L1, _G) == float("inf")


def test_best_window_hold_proposes_the_all_free_fit_of_a_better_window() -> None:
    """A window with σ1, σ6 held (here at values 3 % and 10 % off) proposes its all-free fit, with
    σ1 and σ6 from its own data, when it determines σ1 better than the held values' source did;
    otherwise (or with hold="first-window") the fit with them held."""
    from agents.self_tuning import SelfTuningLQR

    stats = _two_stage_stats(6000, 1, current_noise=0.1)
    held = _TRUTH * np.array([0.97, 1.0, 1.0, 1.0, 1.0, 1.1])
    for hold in ("best-window", "first-window"):
        agent = SelfTuningLQR(obs_mode="sensors", hold=hold)
        assert agent.l1 == pytest.approx(_L1) and agent.g == pytest.approx(_G)
        agent._held = True
        agent.rls = agent._new_rls(held.copy(), agent._free_held)
        agent.stats[:2] = stats
        for hold_se, rehold in ((float("inf"), hold == "best-window"), (0.0, False)):
            agent._hold_se = hold_se
            s = agent._candidate([0, 1], emergency=False)
            assert agent._cand_rehold is rehold
            if rehold:
                np.testing.assert_allclose(s[[0, 5]], _TRUTH[[0, 5]], rtol=0.01)
            else:
                np.testing.assert_array_equal(s[[0, 5]], held[[0, 5]])


def _guarded_counts(th1: NDArray[np.float64], guard: float) -> tuple[NDArray[np.float64], ...]:
    """Per sample of a window kept open on row 0 of the statistics: the kernel's signed run of
    the centred sign (``S_RUN``), the samples counted in the credibility statistics and in the
    two-stage arm row's (``TS_N_ARM``)."""
    from agents.credibility import ST_N
    from agents.self_tuning import S_RUN, TS_N_ARM

    agent = SelfTuningLQR(obs_mode="sensors", start_estimation=True, auto_redesign=False, coulomb_guard=guard)
    agent.reset()
    agent._advance_segment = lambda elapsed: None  # one statistics row for the whole run
    run, n, n_arm = (np.zeros(th1.size) for _ in range(3))
    for k in range(th1.size):
        agent.predict(np.array([th1[k], 0.0, 0.0, 0.0], dtype=np.float32))
        run[k], n[k], n_arm[k] = agent.sc[S_RUN], agent.stats[0, ST_N], agent.stats[0, TS_N_ARM]
    return run, n, n_arm


def test_coulomb_guard_leaves_resting_and_reversing_samples_out_of_the_arm_row() -> None:
    """``coulomb_guard``: the two-stage arm row takes a sample only when the centred sign has kept
    its non-zero value for ``coulomb_guard`` s; the count follows an independent computation of
    that run on an arm that rests 150 ms at every reversal; 0 takes every sample."""
    t = np.arange(3000) * DT
    phase = np.clip(np.sin(2 * np.pi * 1.5 * t) * 1.25, -1.0, 1.0)  # flat tops: the arm rests
    th1 = (Q * np.round(0.04 * phase / Q)).astype(np.float32).astype(np.float64)
    h, m = 10, 90  # the default half width; coulomb_guard = 0.09 s = 90 samples
    sign = np.sign(th1 - np.concatenate((np.full(2 * h, th1[0]), th1[:-2 * h])))
    ref = np.zeros(th1.size)
    for k in range(1, th1.size):
        s, r = sign[k], ref[k - 1]
        ref[k] = 0.0 if s == 0 else (r + s if np.sign(r) == s else s)
    run, n, n_arm = _guarded_counts(th1, 0.09)
    np.testing.assert_array_equal(run, ref)
    dn, dn_arm = np.diff(n), np.diff(n_arm)
    assert dn.sum() > 2500  # the window accumulated (nearly) every sample
    np.testing.assert_array_equal(dn_arm, dn * (np.abs(ref[1:]) >= m))
    assert 0.2 < 1 - dn_arm.sum() / dn.sum() < 0.8  # the rests and reversals are left out
    _, n0, n_arm0 = _guarded_counts(th1, 0.0)
    np.testing.assert_array_equal(n_arm0, n0)


def test_coulomb_guard_is_validated() -> None:
    assert SelfTuningConfig().coulomb_guard == 0.09
    with pytest.raises(InvalidOptionError, match="coulomb_guard"):
        SelfTuningConfig(coulomb_guard=-0.01)
