"""The eigenvalue gate on an estimate with a known small jitter: the change is *relative*.

``agents.gate``: every ``every`` samples the three non-trivial eigenvalues of A(σ̂) (as
[Re, Im] × 3, sorted by real then imaginary part) go into a ring buffer of window/every slots;
``change`` = max_j ‖λ_j − λ_now‖ / ‖λ_now‖ over the buffer, and the gate is converged when the
buffer is full, every model was plausible and change ≤ tol.

The reference here recomputes that from numpy's general eigenvalue routine on
``rip_env.linear.linear_matrices`` (independent of the gate's closed-form cubic). The jitter is
chosen so that the relative change sits well inside tol while the absolute one does not
(‖λ‖ ≈ 7.8 1/s at Table 1), so a gate that forgot to divide by ‖λ_now‖ would never converge.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.gate import EigenvalueGate
from rip_env.linear import linear_matrices
from rip_env.params import TABLE1_SIGMA

T1 = np.array(TABLE1_SIGMA)
L1, G = 0.435, 9.81
WINDOW, EVERY, TOL = 100, 10, 0.02


def _eigen_vector(sig: np.ndarray) -> np.ndarray:
    """[Re λ1, Im λ1, Re λ2, Im λ2, Re λ3, Im λ3] of A(σ), zero eigenvalue dropped, sorted."""
    a, _ = linear_matrices(sig, L1, G)
    ev = np.linalg.eigvals(a)
    ev = ev[np.argsort(np.abs(ev))][1:]
    ev = ev[np.lexsort((ev.imag, ev.real))]
    return np.column_stack([ev.real, ev.imag]).reshape(-1)


def _reference_change(history: list[np.ndarray]) -> float:
    now = history[-1]
    return max(float(np.linalg.norm(v - now)) for v in history) / float(np.linalg.norm(now))


def _run(jitter: float, seed: int, n_samples: int = 600) -> list[tuple[float, bool, float, bool]]:
    """Feed σ = T1·(1 + jitter·u), u ~ U(-1, 1) per entry and sample; at every evaluation after
    the buffer filled return (gate change, gate converged, reference change, reference converged)."""
    rng = np.random.default_rng(seed)
    gate = EigenvalueGate(L1, G, window=WINDOW, every=EVERY, tol=TOL)
    slots = WINDOW // EVERY
    history: list[np.ndarray] = []
    out = []
    for k in range(1, n_samples + 1):
        sig = T1 * (1.0 + jitter * rng.uniform(-1.0, 1.0, 6))
        converged = gate.update(sig)
        assert converged == gate.converged
        if k % EVERY:
            continue
        history = (history + [_eigen_vector(sig)])[-slots:]
        if len(history) < slots:
            assert not converged and gate.change == math.inf
            continue
        ref = _reference_change(history)
        out.append((gate.change, converged, ref, ref <= TOL))
    return out


def test_eigenvalue_norm_makes_relative_and_absolute_change_differ() -> None:
    # The premise of the jitter tests: ‖λ‖ is far from 1, so relative ≠ absolute.
    assert np.linalg.norm(_eigen_vector(T1)) == pytest.approx(7.81, abs=0.01)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_small_relative_jitter_converges_with_the_documented_change(seed: int) -> None:
    rows = _run(jitter=0.007, seed=seed)  # ±0.7 % per entry
    assert len(rows) == 51
    for change, converged, ref, ref_converged in rows:
        assert change == pytest.approx(ref, rel=1e-9)
        assert converged == ref_converged
    refs = [r[2] for r in rows]
    # every window moves by a visible amount, but by less than tol relative; absolute ‖Δλ‖ > tol
    assert 0.1 * TOL < min(refs) and max(refs) < TOL
    assert min(refs) * np.linalg.norm(_eigen_vector(T1)) > TOL
    assert all(r[1] for r in rows)


def test_larger_jitter_is_not_converged_and_reports_its_change() -> None:
    rows = _run(jitter=0.05, seed=4)
    for change, converged, ref, ref_converged in rows:
        assert change == pytest.approx(ref, rel=1e-9)
        assert converged == ref_converged
    assert not any(r[1] for r in rows)
    assert min(r[2] for r in rows) > TOL
