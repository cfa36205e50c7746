"""The excitation (20) directly: its frequencies, amplitudes and phases by FFT.

(20): u_e(t) = 2·{sin(πt) + sin(2πt) + sin(4πt) + sin(8πt)} [A]. ``agents.excitation.multisine``
is the bracket, ``FREQUENCIES_HZ`` its components (ω/2π), and the agent multiplies the bracket
by the supervised amplitude (a = 2 A in the paper). Sampled at the paper's T = 1 ms over a
whole number of periods of the lowest component, each component falls on one FFT bin exactly,
so the spectrum must be four unit sines at FREQUENCIES_HZ and nothing else.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.excitation import FREQUENCIES_HZ, multisine

T = 1e-3
DURATION = 8.0  # four periods of the 0.5 Hz component
PAPER_OMEGAS = (math.pi, 2 * math.pi, 4 * math.pi, 8 * math.pi)  # rad/s, the arguments of (20)


def _spectrum(kernel: object) -> tuple[np.ndarray, np.ndarray]:
    n = round(DURATION / T)
    t = np.arange(n) * T
    u = np.array([kernel(x) for x in t])  # type: ignore[operator]
    return np.fft.rfftfreq(n, T), np.fft.rfft(u) / (n / 2)


def test_frequencies_are_those_of_equation_20() -> None:
    assert FREQUENCIES_HZ == pytest.approx(tuple(w / (2 * math.pi) for w in PAPER_OMEGAS), rel=1e-15)


@pytest.mark.parametrize("kernel", [multisine, multisine.py_func], ids=["jit", "python"])
def test_spectrum_is_four_unit_sines_at_the_documented_frequencies(kernel: object) -> None:
    freqs, spec = _spectrum(kernel)
    mag = np.abs(spec)
    peaks = np.flatnonzero(mag > 0.5)
    np.testing.assert_allclose(freqs[peaks], FREQUENCIES_HZ, rtol=0, atol=1e-12)
    # unit amplitude each (so the paper's a = 2 A gives 2 A per component) ...
    np.testing.assert_allclose(mag[peaks], 1.0, rtol=0, atol=1e-9)
    # ... in sine phase (all start at 0 at t = 0: a window opens without a step)
    np.testing.assert_allclose(np.angle(spec[peaks]), -math.pi / 2, rtol=0, atol=1e-9)
    # and nothing anywhere else
    rest = np.delete(mag, peaks)
    assert rest.max() < 1e-9


def test_bracket_starts_at_zero_and_repeats_every_two_seconds() -> None:
    t = np.linspace(0.0, 2.0, 2001)
    u = np.array([multisine(x) for x in t])
    assert multisine(0.0) == 0.0
    np.testing.assert_allclose([multisine(x + 2.0) for x in t], u, rtol=0, atol=1e-12)
    # The peak of the bracket is 2.4943 (at t ≈ 0.0865 s; numpy on a 1 µs grid of the formula),
    # so (20) with a = 2 A peaks near 5.0 A, as agents/excitation.py and docs/agents.md say.
    fine = np.linspace(0.0, 2.0, 2_000_001)
    formula = sum(np.sin(w * fine) for w in PAPER_OMEGAS)
    assert np.abs(u).max() == pytest.approx(np.abs(formula).max(), abs=5e-3)
    assert np.abs(formula).max() == pytest.approx(2.4943, abs=1e-4)
