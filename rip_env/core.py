"""Fused simulation kernels: one control period of the plant, for one env and for N envs.

Nothing here is new physics or new task logic. ``sim_step`` chains the plant kernel
(``rip_env.dynamics.advance``) and the sensor kernel (``rip_env.sensors.measure``) that the
simulated backend runs each control period; ``batch_step`` runs, for every env of a vector
env, the extension profile (``rip_env.extension.profile_value``), ``sim_step`` and the task
kernel (``rip_env.task.evaluate``), the same calls the single env makes through its backend.
Fusing them into one compiled call per step is what makes the simulator fast: the Python
overhead of a call is paid once per step instead of once per kernel.

All kernels are numba ``njit(cache=True)``; ``batch_step_parallel`` is the same loop as
``batch_step`` compiled with ``parallel=True`` (``prange`` over envs, each env independent, so
the results do not depend on the thread count; ``NUMBA_NUM_THREADS`` sets it). With
``NUMBA_DISABLE_JIT=1`` everything runs as Python with the same results, only slower;
``kernel.py_func`` is the uncompiled reference path that tests compare against.

Batch array layout (N envs; all float64 unless noted):

==================  ==========  ================================================================
array               shape       content
==================  ==========  ================================================================
``c``               (N, 16)     plant coefficients (``rip_env.params.kernel_coefficients``)
``sc``              (N, 6)      sensor coefficients (``rip_env.sensors.sensor_coefficients``)
``x``               (N, 4)      true state [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s]
``ext``             (N, 3)      true extension [d m, ḋ m/s, d̈ m/s²]
``current``         (N,)        true motor current [A]
``steps``           (N,) int64  control periods since reset
``noise``           (N, B)      standard-normal draws of each env's generator, used in order
``noise_index``     (N,) int64  next unused column of ``noise``
``out``, ``held``   (N, 4)      newest and previous sensor sample [θ1, θ2, i, d]
``delay``           (N,) bool   report ``held`` (one sample late) instead of ``out``
``times``,          (N, L)      extension profile breakpoints [s] and values [m], first
``values``                      ``n_points[k]`` columns used
``n_points``        (N,) int64  breakpoints of each profile
``wave``            (N, 3)      profile sinusoid [amplitude m, period s, phase rad]
``cfg``             (N, 8)      task configuration (``rip_env.task.task_config``)
``last``            (N, 4)      the last reported measurement [θ1, θ2, i, d]
==================  ==========  ================================================================
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env.dynamics import advance
from rip_env.extension import profile_value
from rip_env.params import K_IMAX, K_S1, K_S4, K_S5, K_S6, K_S20, K_S21, K_S22, K_S30, K_S31
from rip_env.sensors import measure
from rip_env.task import evaluate

_jit = numba.njit(cache=True, nogil=True)


@_jit
def sim_step(
    c: NDArray[np.float64],
    sc: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: float,
    i_cmd: float,
    d_target: float,
    h: float,
    n_sub: int,
    noise: NDArray[np.float64],
    noise_index: int,
    out: NDArray[np.float64],
    held: NDArray[np.float64],
    delay: bool,
) -> tuple[float, float, float, float, float]:
    """One control period of one simulated plant and its sensors.

    Advances x = [θ1, θ̇1, θ2, θ̇2] and ext = [d, ḋ, d̈] in place by ``n_sub`` RK4 steps of
    h [s] with the command i_cmd [A] held (``rip_env.dynamics.advance``), then samples the
    sensors with the draw ``noise[noise_index]`` into ``out`` = [θ1, θ2, i, d]; with ``delay``
    the previous sample is kept in ``held`` and reported instead.

    Returns
    -------
    (true current A, reported θ1 rad, θ2 rad, i A, d m)
    """
    current = advance(c, x, ext, current, i_cmd, d_target, h, n_sub)
    if delay:
        held[:] = out
    measure(sc, x, current, ext[0], noise[noise_index], out)
    o = held if delay else out
    return current, o[0], o[1], o[2], o[3]


@_jit
def sigma_at(c: NDArray[np.float64], d: float, out: NDArray[np.float64]) -> None:
    """Write σ at extension d [m] into ``out`` (length 6), from the plant coefficients ``c``.

    These are the σ2(d) and σ3(d) polynomials the dynamics kernels evaluate; they equal
    ``rip_env.params.sigma(params, d)`` to rounding (a few ulp).
    """
    out[0] = c[K_S1]
    out[1] = c[K_S20] + (c[K_S21] + c[K_S22] * d) * d
    out[2] = c[K_S30] + c[K_S31] * d
    out[3] = c[K_S4]
    out[4] = c[K_S5]
    out[5] = c[K_S6]


@_jit
def first_nonfinite(a: NDArray[np.floating]) -> int:
    """Index of the first NaN or infinite entry of a 2-D array in C order, or -1."""
    flat = a.reshape(-1)
    for j in range(flat.shape[0]):
        if not np.isfinite(flat[j]):
            return j
    return -1


@_jit
def env_step(
    k: int,
    actions: NDArray[np.floating],
    c: NDArray[np.float64],
    sc: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: NDArray[np.float64],
    steps: NDArray[np.int64],
    noise: NDArray[np.float64],
    noise_index: NDArray[np.int64],
    out: NDArray[np.float64],
    held: NDArray[np.float64],
    delay: NDArray[np.bool_],
    times: NDArray[np.float64],
    values: NDArray[np.float64],
    n_points: NDArray[np.int64],
    wave: NDArray[np.float64],
    h: float,
    n_sub: int,
    control_dt: float,
    max_steps: int,
    cfg: NDArray[np.float64],
    last: NDArray[np.float64],
    obs: NDArray[np.float32],
    rew: NDArray[np.float64],
    term: NDArray[np.bool_],
    trunc: NDArray[np.bool_],
    info: NDArray[np.float64],
) -> None:
    """One control period of env ``k`` of a batch (array layout in the module docstring).

    The same sequence as ``RotaryPendulumExtensibleEnv.step`` with the simulated backend:
    saturate the command, evaluate the extension target at the previous sample time, run
    ``sim_step``, then ``rip_env.task.evaluate`` against the last reported measurement.
    Writes obs[k], rew[k], term[k], trunc[k] (``steps >= max_steps``; never when
    ``max_steps <= 0``) and info[k] = [time s, target m, σ (6), d m, ḋ m/s, x (4), i A].
    """
    imax = c[k, K_IMAX]
    u = min(max(np.float64(actions[k, 0]), -imax), imax)
    n = n_points[k]
    target = profile_value(
        times[k, :n], values[k, :n], wave[k, 0], wave[k, 1], wave[k, 2], steps[k] * control_dt
    )
    cur, m0, m1, m2, m3 = sim_step(
        c[k], sc[k], x[k], ext[k], current[k], u, target, h, n_sub,
        noise[k], noise_index[k], out[k], held[k], delay[k],
    )
    current[k] = cur
    noise_index[k] += 1
    steps[k] += 1
    r, done = evaluate(cfg[k], last[k, 0], last[k, 1], m0, m1, m2, m3, u, obs[k])
    last[k, 0] = m0
    last[k, 1] = m1
    last[k, 2] = m2
    last[k, 3] = m3
    rew[k] = r
    term[k] = done
    trunc[k] = max_steps > 0 and steps[k] >= max_steps
    row = info[k]
    row[0] = steps[k] * control_dt
    row[1] = target
    sigma_at(c[k], ext[k, 0], row[2:8])
    row[8] = ext[k, 0]
    row[9] = ext[k, 1]
    row[10:14] = x[k]
    row[14] = cur


N_INFO = 15
"""Columns of the ``info`` array of ``env_step``."""


@_jit
def batch_step(
    active: NDArray[np.bool_],
    actions: NDArray[np.floating],
    c: NDArray[np.float64],
    sc: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: NDArray[np.float64],
    steps: NDArray[np.int64],
    noise: NDArray[np.float64],
    noise_index: NDArray[np.int64],
    out: NDArray[np.float64],
    held: NDArray[np.float64],
    delay: NDArray[np.bool_],
    times: NDArray[np.float64],
    values: NDArray[np.float64],
    n_points: NDArray[np.int64],
    wave: NDArray[np.float64],
    h: float,
    n_sub: int,
    control_dt: float,
    max_steps: int,
    cfg: NDArray[np.float64],
    last: NDArray[np.float64],
    obs: NDArray[np.float32],
    rew: NDArray[np.float64],
    term: NDArray[np.bool_],
    trunc: NDArray[np.bool_],
    info: NDArray[np.float64],
) -> tuple[int, int]:
    """``env_step`` for every env k with ``active[k]``, one env after the other.

    Returns (envs done, envs whose noise block is used up). Inactive envs (being reset this
    step) are left untouched.
    """
    n_done = 0
    n_refill = 0
    for k in range(x.shape[0]):
        if active[k]:
            env_step(
                k, actions, c, sc, x, ext, current, steps, noise, noise_index, out, held,
                delay, times, values, n_points, wave, h, n_sub, control_dt, max_steps, cfg,
                last, obs, rew, term, trunc, info,
            )
            if term[k] or trunc[k]:
                n_done += 1
            if noise_index[k] == noise.shape[1]:
                n_refill += 1
    return n_done, n_refill


@numba.njit(cache=True, nogil=True, parallel=True)
def batch_step_parallel(
    active: NDArray[np.bool_],
    actions: NDArray[np.floating],
    c: NDArray[np.float64],
    sc: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: NDArray[np.float64],
    steps: NDArray[np.int64],
    noise: NDArray[np.float64],
    noise_index: NDArray[np.int64],
    out: NDArray[np.float64],
    held: NDArray[np.float64],
    delay: NDArray[np.bool_],
    times: NDArray[np.float64],
    values: NDArray[np.float64],
    n_points: NDArray[np.int64],
    wave: NDArray[np.float64],
    h: float,
    n_sub: int,
    control_dt: float,
    max_steps: int,
    cfg: NDArray[np.float64],
    last: NDArray[np.float64],
    obs: NDArray[np.float32],
    rew: NDArray[np.float64],
    term: NDArray[np.bool_],
    trunc: NDArray[np.bool_],
    info: NDArray[np.float64],
) -> tuple[int, int]:
    """``batch_step`` with the env loop spread over numba's threads (``prange``).

    A separate function rather than a second compilation of ``batch_step``: numba's cache
    keys entries by function and signature, not by the ``parallel`` flag.
    """
    n_done = 0
    n_refill = 0
    for k in numba.prange(x.shape[0]):
        if active[k]:
            env_step(
                k, actions, c, sc, x, ext, current, steps, noise, noise_index, out, held,
                delay, times, values, n_points, wave, h, n_sub, control_dt, max_steps, cfg,
                last, obs, rew, term, trunc, info,
            )
            if term[k] or trunc[k]:
                n_done += 1
            if noise_index[k] == noise.shape[1]:
                n_refill += 1
    return n_done, n_refill
