"""Draws made inside compiled kernels (``rip_env.bitgen``) continue the Generator's own stream."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from rip_env.bitgen import (
    generator_pointers,
    next_double,
    pcg64_draw,
    pcg64_load,
    pcg64_step,
    pcg64_store,
)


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
    draws = [next_double(ptr[0], ptr[1]) for _ in range(20)]
    np.testing.assert_array_equal(draws, ref.random(20))


def test_pointers_differ_between_generators_and_follow_the_state() -> None:
    a, b = np.random.default_rng(0), np.random.default_rng(0)
    (fa, sa), (fb, sb) = generator_pointers(a), generator_pointers(b)
    assert fa == fb and sa != sb
    out = np.empty(10)
    _fill(fa, sa, out)
    assert b.random() == out[0]  # b's own stream was not advanced by drawing from a


def test_simulated_backend_draws_one_uniform_per_measurement() -> None:
    # The single env's noise stream, checked from outside: every measurement (the reset's and
    # each step's) is the sensor model of the true state with Φ⁻¹ of the generator's next
    # uniform, and numpy draws afterwards continue the same stream.
    from rip_env.backends.sim import SimBackend
    from rip_env.params import PlantParams, SensorParams
    from rip_env.sensors import measure, normal_quantile, sensor_coefficients

    sensors = SensorParams(current_noise_std=0.05)
    b = SimBackend(PlantParams(), sensors, 1e-3, 5e-4)
    sc = sensor_coefficients(sensors)
    rng, twin = np.random.default_rng(5), np.random.default_rng(5)
    want = np.empty(4)

    def expect() -> np.ndarray:
        t = b.truth()
        measure(sc, t.state, t.current, t.extension, normal_quantile(twin.random()), want)
        return want

    m = b.reset(rng, np.array([0.0, 0.0, 0.02, 0.0]), 0.1)
    np.testing.assert_array_equal([m.theta1, m.theta2, m.current, m.extension], expect())
    for k in range(300):
        m = b.step(0.5 * np.sin(0.05 * k), 0.1 + 1e-3 * k)
        np.testing.assert_array_equal([m.theta1, m.theta2, m.current, m.extension], expect())
    assert rng.random() == twin.random()


def test_a_copied_single_env_draws_from_its_own_generator() -> None:
    import copy

    import gymnasium as gym

    import rip_env  # noqa: F401

    env = gym.make("RotaryPendulumExtensible-v0")
    env.reset(seed=2)
    for _ in range(20):
        env.step(np.zeros(1, dtype=np.float32))
    twin = copy.deepcopy(env)
    first = [env.step(np.full(1, 0.1, dtype=np.float32))[0] for _ in range(200)]
    del env
    second = [twin.step(np.full(1, 0.1, dtype=np.float32))[0] for _ in range(200)]
    np.testing.assert_array_equal(first, second)


# ------------------------------------------------------------------ PCG64 states in an array
@numba.njit
def _fill_pcg(st: np.ndarray, k: int, out: np.ndarray) -> None:
    for i in range(out.shape[0]):
        out[i] = pcg64_draw(st, k)


@pytest.mark.parametrize("seed", [0, 1, 7, 2**63 + 12345, 123456789012345678901234567890])
def test_pcg64_columns_draw_numpys_stream_compiled_and_in_python(seed: int) -> None:
    # The vector env's draws (rip_env.bitgen.pcg64_step) against numpy's PCG64 itself, the
    # compiled uint64 code and the Python-integer code alike, with numpy drawing in between.
    rng, ref = np.random.default_rng(seed), np.random.default_rng(seed)
    st = np.zeros((4, 3), dtype=np.uint64)
    pcg64_load(rng, st, 1)
    out = np.empty(2000)
    _fill_pcg(st, 1, out)
    np.testing.assert_array_equal(out, ref.random(2000))
    np.testing.assert_array_equal([pcg64_draw.py_func(st, 1) for _ in range(100)], ref.random(100))
    assert not st[:, [0, 2]].any()  # the other columns are untouched
    pcg64_store(st, 1, rng)
    np.testing.assert_array_equal(rng.uniform(-0.05, 0.05, 4), ref.uniform(-0.05, 0.05, 4))


def test_pcg64_step_covers_the_carry_and_every_rotation() -> None:
    # States chosen so that the low word's addition carries and the rotation takes all 64
    # values: the compiled step equals the Python-integer reference on each.
    gen = np.random.default_rng(5)
    words = gen.integers(0, 2**64, size=(4, 4000), dtype=np.uint64)
    words[0, :64] = np.uint64(2**64 - 1)  # state low word all ones: lo·m + inc carries
    words[1, :64] = np.arange(64, dtype=np.uint64) << np.uint64(58)

    @numba.njit
    def steps(w: np.ndarray, out: np.ndarray) -> None:
        for k in range(w.shape[1]):
            lo, hi, u = pcg64_step(w[0, k], w[1, k], w[2, k], w[3, k])
            out[0, k], out[1, k], out[2, k] = np.float64(lo), np.float64(hi), u

    got = np.empty((3, words.shape[1]))
    steps(words, got)
    want = np.array([[float(v) for v in pcg64_step(*words[:, k])] for k in range(words.shape[1])]).T
    np.testing.assert_array_equal(got, want)
    rotations = {int(pcg64_step(*words[:, k])[1]) >> 58 for k in range(words.shape[1])}
    assert len(rotations) == 64


def test_pcg64_store_keeps_the_buffered_half_and_load_refuses_other_generators() -> None:
    rng, ref = np.random.default_rng(9), np.random.default_rng(9)
    rng.integers(0, 2**32, dtype=np.uint32)  # leaves a buffered 32-bit half in the state
    ref.integers(0, 2**32, dtype=np.uint32)
    st = np.zeros((4, 1), dtype=np.uint64)
    pcg64_load(rng, st, 0)
    _fill_pcg(st, 0, np.empty(10))
    ref.random(10)
    pcg64_store(st, 0, rng)
    assert rng.bit_generator.state == ref.bit_generator.state
    assert rng.integers(0, 2**32, dtype=np.uint32) == ref.integers(0, 2**32, dtype=np.uint32)
    with pytest.raises(TypeError, match="expected a Generator on numpy's PCG64.*found MT19937"):
        pcg64_load(np.random.Generator(np.random.MT19937(0)), st, 0)
