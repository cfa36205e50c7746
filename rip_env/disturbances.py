"""Disturbances of an episode: the reset option ``disturbances``.

``env.reset(options={"disturbances": [spec, ...]})`` applies, in that episode only, a list of
disturbance specs (mappings; times in seconds of simulated time since the reset):

==================  ==========================================================================
``kind``            keys (defaults) and what happens
==================  ==========================================================================
``tap``             ``time`` [s], ``impulse`` J [N·m·s]: an impulse on the pendulum joint, applied
                    as the exact velocity jump Δ[θ̇1, θ̇2] = M(θ2, d)⁻¹·[0, J/kτ] (current units,
                    ``rip_env.dynamics.impulse_response``) at the start of the first control
                    period that starts at or after ``time``
``current_pulse``   ``time`` [s], ``duration`` [s], ``current`` [A]: added to the agent's command
                    in the control periods that start in [time, time + duration), before the
                    amplifier's saturation at ±i_max (the drive's current reference is offset;
                    the current loop, the current sensor and the reward's u see it)
``torque_noise``    ``std`` [N·m], ``time`` (0) [s], ``duration`` (None: to the episode's end)
                    [s], ``joint`` ("arm" or "pendulum"): a white torque τ_k ~ N(0, std²) per
                    control period k that starts in the window, drawn from the env's generator
                    (one uniform u per period and spec, τ_k = std·Φ⁻¹(u)), applied as the
                    impulse τ_k·control_dt on that joint at the start of the period (the tap's
                    velocity jump: a torque held over the period, to first order in
                    control_dt)
``sensor_dropout``  ``time`` [s], ``duration`` [s]: the measurements taken at times in
                    [time, time + duration) report the encoders' previous readings (θ1, θ2
                    hold; the current and extension sensors go on)
``sensor_delay``    ``time`` [s], ``duration`` [s], ``delay`` τ [s], a whole number n >= 1 of
                    control periods: the measurements taken at times in the window report what
                    the sensors reported n periods earlier (all four channels; before the
                    first measurement: the reset's)
``drift``           ``param`` (one of ``DRIFT_PARAMS``), ``rate`` r [1/s], ``time`` t0 (0) [s]:
                    from the control period starting at or after t0, the plant's param is
                    value·max(0, 1 + r·(t − t0)) with t the start of the period (held over it)
==================  ==========================================================================

A window is a set of control periods (or of measurements) found with a tolerance of 1e-9 s
(``first_index``). A measurement's time is the end of its control period (``info["time"]``);
the reset's measurement is never disturbed. Dropouts apply after delays (a dropout holds what
was last reported); overlapping delay bursts take the longest delay; several taps, pulses or
noise specs add up; a param drifts under at most one spec. Unknown kinds or keys, missing keys,
non-numbers, NaN or infinite values, negative times, non-positive durations, negative noise
levels, a delay that is not a whole number of control periods and a param outside
``DRIFT_PARAMS`` raise ``InvalidOptionError`` naming the spec, the key, what was expected and
what was found.

What was applied is in ``info["disturbance"]`` at every step (and reset) of an episode with
disturbances (``Disturbances.info``); an episode without the option has no such key and runs
exactly the code it ran before. The vector env applies the same ``Disturbances`` to its batch
columns, so its envs stay bit-identical to single envs.
"""

from __future__ import annotations

import math
import numbers
import sys
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rip_env.dynamics import impulse_response
from rip_env.errors import InvalidOptionError
from rip_env.params import K_S4, K_S5, K_S6, PlantParams
from rip_env.sensors import normal_quantile

KINDS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "tap": (("time", "impulse"), {}),
    "current_pulse": (("time", "duration", "current"), {}),
    "torque_noise": (("std",), {"time": 0.0, "duration": None, "joint": "arm"}),
    "sensor_dropout": (("time", "duration"), {}),
    "sensor_delay": (("time", "duration", "delay"), {}),
    "drift": (("param", "rate"), {"time": 0.0}),
}
"""Each kind's required keys and its optional keys with their defaults (besides ``kind``)."""

DRIFT_PARAMS: dict[str, int] = {"arm_viscous": K_S4, "pendulum_viscous": K_S5, "arm_coulomb": K_S6}
"""The ``PlantParams`` fields a ``drift`` may change (the frictions, b1, b2, d1), and the
kernel coefficient (``rip_env.params.K_*``, the field / kτ) each one sets."""

JOINTS = ("arm", "pendulum")
TIME_TOL = 1e-9
"""Tolerance [s] of the windows: a period starting at t belongs to [a, b) if a − tol <= t < b − tol."""

_NEVER = sys.maxsize
# The pure-Python form of Φ⁻¹ (the same function as the sensor noise's, without compiling it
# for a Python caller: numba's dispatcher keeps it as py_func).
_ndtri = getattr(normal_quantile, "py_func", normal_quantile)


def first_index(t: float, dt: float) -> int:
    """The smallest k >= 0 with k·dt >= t − ``TIME_TOL`` (the first period of a window from t [s]
    with periods of dt [s]), found with the very float comparison the windows state."""
    lim = t - TIME_TOL
    k = max(0, math.ceil(lim / dt))
    while k > 0 and (k - 1) * dt >= lim:
        k -= 1
    while k * dt < lim:
        k += 1
    return k


def _number(where: str, key: str, v: Any, low: float | None = None, strict: bool = False) -> float:
    """``v`` as a finite float (>= low, or > low with ``strict``), else ``InvalidOptionError``."""
    bound = "" if low is None else f" {'>' if strict else '>='} {low:g}"
    expected = f"{where}: {key}: expected a finite number{bound}"
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise InvalidOptionError(f"{expected}, found {v!r}")
    x = float(v)
    if not math.isfinite(x) or (low is not None and (x <= low if strict else x < low)):
        raise InvalidOptionError(f"{expected}, found {v!r}")
    return x


@dataclass(frozen=True)
class _Window:
    """Indices first <= k < stop (control periods or measurements)."""

    first: int
    stop: int

    def __contains__(self, k: int) -> bool:
        return self.first <= k < self.stop


def _window(t: float, duration: float | None, dt: float) -> _Window:
    first = first_index(t, dt)
    return _Window(first, _NEVER if duration is None else max(first, first_index(t + duration, dt)))


def parse_disturbances(spec: Any) -> tuple[dict[str, Any], ...]:
    """Validate the ``disturbances`` reset option: a list of spec mappings (module docstring),
    or ``None``. Returns the specs with their defaults filled in (floats for numbers)."""
    if spec is None:
        return ()
    if isinstance(spec, (str, bytes, Mapping)) or not isinstance(spec, Sequence):
        raise InvalidOptionError(
            f"options['disturbances']: expected a list of disturbance mappings, found {spec!r}"
        )
    out = []
    drifted: dict[str, int] = {}
    for n, d in enumerate(spec):
        where = f"disturbances[{n}]"
        if not isinstance(d, Mapping):
            raise InvalidOptionError(f"{where}: expected a mapping with a 'kind', found {d!r}")
        kind = d.get("kind")
        if not isinstance(kind, str) or kind not in KINDS:
            raise InvalidOptionError(f"{where}: kind: expected one of {list(KINDS)}, found {kind!r}")
        where = f"disturbances[{n}] ({kind})"
        required, optional = KINDS[kind]
        allowed = ("kind", *required, *optional)
        unknown = [k for k in d if k not in allowed]
        if unknown:
            raise InvalidOptionError(
                f"{where}: unknown key(s) {unknown!r}; expected some of {list(allowed)}"
            )
        missing = [k for k in required if k not in d]
        if missing:
            raise InvalidOptionError(f"{where}: expected the key(s) {list(required)}, missing {missing}")
        v: dict[str, Any] = {"kind": kind, **optional, **{k: d[k] for k in d if k != "kind"}}
        v["time"] = _number(where, "time", v["time"], 0.0)
        if kind == "tap":
            v["impulse"] = _number(where, "impulse", v["impulse"])
        elif kind == "current_pulse":
            v["duration"] = _number(where, "duration", v["duration"], 0.0, strict=True)
            v["current"] = _number(where, "current", v["current"])
        elif kind == "torque_noise":
            v["std"] = _number(where, "std", v["std"], 0.0)
            if v["duration"] is not None:
                v["duration"] = _number(where, "duration", v["duration"], 0.0, strict=True)
            if v["joint"] not in JOINTS:
                raise InvalidOptionError(f"{where}: joint: expected one of {list(JOINTS)}, found {v['joint']!r}")
        elif kind in ("sensor_dropout", "sensor_delay"):
            v["duration"] = _number(where, "duration", v["duration"], 0.0, strict=True)
            if kind == "sensor_delay":
                v["delay"] = _number(where, "delay", v["delay"], 0.0, strict=True)
        else:  # drift
            if not isinstance(v["param"], str) or v["param"] not in DRIFT_PARAMS:
                raise InvalidOptionError(
                    f"{where}: param: expected one of {list(DRIFT_PARAMS)}, found {v['param']!r}"
                )
            if v["param"] in drifted:
                raise InvalidOptionError(
                    f"{where}: param: expected each param to drift under one spec, found "
                    f"{v['param']!r} already in disturbances[{drifted[v['param']]}]"
                )
            drifted[v["param"]] = n
            v["rate"] = _number(where, "rate", v["rate"])
        out.append(v)
    return tuple(out)


def delay_periods(where: str, delay: float, control_dt: float) -> int:
    """``delay`` [s] as a whole number n >= 1 of control periods of ``control_dt`` [s]."""
    n = round(delay / control_dt)
    if n < 1 or abs(n * control_dt - delay) > 1e-9 * delay:
        raise InvalidOptionError(
            f"{where}: delay: expected a whole number of control periods ({control_dt!r} s), "
            f"found {delay!r} s ({delay / control_dt:.6g} periods)"
        )
    return int(n)


Reading = tuple[float, float, float, float]
"""A measurement as the task reads it: (θ1 rad, θ2 rad, i A, d m)."""


class Disturbances:
    """The disturbances of one episode, in control periods, and what they applied last.

    Built at a reset from validated specs (``parse_disturbances``), the control period
    ``control_dt`` [s] and the episode's plant (kτ for the impulses, the frictions that
    drift). Per control period k (k periods since the reset) the env calls ``before_step``
    (drift, impulses, the current offset) and, with ``sensors`` True, ``measure`` on the
    sensors' reading; ``info`` reports what was applied.
    """

    def __init__(self, specs: tuple[dict[str, Any], ...], control_dt: float, params: PlantParams) -> None:
        dt = float(control_dt)
        self.specs = specs
        self.control_dt = dt
        self._kt = params.torque_constant
        self._taps: list[tuple[int, int, float]] = []
        self._pulses: list[tuple[int, _Window, float]] = []
        self._noises: list[tuple[int, _Window, float, int]] = []
        self._dropouts: list[tuple[int, _Window]] = []
        self._delays: list[tuple[int, _Window, int]] = []
        self._drifts: list[tuple[int, int, float, float, int, float, int]] = []
        for n, s in enumerate(specs):
            kind = s["kind"]
            if kind == "tap":
                self._taps.append((n, first_index(s["time"], dt), s["impulse"]))
            elif kind == "current_pulse":
                self._pulses.append((n, _window(s["time"], s["duration"], dt), s["current"]))
            elif kind == "torque_noise":
                self._noises.append(
                    (n, _window(s["time"], s["duration"], dt), s["std"], JOINTS.index(s["joint"]))
                )
            elif kind == "sensor_dropout":
                self._dropouts.append((n, _window(s["time"], s["duration"], dt)))
            elif kind == "sensor_delay":
                periods = delay_periods(f"disturbances[{n}] (sensor_delay)", s["delay"], dt)
                self._delays.append((n, _window(s["time"], s["duration"], dt), periods))
            else:
                param = s["param"]
                self._drifts.append((
                    n, first_index(s["time"], dt), s["time"], s["rate"], DRIFT_PARAMS[param],
                    float(getattr(params, param)), list(DRIFT_PARAMS).index(param),
                ))
        self.sensors = bool(self._dropouts or self._delays)
        """Whether ``measure`` can change a reading (a dropout or delay spec)."""
        self.drifts = bool(self._drifts)
        """Whether the plant's coefficients change over the episode."""
        longest = max((p for _, _, p in self._delays), default=0)
        self._history: deque[Reading] = deque(maxlen=longest + 1)
        self._base_friction = (params.arm_viscous, params.pendulum_viscous, params.arm_coulomb)
        self._reported: Reading = (0.0, 0.0, 0.0, 0.0)
        self._clear()

    def _clear(self) -> None:
        self._active = np.zeros(len(self.specs), dtype=np.bool_)
        self._current = 0.0
        self._torque = [0.0, 0.0]
        self._tap = 0.0
        self._jump = (0.0, 0.0)
        self._dropout = False
        self._delay = 0
        self._friction = list(self._base_friction)

    def start(self, reading: Reading) -> None:
        """At the reset: the reset's reading (never disturbed) starts the sensor history."""
        self._clear()
        self._history.clear()
        self._history.append(reading)
        self._reported = reading

    def before_step(
        self,
        k: int,
        rng: np.random.Generator,
        c: NDArray[np.float64],
        x: NDArray[np.float64],
        ext: NDArray[np.float64],
    ) -> float:
        """Apply the disturbances of control period k, before its physics.

        Sets the drifting coefficients of ``c`` (``rip_env.params.kernel_coefficients``),
        draws the torque noise from ``rng`` (spec order) and adds the velocity jump of the
        taps and noise impulses to x = [θ1, θ̇1, θ2, θ̇2] (in place, at θ2 = x[2] and d =
        ext[0]). Returns the current [A] to add to the agent's command.
        """
        self._clear()
        active = self._active
        for n, first, t0, rate, idx, base, slot in self._drifts:
            if k >= first:
                factor = max(0.0, 1.0 + rate * (k * self.control_dt - t0))
                value = base * factor
                # value / kτ: the coefficient kernel_coefficients gives a plant with this value.
                c[idx] = value / self._kt
                self._friction[slot] = value
                active[n] = True
        current = 0.0
        for n, window, amps in self._pulses:
            if k in window:
                current += amps
                active[n] = True
        self._current = current
        p1 = p2 = 0.0
        for n, at, impulse in self._taps:
            if k == at:
                p2 += impulse
                self._tap += impulse
                active[n] = True
        for n, window, std, joint in self._noises:
            if k in window:
                tau = std * _ndtri(rng.random())
                self._torque[joint] += tau
                if joint == 0:
                    p1 += tau * self.control_dt
                else:
                    p2 += tau * self.control_dt
                active[n] = True
        if p1 != 0.0 or p2 != 0.0:
            dw1, dw2 = impulse_response(c, float(x[2]), float(ext[0]), p1 / self._kt, p2 / self._kt)
            x[1] += dw1
            x[3] += dw2
            self._jump = (dw1, dw2)
        return current

    def measure(self, m: int, reading: Reading) -> Reading:
        """What measurement m (taken at m·control_dt, m >= 1) reports, given the sensors'
        ``reading``: delayed by the longest active delay, then the angles held by a dropout."""
        self._history.append(reading)
        out = reading
        delay = 0
        for n, window, periods in self._delays:
            if m in window:
                delay = max(delay, periods)
                self._active[n] = True
        if delay:
            h = self._history
            out = h[-1 - delay] if len(h) > delay else h[0]
        for n, window in self._dropouts:
            if m in window:
                self._dropout = True
                self._active[n] = True
        if self._dropout:
            out = (self._reported[0], self._reported[1], out[2], out[3])
        self._delay = delay
        self._reported = out
        return out

    def info(self) -> dict[str, Any]:
        """What the last control period applied (the reset's: nothing), fresh objects:

        - ``active`` bool (n_specs,): the specs that acted (a drift from its start on);
        - ``current`` [A]: the pulse current added to the command;
        - ``torque`` (2,) [N·m]: the noise torques [arm, pendulum];
        - ``tap`` [N·m·s]: the impulse of the taps on the pendulum joint;
        - ``velocity_jump`` (2,) [rad/s]: Δ[θ̇1, θ̇2] the taps and noise impulses applied at
          the period's start;
        - ``dropout`` bool: the measurement's angles are the previous ones;
        - ``delay`` [s]: how late the measurement is (0 without a delay burst);
        - ``friction`` (3,): [arm_viscous N·m·s/rad, pendulum_viscous N·m·s/rad,
          arm_coulomb N·m] in effect (the episode's values unless drifting).
        """
        return {
            "active": self._active.copy(),
            "current": self._current,
            "torque": np.array(self._torque),
            "tap": self._tap,
            "velocity_jump": np.array(self._jump),
            "dropout": self._dropout,
            "delay": self._delay * self.control_dt,
            "friction": np.array(self._friction),
        }


INFO_KEYS: dict[str, tuple[tuple[int, ...], Any]] = {
    "active": ((), np.bool_),
    "current": ((), np.float64),
    "torque": ((2,), np.float64),
    "tap": ((), np.float64),
    "velocity_jump": ((2,), np.float64),
    "dropout": ((), np.bool_),
    "delay": ((), np.float64),
    "friction": ((3,), np.float64),
}
"""The keys of ``Disturbances.info``, each with its per-env shape and dtype (``active`` has
one entry per spec: the vector env pads it to its longest list)."""
