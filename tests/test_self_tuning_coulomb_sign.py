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
    fast = _run(th1, th2)
    diff = th1 - _delay(th1, 2 * h)
    sign_ref = _filt(0, TAU_F, np.sign(diff))
    k0 = 500
    scale = np.abs(sign_ref).max()
    np.testing.assert_allclose(centred[k0:, 5, 0], sign_ref[k0:], rtol=0, atol=1e-6 * scale)
    # the default's sign (held fast velocity) lags at the reversals: visibly different
    assert np.abs(fast[k0:, 5, 0] - sign_ref[k0:]).max() > 0.2 * scale
    # every linear entry is delayed by h samples (the default's by D)
    for tau, row, col, kind, x in ((TAU_F, 0, 0, 2, th1), (TAU_F, 3, 0, 1, th1), (TAU_P, 4, 1, 1, th2)):
        ref = _filt(kind, tau, x)
        sc = np.abs(ref).max()
        np.testing.assert_allclose(centred[k0:, row, col], _delay(ref, h)[k0:], rtol=0, atol=1e-6 * sc)
        np.testing.assert_allclose(fast[k0:, row, col], _delay(ref, d)[k0:], rtol=0, atol=1e-6 * sc)


def test_coulomb_sign_is_validated() -> None:
    with pytest.raises(InvalidOptionError, match=r"coulomb_sign: expected one of \['fast', 'centred'\]"):
        SelfTuningConfig(coulomb_sign="central")
    with pytest.raises(InvalidOptionError, match="coulomb_sign: expected 'fast' with regressor='paper'"):
        SelfTuningLQR(coulomb_sign="centred", regressor="paper")
    with pytest.raises(InvalidOptionError, match="coulomb_half_width"):
        SelfTuningConfig(coulomb_half_width=0.0)
