"""Extension scenarios: each profile's target against hand-computed values, validation, the
random-steps draws, and the speed- and acceleration-limited drive that follows a target."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from rip_env import InvalidOptionError, PlantParams
from rip_env.dynamics import advance
from rip_env.env import RotaryPendulumExtensibleEnv
from rip_env.extension import PROFILE_NAMES, ExtensionProfile, constant, parse_extension
from rip_env.params import kernel_coefficients

STROKE = 0.6


def parse(spec: Any, seed: int = 0) -> ExtensionProfile:
    return parse_extension(spec, STROKE, np.random.default_rng(seed))


# ---------------------------------------------------------------------------- targets
@pytest.mark.parametrize(
    ("spec", "points"),
    [
        (0.25, [(0.0, 0.25), (3.0, 0.25)]),
        (np.float32(0.5), [(0.0, np.float32(0.5)), (1.0, np.float32(0.5))]),
        ({"profile": "constant", "value": 0.0}, [(0.0, 0.0), (100.0, 0.0)]),
        (
            {"profile": "step", "start": 0.1, "end": 0.5, "at": 0.2},
            [(0.0, 0.1), (0.1999, 0.1), (0.2, 0.5), (5.0, 0.5)],
        ),
        (
            {"profile": "step", "start": 0.5, "end": 0.0, "at": 0.0},
            [(0.0, 0.0), (1.0, 0.0)],
        ),
        (
            {"profile": "ramp", "start": 0.1, "end": 0.5, "t0": 1.0, "duration": 2.0},
            [(0.0, 0.1), (1.0, 0.1), (1.5, 0.2), (2.0, 0.3), (3.0, 0.5), (10.0, 0.5)],
        ),
        (
            {"profile": "ramp", "start": 0.6, "end": 0.0, "t0": 0.0, "duration": 0.3},
            [(0.0, 0.6), (0.1, 0.4), (0.3, 0.0), (1.0, 0.0)],
        ),
        (
            {"profile": "sinusoid", "mean": 0.3, "amplitude": 0.1, "period": 2.0, "phase": math.pi / 2},
            [(0.0, 0.4), (0.5, 0.3), (1.0, 0.2), (1.5, 0.3), (2.0, 0.4)],
        ),
        (
            {"profile": "sinusoid", "mean": 0.3, "amplitude": 0.3, "period": 0.4},
            [(0.0, 0.3), (0.1, 0.6), (0.3, 0.0)],
        ),
    ],
)
def test_profile_targets_match_hand_computed_values(spec: Any, points: list[tuple[float, float]]) -> None:
    profile = parse(spec)
    for t, expected in points:
        assert profile.target(t) == pytest.approx(float(expected), abs=1e-12), t


def test_random_steps_levels_come_from_the_generator_and_hold_for_an_interval() -> None:
    spec = {"profile": "random_steps", "low": 0.1, "high": 0.4, "interval": 0.5, "count": 4, "start": 0.2}
    profile = parse(spec, seed=3)
    levels = np.random.default_rng(3).uniform(0.1, 0.4, size=4)
    # Before the first switch the target is `start`, then each level holds for one interval;
    # the last holds for ever.
    expected = [(0.0, 0.2), (0.49, 0.2), (0.5, levels[0]), (0.99, levels[0]), (1.0, levels[1]),
                (1.7, levels[2]), (2.0, levels[3]), (50.0, levels[3])]
    for t, value in expected:
        assert profile.target(t) == pytest.approx(value, abs=1e-12), t
    assert np.all((levels >= 0.1) & (levels <= 0.4))


def test_random_steps_reproducible_within_bounds_and_default_start() -> None:
    spec = {"profile": "random_steps", "low": 0.05, "high": 0.55, "interval": 0.1, "count": 200}
    a, b, c = parse(spec, 11), parse(spec, 11), parse(spec, 12)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.times, b.times)
    assert not np.array_equal(a.values, c.values)
    assert a.target(0.0) == 0.05  # start defaults to low
    samples = np.array([a.target(t) for t in np.arange(0.0, 20.5, 0.05)])
    assert np.all((samples >= 0.05) & (samples <= 0.55))
    # 200 uniform levels spread over the range.
    assert samples.min() < 0.1 and samples.max() > 0.5


def test_constant_helper_and_profile_names() -> None:
    assert constant(0.3).target(7.0) == 0.3
    assert PROFILE_NAMES == ("constant", "step", "ramp", "sinusoid", "random_steps")


# ---------------------------------------------------------------------------- validation
BAD = [
    ("far", r"extension: expected a number \[m\] or a mapping with 'profile', found 'far'"),
    (None, r"expected a number \[m\] or a mapping"),
    (False, r"expected a number \[m\] or a mapping"),
    ([0.1, 0.2], r"expected a number \[m\] or a mapping"),
    (0.61, r"extension.value: expected a value in \[0, 0.6\] m, found 0.61"),
    (-1e-9, r"extension.value: expected a value in \[0, 0.6\] m"),
    ({"value": 0.1}, r"extension.profile: expected one of \['constant', 'step', 'ramp', 'sinusoid', 'random_steps'\], found None"),
    ({"profile": "square"}, r"extension.profile: expected one of .*found 'square'"),
    ({"profile": "constant"}, r"profile 'constant' needs key\(s\) \['value'\]"),
    ({"profile": "constant", "value": 0.1, "rate": 2}, r"unknown key\(s\) \['rate'\] for profile 'constant'; expected \['profile', 'value'\]"),
    ({"profile": "constant", "value": "0.1"}, r"extension.value: expected a real number, found '0.1'"),
    ({"profile": "constant", "value": True}, r"extension.value: expected a real number, found True"),
    ({"profile": "constant", "value": math.nan}, r"extension.value: expected a finite number, found nan"),
    ({"profile": "step", "start": 0.1, "end": math.inf, "at": 1}, r"extension.end: expected a finite number"),
    ({"profile": "step", "start": 0.7, "end": 0.1, "at": 1}, r"extension.start: expected a value in \[0, 0.6\] m"),
    ({"profile": "step", "start": 0.1, "end": 0.2, "at": -1}, r"extension.at: expected >= 0 s, found -1"),
    ({"profile": "ramp", "start": 0.1, "end": 0.2, "t0": -0.5, "duration": 1}, r"expected t0 >= 0 and duration > 0 s"),
    ({"profile": "ramp", "start": 0.1, "end": 0.2, "t0": 0, "duration": -1}, r"expected t0 >= 0 and duration > 0 s"),
    ({"profile": "ramp", "start": 0.1, "end": 0.2, "t0": 0}, r"needs key\(s\) \['duration'\]"),
    ({"profile": "sinusoid", "mean": 0.1, "amplitude": 0.2, "period": 1}, r"sinusoid spans \[-0.1, 0.3\] m, expected within \[0, 0.6\] m"),
    ({"profile": "sinusoid", "mean": 0.5, "amplitude": -0.2, "period": 1}, r"sinusoid spans \[0.3, 0.7\] m"),
    ({"profile": "sinusoid", "mean": 0.3, "amplitude": 0.1, "period": 0}, r"extension.period: expected > 0 s, found 0"),
    ({"profile": "random_steps", "low": 0.4, "high": 0.2, "interval": 1, "count": 3}, r"expected low <= high, found low=0.4, high=0.2"),
    ({"profile": "random_steps", "low": 0.1, "high": 0.9, "interval": 1, "count": 3}, r"extension.high: expected a value in \[0, 0.6\] m"),
    ({"profile": "random_steps", "low": 0.1, "high": 0.2, "interval": 1, "count": 0}, r"extension.count: expected an integer >= 1, found 0"),
    ({"profile": "random_steps", "low": 0.1, "high": 0.2, "interval": 1, "count": 1.5}, r"extension.count: expected an integer >= 1"),
    ({"profile": "random_steps", "low": 0.1, "high": 0.2, "interval": 0, "count": 2}, r"extension.interval: expected > 0 s"),
    ({"profile": "random_steps", "low": 0.1, "high": 0.2, "interval": 1, "count": 2, "start": 0.8}, r"extension.start: expected a value in \[0, 0.6\] m"),
]


@pytest.mark.parametrize(("spec", "match"), BAD)
def test_bad_profiles_raise_with_what_was_expected(spec: Any, match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        parse(spec)


def test_validation_uses_the_given_stroke() -> None:
    parse_extension(0.9, 1.0, np.random.default_rng(0))
    with pytest.raises(InvalidOptionError, match=r"expected a value in \[0, 0.3\] m"):
        parse_extension(0.4, 0.3, np.random.default_rng(0))


# ---------------------------------------------------------------------------- the drive
def drive(target: ExtensionProfile, seconds: float, d0: float = 0.0, p: PlantParams | None = None,
          h: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, targets, d and ḋ of the drive following ``target`` with the arm at rest."""
    c = kernel_coefficients(p or PlantParams())
    x = np.zeros(4)
    ext = np.array([d0, 0.0, 0.0])
    n = round(seconds / h)
    t = np.arange(1, n + 1) * h
    tgt, d, v = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        tgt[k] = target.target(k * h)
        advance(c, x, ext, 0.0, 0.0, tgt[k], h, 1)
        d[k], v[k] = ext[0], ext[1]
    return t, tgt, d, v


def test_step_is_followed_within_limits_in_about_the_time_optimal_time() -> None:
    p = PlantParams()
    t, _, d, v = drive(parse({"profile": "step", "start": 0.0, "end": 0.5, "at": 0.0}), 4.0)
    accel = np.diff(np.concatenate(([0.0], v))) / 1e-3
    assert np.all(np.abs(v) <= p.extension_speed_max + 1e-12)
    assert np.all(np.abs(accel) <= p.extension_accel_max + 1e-9)
    assert np.all(np.diff(d) >= -1e-15)  # no overshoot and come-back
    assert d.max() <= 0.5 + 1e-12
    # Bang-coast-bang: 0.2 s up to 0.2 m/s, 2.3 s coasting, 0.2 s braking = 2.7 s; the last
    # 1e-4 m of braking takes √(2·1e-4/a_max) = 14.1 ms, so nothing can be within 1e-4 m of
    # the target before 2.6859 s.
    arrived = t[np.argmax(np.abs(d - 0.5) < 1e-4)]
    assert 2.7 - math.sqrt(2e-4) - 1e-3 <= arrived <= 2.8
    assert d[-1] == pytest.approx(0.5, abs=1e-6) and abs(v[-1]) < 1e-6


def test_fast_ramp_lags_the_target() -> None:
    # 1 m/s asked, 0.2 m/s available: the extension lags by up to 0.4 m, then catches up.
    t, tgt, d, v = drive(parse({"profile": "ramp", "start": 0.0, "end": 0.5, "t0": 0.0, "duration": 0.5}), 3.5)
    assert np.all(d <= tgt + 1e-12)
    at_half = np.searchsorted(t, 0.5)
    assert tgt[at_half] - d[at_half] > 0.35
    assert d[-1] == pytest.approx(0.5, abs=1e-6)


def test_sinusoid_beyond_the_drive_is_followed_with_reduced_amplitude() -> None:
    p = PlantParams()
    # 0.2 m amplitude at 1 Hz asks for 1.26 m/s and 7.9 m/s²; the drive allows 0.2 and 1.
    t, tgt, d, v = drive(parse({"profile": "sinusoid", "mean": 0.3, "amplitude": 0.2, "period": 1.0}), 6.0, d0=0.3)
    late = t > 3.0
    assert np.all(np.abs(v) <= p.extension_speed_max + 1e-12)
    assert np.ptp(d[late]) < 0.5 * np.ptp(tgt[late])
    assert 0.0 <= d.min() and d.max() <= STROKE


def test_target_outside_the_stroke_is_clipped_by_the_drive() -> None:
    p = PlantParams(stroke=0.3)
    t, _, d, _ = drive(constant(0.6), 3.0, p=p)
    assert d.max() <= 0.3 + 1e-12 and d[-1] == pytest.approx(0.3, abs=1e-6)


def test_env_extension_lags_the_target_within_the_drive_limits() -> None:
    p = PlantParams()
    env = RotaryPendulumExtensibleEnv(
        sensors="ideal", extension={"profile": "step", "start": 0.0, "end": 0.3, "at": 0.1}
    )
    env.reset(seed=0, options={"state": [0.0, 0.0, math.pi, 0.0]})
    rates, exts, targets = [], [], []
    for _ in range(2500):
        _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        rates.append(info["extension_rate"])
        exts.append(info["extension"])
        targets.append(info["extension_target"])
    rates_a, exts_a = np.array(rates), np.array(exts)
    assert np.all(np.abs(rates_a) <= p.extension_speed_max + 1e-12)
    assert np.all(np.abs(np.diff(rates_a)) / 1e-3 <= p.extension_accel_max + 1e-9)
    assert np.all(exts_a <= np.array(targets) + 1e-12)
    assert exts_a[99] == 0.0  # nothing moves before the step at 0.1 s
    assert exts_a[-1] == pytest.approx(0.3, abs=1e-6)
