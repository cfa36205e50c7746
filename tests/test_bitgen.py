"""Draws made inside compiled kernels (``rip_env.bitgen``) continue the Generator's own stream."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from rip_env.bitgen import generator_pointers, next_double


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
