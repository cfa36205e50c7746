"""The paper's excitation (20) and its supervisor.

    u_e(t) = a · {sin(πt) + sin(2πt) + sin(4πt) + sin(8πt)}   [A],   a = 2 A in the paper,

added to the control signal during estimation windows: a balanced pendulum alone carries too
little information to identify σ (section 5). Its peak is 2.494·a (5.0 A for a = 2; `tests/test_excitation.py`). NOTES.md: on a
lengthened pendulum under the old gain the full excitation topples it, so the amplitude is
supervised:

- it fades in and out at ``ramp_rate`` [A/s] (no step in the command at window edges);
- it is scaled down linearly as |θ2| goes from ``theta2_soft`` to ``theta2_hard`` and as
  |θ1| goes from ``theta1_soft`` to ``theta1_hard`` [rad] (zero beyond the hard bounds), the
  reduction acting at once and the recovery limited to ``ramp_rate``.

``supervised_amplitude`` is the compiled per-sample rule; ``ExcitationConfig`` holds the
numbers. t is the time since the window opened [s], so every window starts at sin(0) = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba

from rip_env.errors import InvalidOptionError

FREQUENCIES_HZ = (0.5, 1.0, 2.0, 4.0)
"""The four components of (20): sin(πt), sin(2πt), sin(4πt), sin(8πt)."""


@dataclass(frozen=True)
class ExcitationConfig:
    """Amplitude and safety bounds of the supervised excitation (units in the field docs)."""

    amplitude: float = 2.0
    """a [A] of (20); the peak of the sum is 2.494·a."""
    ramp_rate: float = 4.0
    """Fade-in/out and recovery rate of the amplitude [A/s]."""
    theta2_soft: float = 0.06
    """|θ2| [rad] from which the amplitude is reduced (θ2 from the upright, or hanging)."""
    theta2_hard: float = 0.15
    """|θ2| [rad] at which the excitation is off (latched for the rest of the window by the
    self-tuning agent). 0.10/0.25 before issue 11: on a heavy extension near full stroke with a
    weak motor, a pendulum excited to 0.15 rad fell even with the right gain installed."""
    theta1_soft: float = 1.2
    """|θ1| [rad] from which the amplitude is reduced."""
    theta1_hard: float = 2.2
    """|θ1| [rad] at which the excitation is off."""

    def __post_init__(self) -> None:
        for name in ("amplitude", "ramp_rate", "theta2_soft", "theta2_hard", "theta1_soft", "theta1_hard"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InvalidOptionError(f"excitation.{name}: expected a finite number >= 0, found {v!r}")
        if not (self.theta2_soft < self.theta2_hard and self.theta1_soft < self.theta1_hard):
            raise InvalidOptionError(
                "excitation: expected soft < hard bounds, found "
                f"θ2 {self.theta2_soft}/{self.theta2_hard}, θ1 {self.theta1_soft}/{self.theta1_hard}"
            )
        if self.ramp_rate <= 0:
            raise InvalidOptionError(f"excitation.ramp_rate: expected > 0 A/s, found {self.ramp_rate!r}")


@numba.njit(cache=True, nogil=True)
def multisine(t: float) -> float:
    """sin(πt) + sin(2πt) + sin(4πt) + sin(8πt), t [s] (the bracket of (20))."""
    w = math.pi * t
    return math.sin(w) + math.sin(2.0 * w) + math.sin(4.0 * w) + math.sin(8.0 * w)


@numba.njit(cache=True, nogil=True)
def _ramp_down(x: float, soft: float, hard: float) -> float:
    if x <= soft:
        return 1.0
    if x >= hard:
        return 0.0
    return (hard - x) / (hard - soft)


@numba.njit(cache=True, nogil=True)
def supervised_amplitude(
    current: float, target: float, amplitude: float, th1: float, th2: float, dt: float,
    ramp_rate: float, th1_soft: float, th1_hard: float, th2_soft: float, th2_hard: float,
) -> float:
    """Next amplitude [A]: towards ``target`` (0 or ``amplitude``) at ``ramp_rate``, and never
    above ``amplitude`` times the bound factors (applied at once).

    ``th1``, ``th2`` are the arm angle and the pendulum's deviation from its reference [rad].
    """
    step = ramp_rate * dt
    if current < target:
        nxt = min(target, current + step)
    else:
        nxt = max(target, current - step)
    cap = amplitude * min(_ramp_down(abs(th1), th1_soft, th1_hard), _ramp_down(abs(th2), th2_soft, th2_hard))
    return min(nxt, cap)
