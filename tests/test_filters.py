"""Filters G0, G1, G2 of (12) discretized by (13): frequency responses and the kernel."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from agents.filters import FilterBank, continuous_filter, df2t_step, discrete_filter
from rip_env.errors import InvalidOptionError

DT = 1e-3


@pytest.mark.parametrize("tau", [0.01, 0.02, 0.03])
@pytest.mark.parametrize("kind", [0, 1, 2])
def test_frequency_response_matches_continuous(kind: int, tau: float) -> None:
    b, a = discrete_filter(kind, tau, DT)
    num, den = continuous_filter(kind, tau)
    w = np.logspace(-1, np.log10(0.1 * np.pi / DT), 60)  # up to a tenth of Nyquist [rad/s]
    _, hd = scipy.signal.freqz(b, a, worN=w * DT)
    hc = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    # bilinear warping: relative error ≈ (ωT)²/12 per differentiator order, plus the filter's
    err = np.abs(hd - hc) / np.abs(hc)
    assert err.max() < 0.03
    lo = w < 0.02 * np.pi / DT
    assert err[lo].max() < 2e-3


def test_g1_g2_are_derivatives_of_g0() -> None:
    # on a smooth signal, G1 θ ≈ d/dt (G0 θ) and G2 θ ≈ d²/dt² (G0 θ)
    t = np.arange(0, 4, DT)
    x = np.sin(2 * np.pi * 0.7 * t) + 0.3 * np.sin(2 * np.pi * 3.1 * t)
    bank = FilterBank((0, 1, 2), 0.02, DT)
    bank.reset(np.array([x[0]] * 3))
    y = bank.run(np.repeat(x[:, None], 3, axis=1))
    d1 = np.gradient(y[:, 0], DT)
    d2 = np.gradient(d1, DT)
    sl = slice(500, -5)
    assert np.abs(y[sl, 1] - d1[sl]).max() < 2e-3 * np.abs(d1[sl]).max()
    assert np.abs(y[sl, 2] - d2[sl]).max() < 1e-2 * np.abs(d2[sl]).max()


def test_kernel_equals_lfilter_and_reference() -> None:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((400, 3))
    bank = FilterBank((0, 1, 2), (0.01, 0.02, 0.03), DT)
    y = bank.run(x)
    for k, (kind, tau) in enumerate(zip((0, 1, 2), (0.01, 0.02, 0.03))):
        b, a = discrete_filter(kind, tau, DT)
        np.testing.assert_allclose(y[:, k], scipy.signal.lfilter(b, a, x[:, k]), rtol=1e-9, atol=1e-9)
    ref = FilterBank((0, 1, 2), (0.01, 0.02, 0.03), DT)
    out = np.zeros(3)
    for k in range(x.shape[0]):
        getattr(df2t_step, "py_func", df2t_step)(ref.fb, x[k], out, 0, 3)
        np.testing.assert_allclose(out, y[k], rtol=1e-12, atol=1e-12)


def test_steady_state_reset_has_no_transient() -> None:
    bank = FilterBank((0, 1, 2), 0.02, DT)
    bank.reset(np.array([0.7, 0.7, 0.7]))
    y = bank.run(np.full((50, 3), 0.7))
    np.testing.assert_allclose(y[:, 0], 0.7, rtol=1e-9)
    np.testing.assert_allclose(y[:, 1:], 0.0, atol=1e-9)


def test_dc_gain_of_g0_is_one() -> None:
    b, a = discrete_filter(0, 0.03, DT)
    assert b.sum() / a.sum() == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), "x"])
def test_bad_time_constant(bad: object) -> None:
    with pytest.raises(InvalidOptionError, match="expected a positive number"):
        discrete_filter(0, bad, DT)  # type: ignore[arg-type]


def test_bad_kind() -> None:
    with pytest.raises(InvalidOptionError, match="expected 0, 1 or 2"):
        continuous_filter(3, 0.01)


def test_bank_takes_strided_inputs() -> None:
    # the kernels have explicit C-contiguous signatures: the bank's Python methods make
    # strided inputs contiguous rather than raising numba's "no matching definition"
    rows = np.arange(12.0).reshape(2, 6)
    strided, dense = rows[0, ::2], np.ascontiguousarray(rows[0, ::2])
    assert not strided.flags.c_contiguous
    a, b = FilterBank((0, 1, 2), 0.02, DT), FilterBank((0, 1, 2), 0.02, DT)
    a.reset(strided)
    b.reset(dense)
    np.testing.assert_array_equal(a.step(strided), b.step(dense))


@pytest.mark.parametrize("kind", [0, 1, 2])
@pytest.mark.parametrize("tau", [1e-3, 0.01, 0.03, 0.0522, 0.06, 0.104, 0.24])
def test_closed_form_tustin_equals_scipy_bilinear(kind: int, tau: float) -> None:
    from agents.filters import packed_bank, tustin_filter

    b, a = discrete_filter(kind, tau, DT)
    b2, a2 = tustin_filter(kind, tau, DT)
    np.testing.assert_allclose(b2, b, rtol=0, atol=1e-15 * np.abs(b).max())
    np.testing.assert_allclose(a2, a, rtol=0, atol=1e-14)
    fb = packed_bank((kind,), (tau,), DT, closed_form=True)
    np.testing.assert_array_equal(fb[0, :8], np.concatenate((b2, a2)))


def test_closed_form_tustin_checks_its_arguments() -> None:
    from agents.filters import tustin_filter

    with pytest.raises(InvalidOptionError, match="expected a positive number"):
        tustin_filter(0, -0.01, DT)
    with pytest.raises(InvalidOptionError, match="expected 0, 1 or 2"):
        tustin_filter(3, 0.01, DT)
