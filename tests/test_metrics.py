"""Benchmark metrics on hand-made trajectories whose answers are known in closed form."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as st

# benchmarks/ is a folder of scripts in the checkout, not an installed package.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import metrics  # noqa: E402
from benchmarks.episode import AgentSpec, EpisodeResult, EpisodeSpec  # noqa: E402
from benchmarks.report import summarize  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402
from rip_env.params import PlantParams, sigma  # noqa: E402


def test_integral_square_of_a_sine_over_whole_periods_is_half_the_duration() -> None:
    # Σ sin²(2π k/N) = N/2 exactly for N >= 3, so the left Riemann sum over 3 periods of a
    # unit sine is 3·T/2 whatever the sample count.
    dt, period = 1e-3, 0.25
    t = np.arange(round(3 * period / dt)) * dt
    x = 0.2 * np.sin(2 * np.pi * t / period)
    assert metrics.integral_square(x, dt) == pytest.approx(0.04 * 3 * period / 2, rel=1e-12)


def test_integral_square_of_a_constant_is_value_squared_times_time() -> None:
    assert metrics.integral_square(np.full(250, -0.1), 0.004) == pytest.approx(0.01 * 1.0)
    assert metrics.integral_square(np.zeros(0), 1e-3) == 0.0


def test_rms_of_sine_and_square_wave() -> None:
    t = np.arange(1000) / 1000.0
    assert metrics.rms(3.0 * np.sin(2 * np.pi * 5 * t)) == pytest.approx(3.0 / math.sqrt(2), rel=1e-12)
    assert metrics.rms(np.where(t < 0.5, 2.0, -2.0)) == pytest.approx(2.0)
    assert math.isnan(metrics.rms(np.zeros(0)))


def test_peak_abs_takes_the_largest_magnitude_of_either_sign() -> None:
    assert metrics.peak_abs([1.0, -3.5, 2.0]) == 3.5
    assert math.isnan(metrics.peak_abs([]))


def test_time_upright_counts_control_periods() -> None:
    assert metrics.time_upright(1234, 1e-3) == pytest.approx(1.234)
    assert metrics.time_upright(0, 1e-3) == 0.0
    with pytest.raises(InvalidOptionError, match="non-negative integer"):
        metrics.time_upright(-1, 1e-3)
    with pytest.raises(InvalidOptionError, match="positive sample period"):
        metrics.time_upright(10, 0.0)


def test_relative_error_uses_the_worse_of_sigma2_and_sigma3_only() -> None:
    s = np.tile(sigma(PlantParams(), 0.3), (4, 1))
    sh = s.copy()
    sh[:, 0] *= 3.0  # σ1 is not a length parameter: ignored
    sh[:, 1] *= 1.02
    sh[:, 2] *= np.array([0.9, 0.97, 1.0, 1.01])
    err = metrics.relative_error(sh, s)
    np.testing.assert_allclose(err, [0.10, 0.03, 0.02, 0.02], rtol=1e-12)
    assert metrics.final_estimation_error(sh, s) == pytest.approx(0.02)
    with pytest.raises(InvalidOptionError, match=r"shape \(n, 6\)"):
        metrics.relative_error(sh[:, :4], s[:, :4])


def test_settle_time_finds_the_end_of_the_last_move() -> None:
    t = np.arange(5000) * 1e-3
    d = np.where(t < 1.5, 0.0, 0.5)
    d[(t >= 3.0) & (t < 3.2)] = 0.45  # a later excursion: the last move ends at 3.2 s
    assert metrics.settle_time(t, d, 1e-3) == pytest.approx(3.2)
    assert metrics.settle_time(t, np.full(t.size, 0.2), 1e-3) == 0.0


def test_time_to_converge_of_an_exponential_decay() -> None:
    # e(t) = exp(-(t - 2)/τ) after t = 2 s falls below tol at 2 + τ ln(1/tol); sampled at dt
    # the first sample below is within one dt after that instant.
    dt, tau, tol = 1e-3, 0.4, 0.05
    t = np.arange(8000) * dt
    e = np.where(t < 2.0, 1.0, np.exp(-(t - 2.0) / tau))
    expected = tau * math.log(1.0 / tol)
    got = metrics.time_to_converge(t, e, tol, start=2.0)
    assert expected <= got <= expected + dt
    # Measured from a later start, the delay shrinks by the same amount.
    assert metrics.time_to_converge(t, e, tol, start=2.5) == pytest.approx(got - 0.5, abs=1e-9)
    # Converged before the start: zero; above tol at the end: NaN; NaN start: NaN.
    assert metrics.time_to_converge(t, e, tol, start=7.0) == 0.0
    assert math.isnan(metrics.time_to_converge(t, 1.0 - e, tol, start=2.0))
    assert math.isnan(metrics.time_to_converge(t, e, tol, start=math.nan))


def test_time_to_converge_waits_for_the_last_excursion_and_treats_nan_as_unconverged() -> None:
    t = np.arange(10) * 0.5
    e = np.array([0.5, 0.01, 0.01, 0.2, np.nan, 0.01, 0.01, 0.01, 0.01, 0.01])
    assert metrics.time_to_converge(t, e, 0.05, start=0.0) == pytest.approx(2.5)


def test_count_redesigns_counts_changes_and_skips_leading_nan() -> None:
    g = np.full((10, 4), np.nan)
    g[2:5] = [-1.0, -1.5, 36.0, 6.6]
    g[5:8] = [-1.0, -1.7, 44.0, 11.0]
    g[8:] = [-1.0, -1.7, 47.0, 12.9]
    assert metrics.count_redesigns(g) == 2
    assert metrics.count_redesigns(np.tile([1.0, 2.0, 3.0, 4.0], (50, 1))) == 0
    with pytest.raises(InvalidOptionError, match="2-D"):
        metrics.count_redesigns(np.zeros(4))


def test_latency_quantiles_match_numpy_within_a_bin() -> None:
    rng = np.random.default_rng(1)
    samples = rng.lognormal(mean=math.log(8.0), sigma=0.6, size=20000)  # µs
    h = metrics.latency_histogram(samples)
    assert h.sum() == samples.size
    bin_ratio = metrics.LATENCY_EDGES_US[1] / metrics.LATENCY_EDGES_US[0]
    for q in (0.5, 0.9, 0.99):
        exact = float(np.quantile(samples, q))
        assert metrics.histogram_quantile(h, q) == pytest.approx(exact, rel=bin_ratio - 1)
    # Two histograms add like pooled samples.
    h2 = metrics.latency_histogram(samples[:5000]) + metrics.latency_histogram(samples[5000:])
    np.testing.assert_array_equal(h, h2)


def test_latency_quantile_of_a_two_valued_sample() -> None:
    samples = np.r_[np.full(990, 5.0), np.full(10, 500.0)]
    h = metrics.latency_histogram(samples)
    assert metrics.histogram_quantile(h, 0.5) == pytest.approx(5.0, rel=0.025)
    assert metrics.histogram_quantile(h, 0.99) == pytest.approx(5.0, rel=0.025)
    assert metrics.histogram_quantile(h, 0.995) == pytest.approx(500.0, rel=0.025)
    assert math.isnan(metrics.histogram_quantile(np.zeros_like(h), 0.5))
    with pytest.raises(InvalidOptionError, match="quantile"):
        metrics.histogram_quantile(h, 1.5)


def _result(agent: str, seed: int, **m: float) -> EpisodeResult:
    base = {k: math.nan for k in ("success", "time_upright", "ise_theta2", "rms_theta1",
                                  "rms_current", "peak_current", "sigma_error", "t_converge",
                                  "redesigns")}
    base.update(m)
    spec = EpisodeSpec(seed, AgentSpec(agent, "sensors", 1e-3), "nominal", seed, 1.0)
    return EpisodeResult(spec, base, metrics.latency_histogram(np.full(10, 4.0 + seed)), 1000, False)


def test_summary_aggregates_seeds_as_documented() -> None:
    rs = [
        _result("a", 0, success=1.0, time_upright=20.0, peak_current=3.0, ise_theta2=0.1,
                sigma_error=0.02, t_converge=1.0, redesigns=1.0),
        _result("a", 1, success=0.0, time_upright=5.0, peak_current=10.0, ise_theta2=0.3,
                sigma_error=0.5, t_converge=math.nan, redesigns=3.0),
    ]
    (row,) = summarize(rs)
    assert row["episodes"] == 2
    assert row["success_rate"] == 0.5
    ci = st.binomtest(1, 2).proportion_ci(confidence_level=0.95, method="wilson")
    assert (row["success_lo"], row["success_hi"]) == pytest.approx((ci.low, ci.high))
    assert row["ise_theta2_lo"] >= 0.1 and row["ise_theta2_hi"] <= 0.3  # bootstrap of {0.1, 0.3}
    assert row["time_upright"] == 12.5
    assert row["peak_current"] == 10.0  # the largest over seeds, not the mean
    assert row["ise_theta2"] == pytest.approx(0.2)
    assert row["sigma_error"] == pytest.approx(0.26)
    assert row["t_converge"] == 1.0 and row["converged"] == 1  # converged episodes only
    assert row["redesigns"] == 2.0
    assert row["predict_median_us"] == pytest.approx(4.0, rel=0.025)
    assert row["predict_p99_us"] == pytest.approx(5.0, rel=0.025)
