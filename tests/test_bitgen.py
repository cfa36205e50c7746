"""Draws made inside compiled kernels (``rip_env.bitgen``) continue the Generator's own stream."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from rip_env.bitgen import _next_double_python, generator_pointers, next_double


@numba.njit
def _fill(fn: int, state: int, out: np.ndarray) -> None:
    for i in range(out.shape[0]):
        out[i] = next_double(fn, state)


BIT_GENERATORS = (np.random.PCG64, np.random.PCG64DXSM, np.random.Philox, np.random.SFC64, np.random.MT19937)


@pytest.mark.parametrize("bit_generator", BIT_GENERATORS)
def test_kernel_draws_equal_generator_random_and_interleave(bit_generator: type) -> None:
    rng = np.random.Generator(bit_generator(7))
    ref = np.random.Generator(bit_generator(7))
    fn, state = generator_pointers(rng)
    out = np.empty(300)
    _fill(fn, state, out)
    np.testing.assert_array_equal(out, ref.random(300))
    # numpy, then the kernel, then numpy again: one stream.
    np.testing.assert_array_equal(rng.random(5), ref.random(5))
    _fill(fn, state, out[:7])
    np.testing.assert_array_equal(out[:7], ref.random(7))
    # uniform(low, high) is low + (high - low)·u, as the batch reset computes it.
    u = np.empty(4)
    _fill(fn, state, u)
    np.testing.assert_array_equal(-0.05 + (0.05 - -0.05) * u, ref.uniform(-0.05, 0.05, 4))
    np.testing.assert_array_equal(rng.random(3), ref.random(3))


def test_python_fallback_draws_the_same_stream() -> None:
    # The NUMBA_DISABLE_JIT path (ctypes), called with numpy integers as the kernels pass them.
    rng = np.random.default_rng(3)
    ref = np.random.default_rng(3)
    ptr = np.array(generator_pointers(rng), dtype=np.int64)
    draws = [_next_double_python(ptr[0], ptr[1]) for _ in range(20)]
    np.testing.assert_array_equal(draws, ref.random(20))


def test_pointers_differ_between_generators_and_follow_the_state() -> None:
    a, b = np.random.default_rng(0), np.random.default_rng(0)
    (fa, sa), (fb, sb) = generator_pointers(a), generator_pointers(b)
    assert fa == fb and sa != sb
    out = np.empty(10)
    _fill(fa, sa, out)
    assert b.random() == out[0]  # b's own stream was not advanced by drawing from a
