"""Extension scenarios: the prescribed target d*(t) that the extension drive follows.

Every profile is one representation: a piecewise-linear curve through breakpoints
(tₖ, dₖ), held constant before the first and after the last, plus an optional sinusoid
A·sin(2π t / T + φ). The drive (``rip_env.dynamics.drive_acceleration``) then limits speed
and acceleration, so the real extension lags the target.

``parse_extension`` turns the ``extension`` reset option into a profile:

================  =============================================  ===========================
profile           keys (metres and seconds)                      meaning
================  =============================================  ===========================
``constant``      ``value``                                       d* = value
``step``          ``start``, ``end``, ``at``                       start, then end from t = at
``ramp``          ``start``, ``end``, ``t0``, ``duration``         linear from t0 over duration
``sinusoid``      ``mean``, ``amplitude``, ``period``, ``phase``   mean + amplitude·sin(...)
``random_steps``  ``low``, ``high``, ``interval``, ``count``       a new uniform level every
                  (``start`` optional, default ``low``)            ``interval`` s, drawn from
                                                                  the env's generator
================  =============================================  ===========================

Every value must lie within [0, stroke]; unknown keys raise ``InvalidOptionError``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env.errors import InvalidOptionError


@dataclass(frozen=True)
class ExtensionProfile:
    """d*(t) = interp(t; times, values) + amplitude·sin(2π t/period + phase)   [m], t [s]."""

    times: NDArray[np.float64]
    values: NDArray[np.float64]
    amplitude: float = 0.0
    period: float = 1.0
    phase: float = 0.0

    def target(self, t: float) -> float:
        """The target extension d*(t) [m] at time t [s]."""
        return profile_value(self.times, self.values, self.amplitude, self.period, self.phase, t)


@numba.njit(cache=True, nogil=True)
def profile_value(
    times: NDArray[np.float64],
    values: NDArray[np.float64],
    amplitude: float,
    period: float,
    phase: float,
    t: float,
) -> float:
    """Evaluate a profile (see ``ExtensionProfile``) at t [s]."""
    j = np.searchsorted(times, t, side="right")
    n = times.shape[0]
    if j == 0:
        base = values[0]
    elif j >= n:
        base = values[n - 1]
    else:
        t0, t1 = times[j - 1], times[j]
        base = values[j - 1] + (values[j] - values[j - 1]) * (t - t0) / (t1 - t0)
    if amplitude != 0.0:
        base += amplitude * math.sin(2.0 * math.pi * t / period + phase)
    return base


def constant(value: float) -> ExtensionProfile:
    """A constant target d* = value [m]."""
    return ExtensionProfile(np.array([0.0]), np.array([float(value)]))


_KEYS: dict[str, tuple[tuple[str, ...], dict[str, float]]] = {
    # profile: (required keys, optional keys with defaults)
    "constant": (("value",), {}),
    "step": (("start", "end", "at"), {}),
    "ramp": (("start", "end", "t0", "duration"), {}),
    "sinusoid": (("mean", "amplitude", "period"), {"phase": 0.0}),
    "random_steps": (("low", "high", "interval", "count"), {"start": math.nan}),
}

PROFILE_NAMES: tuple[str, ...] = tuple(_KEYS)


def _number(spec: Mapping[str, Any], key: str) -> float:
    v = spec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InvalidOptionError(f"extension.{key}: expected a real number, found {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise InvalidOptionError(f"extension.{key}: expected a finite number, found {v!r}")
    return v


def parse_extension(
    spec: Mapping[str, Any] | float | int, stroke: float, rng: np.random.Generator
) -> ExtensionProfile:
    """Build and validate a profile from a reset option.

    ``spec`` is a number (a constant extension [m]) or a mapping with ``profile`` and that
    profile's keys (module docstring). ``rng`` draws the levels of ``random_steps``.
    """
    if isinstance(spec, (int, float, np.integer, np.floating)) and not isinstance(spec, bool):
        spec = {"profile": "constant", "value": float(spec)}
    if not isinstance(spec, Mapping):
        raise InvalidOptionError(
            f"extension: expected a number [m] or a mapping with 'profile', found {spec!r}"
        )
    name = spec.get("profile")
    if name not in _KEYS:
        raise InvalidOptionError(
            f"extension.profile: expected one of {list(_KEYS)}, found {name!r}"
        )
    required, optional = _KEYS[name]
    allowed = {"profile", *required, *optional}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise InvalidOptionError(
            f"extension: unknown key(s) {unknown} for profile {name!r}; expected {sorted(allowed)}"
        )
    missing = [k for k in required if k not in spec]
    if missing:
        raise InvalidOptionError(f"extension: profile {name!r} needs key(s) {missing}")
    v = {k: _number(spec, k) for k in required}
    for k, default in optional.items():
        v[k] = _number(spec, k) if k in spec else default

    def in_stroke(*keys: str) -> None:
        for k in keys:
            if not 0.0 <= v[k] <= stroke:
                raise InvalidOptionError(
                    f"extension.{k}: expected a value in [0, {stroke}] m, found {v[k]!r}"
                )

    if name == "constant":
        in_stroke("value")
        return constant(v["value"])
    if name == "step":
        in_stroke("start", "end")
        if v["at"] < 0:
            raise InvalidOptionError(f"extension.at: expected >= 0 s, found {v['at']!r}")
        return ExtensionProfile(np.array([v["at"], v["at"]]), np.array([v["start"], v["end"]]))
    if name == "ramp":
        in_stroke("start", "end")
        if v["t0"] < 0 or v["duration"] <= 0:
            raise InvalidOptionError(
                f"extension: expected t0 >= 0 and duration > 0 s, found t0={v['t0']!r}, "
                f"duration={v['duration']!r}"
            )
        return ExtensionProfile(
            np.array([v["t0"], v["t0"] + v["duration"]]), np.array([v["start"], v["end"]])
        )
    if name == "sinusoid":
        lo, hi = v["mean"] - abs(v["amplitude"]), v["mean"] + abs(v["amplitude"])
        if lo < 0 or hi > stroke:
            raise InvalidOptionError(
                f"extension: sinusoid spans [{lo:.4g}, {hi:.4g}] m, expected within [0, {stroke}] m"
            )
        if v["period"] <= 0:
            raise InvalidOptionError(f"extension.period: expected > 0 s, found {v['period']!r}")
        return ExtensionProfile(
            np.array([0.0]), np.array([v["mean"]]), v["amplitude"], v["period"], v["phase"]
        )
    # random_steps
    in_stroke("low", "high")
    if v["low"] > v["high"]:
        raise InvalidOptionError(
            f"extension: expected low <= high, found low={v['low']!r}, high={v['high']!r}"
        )
    count = v["count"]
    if count < 1 or count != int(count):
        raise InvalidOptionError(f"extension.count: expected an integer >= 1, found {count!r}")
    if v["interval"] <= 0:
        raise InvalidOptionError(f"extension.interval: expected > 0 s, found {v['interval']!r}")
    start = v["low"] if math.isnan(v["start"]) else v["start"]
    if not 0.0 <= start <= stroke:
        raise InvalidOptionError(f"extension.start: expected a value in [0, {stroke}] m, found {start!r}")
    levels = rng.uniform(v["low"], v["high"], size=int(count))
    switch = v["interval"] * np.arange(1, int(count) + 1)
    times = np.repeat(switch, 2)
    values = np.empty(2 * int(count))
    values[0::2] = np.concatenate(([start], levels[:-1]))
    values[1::2] = levels
    return ExtensionProfile(times, values)
