"""Sensor model: encoder quantization and wrapping, current noise/offset/saturation, extension
resolution, the one-sample delay, ideal sensors, and parameter validation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from rip_env import InvalidParameterError, SensorParams
from rip_env.env import RotaryPendulumExtensibleEnv
from scipy.special import ndtri
from scipy.stats import kstest

from rip_env.sensors import measure, normal_quantile, sensor_coefficients, wrap_angle

TWO_PI = 2.0 * math.pi


def measured(s: SensorParams, x: Any, current: float = 0.0, extension: float = 0.0, noise: float = 0.0) -> np.ndarray:
    out = np.empty(4)
    measure(sensor_coefficients(s), np.asarray(x, dtype=float), current, extension, noise, out)
    return out


def nearest_multiple(value: float, step: float) -> float:
    """Independent reference: the nearer of the two neighbouring multiples of ``step``."""
    lo = math.floor(value / step) * step
    hi = lo + step
    return lo if value - lo < hi - value else hi


# ---------------------------------------------------------------------------- encoders
def test_encoders_round_to_the_nearest_count() -> None:
    s = SensorParams(arm_counts_per_rev=4096, pendulum_counts_per_rev=1000)
    q1, q2 = TWO_PI / 4096, TWO_PI / 1000
    rng = np.random.default_rng(0)
    for th1, th2 in rng.uniform(-3.0, 3.0, size=(500, 2)):
        out = measured(s, [th1, 0.0, th2, 0.0])
        assert out[0] == pytest.approx(nearest_multiple(th1, q1), abs=1e-12)
        assert abs(out[0] - th1) <= q1 / 2 + 1e-12
        assert abs(out[1] - th2) <= q2 / 2 + 1e-12
        assert out[1] / q2 == pytest.approx(round(out[1] / q2), abs=1e-9)


def test_encoder_error_is_zero_mean_and_uniform() -> None:
    s = SensorParams()
    q = TWO_PI / s.arm_counts_per_rev
    th = np.random.default_rng(1).uniform(-3.0, 3.0, size=5000)
    err = np.array([measured(s, [t, 0.0, 0.0, 0.0])[0] - t for t in th])
    assert abs(err.mean()) < 4 * (q / math.sqrt(12)) / math.sqrt(err.size)
    assert err.std() == pytest.approx(q / math.sqrt(12), rel=0.05)


def test_pendulum_angle_is_wrapped_to_minus_pi_pi() -> None:
    s = SensorParams()
    q = TWO_PI / s.pendulum_counts_per_rev
    for th2 in np.linspace(-20.0, 20.0, 801):
        out = measured(s, [0.0, 0.0, th2, 0.0])
        assert -math.pi <= out[1] < math.pi
        # Same direction as the quantized angle, within half a count of the true one.
        assert abs(wrap_angle(out[1] - th2)) <= q / 2 + 1e-9
    assert measured(s, [0.0, 0.0, math.pi, 0.0])[1] == pytest.approx(-math.pi)
    # The arm encoder counts turns: it is not wrapped.
    assert measured(s, [7.0, 0.0, 0.0, 0.0])[0] == pytest.approx(7.0, abs=q / 2)


@pytest.mark.parametrize(
    ("theta", "expected"),
    [(0.0, 0.0), (math.pi, -math.pi), (-math.pi, -math.pi), (1.5 * math.pi, -0.5 * math.pi),
     (-1.5 * math.pi, 0.5 * math.pi), (4 * math.pi + 0.1, 0.1), (-6 * math.pi - 0.1, -0.1)],
)
def test_wrap_angle(theta: float, expected: float) -> None:
    assert wrap_angle(theta) == pytest.approx(expected, abs=1e-12)


def test_zero_counts_disable_quantization() -> None:
    s = SensorParams(arm_counts_per_rev=0, pendulum_counts_per_rev=0)
    out = measured(s, [0.123456789, 0.0, -0.987654321, 0.0])
    assert out[0] == 0.123456789 and out[1] == -0.987654321
    assert sensor_coefficients(SensorParams())[0] == TWO_PI / 4096


# ---------------------------------------------------------------------------- current
def test_current_offset_noise_and_saturation_in_the_kernel() -> None:
    s = SensorParams(current_noise_std=0.5, current_offset=0.1, current_range=12.5)
    assert measured(s, np.zeros(4), current=2.0, noise=0.0)[2] == pytest.approx(2.1)
    assert measured(s, np.zeros(4), current=2.0, noise=-2.0)[2] == pytest.approx(1.1)
    assert measured(s, np.zeros(4), current=20.0)[2] == 12.5
    assert measured(s, np.zeros(4), current=-20.0)[2] == -12.5
    assert measured(s, np.zeros(4), current=12.0, noise=10.0)[2] == 12.5


def test_current_noise_statistics_through_the_env() -> None:
    # At rest hanging with no command the true current is 0, so the measurement is
    # offset + noise. n = 4000 samples: the mean is within 4·σ/√n, the std within 6 %.
    env = RotaryPendulumExtensibleEnv(task="hanging", obs_mode="sensors")
    for std, offset in ((0.02, 0.01), (0.1, -0.2)):
        env.reset(seed=5, options={"sensors": {"current_noise_std": std, "current_offset": offset}})
        samples = []
        for _ in range(4000):
            obs, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
            assert info["current"] == 0.0
            samples.append(float(obs[2]))
        a = np.array(samples)
        assert abs(a.mean() - offset) < 4 * std / math.sqrt(a.size)
        assert a.std() == pytest.approx(std, rel=0.06)
        # Normal, not merely of the right moments (Kolmogorov-Smirnov against N(offset, std)).
        assert kstest(a, "norm", args=(offset, std)).pvalue > 1e-3


def test_normal_quantile_equals_scipy_ndtri() -> None:
    # The noise is Φ⁻¹ of uniform draws (AS241); checked over the central region, both tail
    # regions (r <= 5 and beyond, i.e. p below about 1.4e-11) and the smallest uniform.
    rng = np.random.default_rng(6)
    ps = np.concatenate([rng.random(20_000), 10.0 ** -rng.uniform(1, 16, 2000),
                         1.0 - 10.0 ** -rng.uniform(1, 15, 2000), [0.0, 0.5, 0.075, 0.925]])
    got = np.array([normal_quantile(float(p)) for p in ps])
    want = ndtri(np.maximum(ps, 2.0**-54))
    np.testing.assert_allclose(got, want, rtol=3e-15, atol=1e-16)
    assert got[-4] == pytest.approx(-8.2924, abs=1e-4)


def test_current_sensor_saturates_through_the_env() -> None:
    env = RotaryPendulumExtensibleEnv(task="hanging", sensors="ideal", obs_mode="sensors")
    env.reset(seed=0, options={"sensors": {"current_range": 4.0}})
    obs, _, _, _, info = env.step(np.array([10.0], dtype=np.float32))
    assert info["current"] == 10.0
    assert float(obs[2]) == 4.0


# ---------------------------------------------------------------------------- extension
@pytest.mark.parametrize("d", [0.0, 0.12345, 0.2999, 0.4567891, 0.6])
def test_extension_sensor_rounds_to_its_resolution(d: float) -> None:
    s = SensorParams(extension_resolution=1e-3)
    out = measured(s, np.zeros(4), extension=d)
    assert out[3] == pytest.approx(nearest_multiple(d, 1e-3), abs=1e-12)
    assert abs(out[3] - d) <= 0.5e-3 + 1e-12
    assert measured(SensorParams(extension_resolution=0.0), np.zeros(4), extension=d)[3] == d


# ---------------------------------------------------------------------------- delay
def test_one_sample_delay_shifts_every_measurement_by_one_step() -> None:
    actions = np.random.default_rng(2).uniform(-2.0, 2.0, size=300).astype(np.float32)
    ext = {"profile": "ramp", "start": 0.0, "end": 0.2, "t0": 0.0, "duration": 0.2}
    runs = []
    for delay in (0, 1):
        env = RotaryPendulumExtensibleEnv(task="hanging", obs_mode="sensors", extension=ext)
        obs, _ = env.reset(seed=4, options={"sensors": {"delay_samples": delay}})
        seq = [obs]
        for a in actions:
            obs, *_ = env.step(a[None])
            seq.append(obs)
        runs.append(np.array(seq))
    now, late = runs
    np.testing.assert_array_equal(late[0], now[0])
    np.testing.assert_array_equal(late[1:], now[:-1])
    assert not np.array_equal(late, now)


def test_delay_in_state_mode_delays_the_velocities_too() -> None:
    actions = np.random.default_rng(3).uniform(-2.0, 2.0, size=100).astype(np.float32)
    runs = []
    for delay in (0, 1):
        env = RotaryPendulumExtensibleEnv(task="hanging")
        obs, _ = env.reset(seed=4, options={"sensors": {"delay_samples": delay}})
        seq = [obs]
        for a in actions:
            obs, *_ = env.step(a[None])
            seq.append(obs)
        runs.append(np.array(seq))
    now, late = runs
    np.testing.assert_array_equal(late[2:], now[1:-1])


# ---------------------------------------------------------------------------- ideal
def test_ideal_sensors_are_exact() -> None:
    s = SensorParams.ideal()
    x = [0.3141, -2.0, 2.5, 1.0]
    out = measured(s, x, current=-7.25, extension=0.4321, noise=3.0)
    assert out[0] == 0.3141
    assert out[1] == wrap_angle(2.5)
    assert out[2] == -7.25
    assert out[3] == 0.4321
    assert s.delay_samples == 0 and s.current_noise_std == 0.0 and s.current_offset == 0.0


def test_default_sensors_are_realistic() -> None:
    s = SensorParams()
    assert s.arm_counts_per_rev > 0 and s.pendulum_counts_per_rev > 0
    assert s.current_noise_std > 0 and s.extension_resolution > 0


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"arm_counts_per_rev": -1}, r"SensorParams.arm_counts_per_rev: expected a non-negative integer, found -1"),
        ({"pendulum_counts_per_rev": 4096.0}, r"pendulum_counts_per_rev: expected a non-negative integer, found 4096.0"),
        ({"arm_counts_per_rev": True}, r"arm_counts_per_rev: expected a non-negative integer, found True"),
        ({"delay_samples": 2}, r"SensorParams.delay_samples: expected 0 or 1, found 2"),
        ({"delay_samples": -1}, r"delay_samples: expected a non-negative integer"),
        ({"current_noise_std": -0.01}, r"current_noise_std: expected >= 0, found -0.01"),
        ({"current_noise_std": math.nan}, r"current_noise_std: expected a finite real number, found nan"),
        ({"current_offset": "0.1"}, r"current_offset: expected a finite real number, found '0.1'"),
        ({"current_range": 0.0}, r"current_range: expected > 0, found 0.0"),
        ({"current_range": math.inf}, r"current_range: expected a finite real number"),
        ({"extension_resolution": -1e-4}, r"extension_resolution: expected >= 0"),
    ],
)
def test_bad_sensor_params_raise(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        SensorParams(**kwargs)


def test_replace_validates_and_rejects_unknown_fields() -> None:
    assert SensorParams().replace(delay_samples=1).delay_samples == 1
    with pytest.raises(InvalidParameterError, match=r"unknown SensorParams field\(s\) \['noise'\]"):
        SensorParams().replace(noise=0.1)
    with pytest.raises(InvalidParameterError, match=r"expected 0 or 1"):
        SensorParams().replace(delay_samples=3)


def test_measure_uniform_equals_measure_of_the_quantile() -> None:
    # The simulated backend's reset measures through measure_uniform (a cached kernel) instead
    # of calling normal_quantile from Python: same bits as measure(normal_quantile(u)).
    from rip_env.sensors import measure_uniform

    sc = sensor_coefficients(SensorParams())
    x = np.array([0.3, -1.0, 0.02, 0.5])
    for u in (0.0, 1e-300, 0.01, 0.3, 0.5, 0.97, 1.0 - 2.0**-53):
        a, b = np.zeros(4), np.zeros(4)
        measure(sc, x, 0.7, 0.25, normal_quantile(u), a)
        measure_uniform(sc, x, 0.7, 0.25, u, b)
        assert a.tobytes() == b.tobytes(), u
