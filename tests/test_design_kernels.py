"""The compiled design kernels' small dense algebra (``agents.lqr._mm``, ``_solve``, ``_eye``,
and ``_eig``, the direct LAPACK dgeev call) against numpy, and what a cold start of the self-tuning agent compiles (issue 15: compile
less; issue 11: nothing may compile at the first redesign of a running loop)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from agents.lqr import _eig, _eye, _mm, _solve

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("dtype", [np.float64, np.complex128])
@pytest.mark.parametrize("shape", [(1, 1, 1), (4, 4, 4), (4, 2, 3), (8, 8, 4)])
def test_mm_is_the_matrix_product(dtype: type, shape: tuple[int, int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    n, k, m = shape
    a = rng.standard_normal((n, k)).astype(dtype)
    b = rng.standard_normal((k, m)).astype(dtype)
    if dtype is np.complex128:
        a = a + 1j * rng.standard_normal((n, k))
        b = b + 1j * rng.standard_normal((k, m))
    np.testing.assert_allclose(_mm(a, b), a @ b, rtol=1e-13, atol=1e-13)
    # a transposed (F-order) operand, as the kernels pass
    np.testing.assert_allclose(_mm(np.ascontiguousarray(b.T), a.T.copy()), b.T @ a.T, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("dtype", [np.float64, np.complex128])
@pytest.mark.parametrize("n,m", [(1, 1), (4, 4), (4, 1), (8, 3)])
def test_solve_matches_numpy_and_pivots(dtype: type, n: int, m: int) -> None:
    rng = np.random.default_rng(10 * n + m)
    a = rng.standard_normal((n, n)).astype(dtype)
    b = rng.standard_normal((n, m)).astype(dtype)
    if dtype is np.complex128:
        a = a + 1j * rng.standard_normal((n, n))
    if n > 1:
        a[0, 0] = 0.0  # needs a row exchange: without pivoting the first step divides by 0
    regular, x = _solve(a, b)
    assert regular
    np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a @ x, b, rtol=1e-10, atol=1e-12)


def test_solve_reports_a_singular_matrix() -> None:
    a = np.array([[1.0, 2.0], [2.0, 4.0]])
    regular, _ = _solve(a, np.eye(2))
    assert not regular
    assert not _solve(np.zeros((3, 3)), np.ones((3, 1)))[0]


@numba.njit(cache=False)
def _compiled_eig(m: np.ndarray, wr: np.ndarray, wi: np.ndarray, vr: np.ndarray) -> int:
    return _eig(m, wr, wi, vr)


EIGS = {"compiled": _compiled_eig, "python": _eig}
"""``_eig`` as the kernels call it (the overload's direct dgeev call) and as a kernel's
``py_func`` or ``NUMBA_DISABLE_JIT=1`` calls it (scipy's dgeev)."""


@pytest.mark.parametrize("path", list(EIGS))
@pytest.mark.parametrize("n", [1, 2, 4, 8])
def test_eig_is_lapacks_real_eigendecomposition(n: int, path: str) -> None:
    # random real matrices have complex pairs: the rows of vr are packed as LAPACK packs them
    # (Re v, Im v for a pair), and M v = λ v holds for the unpacked complex vectors
    rng = np.random.default_rng(n)
    for _ in range(5):
        m = rng.standard_normal((n, n)) * 3.0
        given = m.copy()
        wr, wi, vr = np.empty(n), np.empty(n), np.empty((n, n))
        assert EIGS[path](given, wr, wi, vr) == 0
        np.testing.assert_array_equal(given, m)  # the input is left alone
        w = wr + 1j * wi
        ref = np.linalg.eigvals(m)
        np.testing.assert_allclose(np.sort_complex(w), np.sort_complex(ref), rtol=1e-10, atol=1e-12)
        j = 0
        while j < n:
            if wi[j] == 0.0:
                v = vr[j].astype(complex)
                step = 1
            else:
                assert wi[j] > 0.0 and wi[j + 1] == -wi[j] and wr[j + 1] == wr[j]
                v = vr[j] + 1j * vr[j + 1]
                step = 2
            np.testing.assert_allclose(m @ v, w[j] * v, rtol=1e-9, atol=1e-10 * np.abs(m).max())
            j += step


def test_eig_paths_give_the_same_bits() -> None:
    # the compiled call and the Python one run the same LAPACK routine with the same (optimal)
    # workspace: with scipy's default workspace the eigenvectors differed in the last bits
    rng = np.random.default_rng(11)
    for n in (2, 4, 8):
        m = rng.standard_normal((n, n))
        outs = []
        for f in EIGS.values():
            wr, wi, vr = np.empty(n), np.empty(n), np.empty((n, n))
            assert f(m, wr, wi, vr) == 0
            outs.append((wr, wi, vr))
        for x, y in zip(*outs):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("path", list(EIGS))
def test_eig_refuses_a_non_finite_matrix(path: str) -> None:
    m = np.eye(3)
    m[1, 2] = np.nan
    assert EIGS[path](m.copy(), np.empty(3), np.empty(3), np.empty((3, 3))) == 6
    m[1, 2] = np.inf
    assert EIGS[path](m.copy(), np.empty(3), np.empty(3), np.empty((3, 3))) == 6


_DESIGNS = """
import json, sys, numpy as np
from agents.fixed_lqr import Q_PAPER, R_PAPER
from agents.lqr import _lqr_kernel
from agents.observer import N_OD, ObserverConfig, _kalman_kernel
from agents.self_tuning import SelfTuningLQR
from rip_env.linear import linear_matrices
from rip_env.params import TABLE1_SIGMA
rng = np.random.default_rng(0)
v1, v2 = ObserverConfig().measurement_variances()
out = []
for _ in range(10):
    a, b = linear_matrices(np.asarray(TABLE1_SIGMA) * rng.uniform(0.6, 1.4, 6), 0.435, 9.81)
    f, x, p = np.zeros((1, 4)), np.zeros((4, 4)), np.zeros(4, dtype=complex)
    status, rel, cond = _lqr_kernel(a, b, Q_PAPER, R_PAPER, f, x, p)
    od, po, pp = np.zeros(N_OD), np.zeros((4, 4)), np.zeros(4, dtype=complex)
    status2, rel2 = _kalman_kernel(a, b, 1e-3, 0.3, 0.5, v1, v2, od, po, pp)
    out.append([status, rel, cond, status2, rel2, *f.ravel(), *x.ravel(), *od, *po.ravel(),
                *p.real, *p.imag, *pp.real, *pp.imag])
out.append(SelfTuningLQR().gain.tolist())
print(json.dumps([[float(v).hex() for v in row] for row in out]))
"""


def test_design_kernels_give_the_same_bits_with_the_jit_off(tmp_path: Path) -> None:
    # the gain and observer designs (and an agent built on them) are the same, bit for bit,
    # compiled and run as Python (NUMBA_DISABLE_JIT=1)
    figures = []
    for disable in ("0", "1"):
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(ROOT),
               "NUMBA_DISABLE_JIT": disable}
        out = subprocess.run([sys.executable, "-c", _DESIGNS], cwd=ROOT, env=env, capture_output=True,
                             text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-3000:]
        figures.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert figures[0] == figures[1]
    assert all(row[0] == row[3] == (0.0).hex() for row in figures[0][:-1])  # every design succeeded


def test_eye() -> None:
    np.testing.assert_array_equal(_eye(5), np.eye(5))


_COLD = """
import json, numpy as np
from rip_env.jitcache import compile_log
from agents.self_tuning import SelfTuningLQR
from agents.lqr import _lqr_kernel
from agents.observer import _kalman_kernel
names = compile_log()
agent = SelfTuningLQR()
built = list(names)
names.clear()
done, why = agent.try_redesign(agent.sigma_nominal * np.array([1.0, 1.1, 1.1, 1.0, 1.0, 1.0]))
print(json.dumps({"built": built, "redesign": list(names), "done": done, "why": why,
                  "lqr_loaded": len(_lqr_kernel.overloads), "kalman_loaded": len(_kalman_kernel.overloads)}))
"""


def test_a_cold_agent_compiles_its_redesign_kernels_up_front_and_no_numba_linalg_solve(tmp_path: Path) -> None:
    # no compile helper: the design kernels must compile in this process for "built" to see them
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(ROOT), "RIP_ENV_COMPILE_HELPER": "0"}
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _COLD], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    fig = json.loads(out.stdout.strip().splitlines()[-1])
    assert fig["done"], fig["why"]
    # the gain and observer redesigns run on kernels the constructor compiled: a first
    # redesign inside a running 1 kHz loop must not stop it for seconds of compilation
    assert fig["lqr_loaded"] >= 1 and fig["kalman_loaded"] >= 1
    assert fig["redesign"] == [], fig["redesign"]
    # numba's np.linalg.solve, BLAS-backed @ and array expressions (with their shape-error
    # message formatting) took most of the cold start; the design kernels use agents.lqr's loops,
    # and LAPACK's dgeev directly instead of numba's complex eig / eigvals / cond (SVD)
    heavy = [n for n in fig["built"] if n.startswith((
        "solve_impl", "dot_2", "ol_raise_with_shape_context", "eig_impl", "eigvals_impl", "cond_impl",
        "_compute_singular_values_impl"))]
    assert heavy == [], heavy
    assert "_lqr_kernel" in fig["built"] and "_design_kernels.<locals>._kalman_kernel" in fig["built"]
