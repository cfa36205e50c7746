"""RLS (16)-(19): exact recovery, frozen parameters, no wind-up, refusal of bad data."""

from __future__ import annotations

import numpy as np
import pytest

from agents.rls import RLS, rls_update
from rip_env.errors import InvalidOptionError

TRUE = np.array([0.1125, 0.0606, 0.156, 0.03, 0.01, 0.1])


def _data(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    phi = rng.standard_normal((n, 6, 2))
    y = np.einsum("kij,i->kj", phi, TRUE)
    return phi, y


def test_recovers_exact_parameters() -> None:
    rng = np.random.default_rng(1)
    r = RLS(np.zeros(6), p0=1e4, lambda0=0.98, mu=1e-3)
    for phi, y in zip(*_data(rng, 1000)):
        assert r.update(phi, y)
    # noise-free data: only the forgotten prior (weight ~1/p0 · Πλ) separates σ̂ from σ
    np.testing.assert_allclose(r.theta, TRUE, rtol=1e-8)
    assert 0.98 < r.forgetting < 1.0


def test_matches_batch_least_squares_with_noise() -> None:
    # λ = 1 throughout: RLS equals batch LS up to the prior's weight 1/p0
    rng = np.random.default_rng(2)
    phi, y = _data(rng, 500)
    y = y + 0.01 * rng.standard_normal(y.shape)
    r = RLS(np.zeros(6), p0=1e8, lambda0=1.0, mu=0.5)
    for k in range(500):
        r.update(phi[k], y[k])
    a = phi.transpose(0, 2, 1).reshape(-1, 6)
    ls = np.linalg.lstsq(a, y.reshape(-1), rcond=None)[0]
    np.testing.assert_allclose(r.theta, ls, rtol=1e-5, atol=1e-8)


def test_forgetting_recursion() -> None:
    r = RLS(np.zeros(6), lambda0=0.98, mu=0.1)
    phi, y = _data(np.random.default_rng(0), 3)
    lam = 0.98
    for k in range(3):
        r.update(phi[k], y[k])
        lam = 0.9 * lam + 0.1
        assert r.forgetting == pytest.approx(lam, rel=1e-14)


def test_frozen_parameters_stay_fixed() -> None:
    rng = np.random.default_rng(3)
    s0 = TRUE.copy()
    s0[[1, 2, 3, 4]] = 0.0
    r = RLS(s0, free=[1, 2, 3, 4], p0=1e4)
    for phi, y in zip(*_data(rng, 300)):
        r.update(phi, y)
    assert r.theta[0] == TRUE[0] and r.theta[5] == TRUE[5]
    np.testing.assert_allclose(r.theta, TRUE, rtol=1e-8)
    assert r.p.shape == (4, 4)


def test_no_windup_without_excitation() -> None:
    # constant forgetting 0.98 and a regressor that excites only one direction
    r = RLS(TRUE, p0=10.0, lambda0=0.98, mu=1e-12, trace_max=100.0)
    phi = np.zeros((6, 2))
    phi[0, 0] = 1.0
    for _ in range(5000):
        r.update(phi, phi.T @ TRUE)
    assert r.trace <= 100.0 + 1e-9
    assert np.all(np.isfinite(r.p))
    np.testing.assert_allclose(r.theta, TRUE, rtol=1e-12)
    # without the cap P would have grown as 0.98^-5000
    assert np.linalg.eigvalsh(r.p).min() >= 0.0


def test_non_finite_data_refused() -> None:
    r = RLS(TRUE)
    before = (r.theta.copy(), r.p.copy())
    phi = np.ones((6, 2))
    phi[2, 1] = np.nan
    assert not r.update(phi, np.zeros(2))
    assert not r.update(np.ones((6, 2)), np.array([np.inf, 0.0]))
    assert r.n_refused == 2
    np.testing.assert_array_equal(r.theta, before[0])
    np.testing.assert_array_equal(r.p, before[1])


def test_kernel_reference_path_agrees() -> None:
    rng = np.random.default_rng(4)
    a = RLS(np.zeros(6), free=[0, 1, 2, 4])
    b = RLS(np.zeros(6), free=[0, 1, 2, 4])
    for phi, y in zip(*_data(rng, 50)):
        a.update(phi, y)
        getattr(rls_update, "py_func", rls_update)(b.theta, b.p, b.free, phi, y, b.scal, b.mu, b.lambda_inf, b.trace_max, b.work, b.err)
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-12)
    np.testing.assert_allclose(a.p, b.p, rtol=1e-10, atol=1e-14)


def test_reset_policy() -> None:
    r = RLS(np.zeros(6), p0=5.0)
    for phi, y in zip(*_data(np.random.default_rng(5), 20)):
        r.update(phi, y)
    est = r.theta.copy()
    r.reset()
    np.testing.assert_array_equal(r.theta, est)
    np.testing.assert_array_equal(r.p, 5.0 * np.eye(6))
    assert r.forgetting == 0.98 and r.n_updates == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"free": [0, 0]}, "distinct"),
        ({"free": [7]}, "distinct"),
        ({"lambda0": 1.5}, "lambda0"),
        ({"p0": -1.0}, "p0"),
        ({"n_outputs": 9}, "n_outputs"),
    ],
)
def test_bad_options(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(InvalidOptionError, match=match):
        RLS(np.zeros(6), **kwargs)  # type: ignore[arg-type]
