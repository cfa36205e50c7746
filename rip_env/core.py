"""Fused simulation kernels: one control period of the plant, for one env and for N envs.

Nothing here is new physics or new task logic. ``sim_step`` chains the plant kernel
(``rip_env.dynamics.advance``) and ``sense`` (the sensor kernel ``rip_env.sensors.measure``
plus the one-sample delay), which the simulated backend runs each control period;
``batch_step`` runs, for every env of a vector env, the extension profile
(``rip_env.extension.profile_value``), the plant (``rip_env.dynamics.advance_rows``, the
stages of ``advance`` run across a block of envs), the sensor kernel with the delay of
``sense``, and the task kernel (``rip_env.task.task_step``): the same operations, in the same
order per env, that the single env makes through its backend, hence bit-identical results.
``batch_reset`` writes the default episodes of the envs that autoreset (``reset_rows``).
Fusing them into one compiled call per step is what makes the simulator fast: the Python
overhead of a call is paid once per step, not once per kernel.

The entry points (``sim_step``, ``batch_step``, ``batch_step_parallel``, ``batch_reset``,
``first_nonfinite``) are numba ``njit(cache=True)`` kernels whose cache entries are keyed by the sources of the
modules they compile in (``rip_env.jitcache``); the small kernels are inlined into them.
``batch_step_parallel`` is the same loop as ``batch_step`` compiled with ``parallel=True`` (``prange`` over blocks of ``BLOCK`` envs; the envs are independent, so
the results do not depend on the thread count, which ``NUMBA_NUM_THREADS`` sets). With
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

from typing import Any

from rip_env import dynamics, extension, params, sensors, task
from rip_env.dynamics import advance, advance_rows
from rip_env.extension import profile_value
from rip_env.jitcache import source_stamp
from rip_env.params import K_IMAX, K_S1, K_S4, K_S5, K_S6, K_S20, K_S21, K_S22, K_S30, K_S31
from rip_env.sensors import measure
from rip_env.task import observation, task_step

# The small kernels of the batch loop are inlined into it at numba's IR level: a call that
# passes array views costs more than these kernels' work (refcounts, exploded structures).
# They are not cached on their own: their code is cached within the entry points.
_jit_inline = numba.njit(nogil=True, inline="always")

BLOCK = 64
"""Envs per block of the batch kernels: small enough for the block's scratch to stay in L1."""


@_jit_inline
def sense(
    sc: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: float,
    noise: NDArray[np.float64],
    noise_index: int,
    out: NDArray[np.float64],
    held: NDArray[np.float64],
    delay: bool,
) -> tuple[float, float, float, float]:
    """Sample the sensors of one plant and return what reaches the host.

    Measures the true state x = [θ1, θ̇1, θ2, θ̇2], current [A] and extension ext[0] [m]
    with the standard-normal draw ``noise[noise_index]`` into ``out`` = [θ1, θ2, i, d]
    (``rip_env.sensors.measure``); with ``delay`` the previous sample is moved to ``held``
    first and reported instead. Returns the reported (θ1 rad, θ2 rad, i A, d m).
    """
    # Element-wise copies, not held[:] = out: this runs once per env and step, and numba's
    # slice assignment costs several times the measurement itself.
    if delay:
        h0, h1, h2, h3 = out[0], out[1], out[2], out[3]
        held[0], held[1], held[2], held[3] = h0, h1, h2, h3
        measure(sc, x, current, ext[0], noise[noise_index], out)
        return h0, h1, h2, h3
    measure(sc, x, current, ext[0], noise[noise_index], out)
    return out[0], out[1], out[2], out[3]


@_jit_inline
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


@numba.njit(cache=True, nogil=True)
def first_nonfinite(a: NDArray[np.floating]) -> int:
    """Index of the first NaN or infinite entry of a 2-D array in C order, or -1."""
    flat = a.reshape(-1)
    for j in range(flat.shape[0]):
        if not np.isfinite(flat[j]):
            return j
    return -1


N_INFO = 15
"""Columns of the batch ``info`` array: [time s, target m, σ (6), d m, ḋ m/s, x (4), i A]."""


@_jit_inline
def step_block(
    lo: int,
    hi: int,
    active: NDArray[np.bool_],
    actions: NDArray[np.float64],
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
    """One control period of the active envs lo <= k < hi (array layout: module docstring).

    Per env, the sequence of ``RotaryPendulumExtensibleEnv.step`` with the simulated backend:
    saturate the command, evaluate the extension target at the previous sample time, advance
    the plant, ``sense``, then ``rip_env.task.evaluate`` against the last reported
    measurement. It runs as passes over the block (targets, plants stage by stage, sensors and
    task) rather than env by env: each pass's envs are independent, so the CPU overlaps them instead
    of waiting on one env's long chain of dependent operations at a time; the order of the
    operations of each env, hence every result, is the same.

    Writes obs[k], rew[k], term[k], trunc[k] (``steps >= max_steps``; never when
    ``max_steps <= 0``) and info[k] (``N_INFO`` columns). Returns (envs done, envs whose
    noise block is used up).
    """
    # The plants advance stage by stage across the block (rip_env.dynamics.advance_rows).
    # Each env's rows are copied element by element into small per-block scratch arrays that
    # the kernels (measure, task_step, sigma_at) work on, instead of passing them row
    # views (x[k], ...): every view is an array structure with a reference count, and at ~10
    # views per env that bookkeeping cost more than the sensor and task arithmetic (the batch
    # step took 347 us at 1024 envs with views, 239 us without). Same kernels, same order.
    u = np.empty(hi - lo)
    tg = np.empty(hi - lo)
    cf = np.empty(cfg.shape[1])
    ob = np.empty(obs.shape[1], dtype=np.float32)
    cc = np.empty(c.shape[1])
    xx = np.empty(4)
    ss = np.empty(sc.shape[1])
    oo = np.empty(4)
    sg = np.empty(6)
    for k in range(lo, hi):
        if active[k]:
            imax = c[k, K_IMAX]
            u[k - lo] = min(max(actions[k, 0], -imax), imax)
            n = n_points[k]
            if n == 1 and wave[k, 0] == 0.0:
                # A constant profile: profile_value returns values[0] for every t >= 0.
                info[k, 1] = values[k, 0]
            else:
                info[k, 1] = profile_value(
                    times[k, :n], values[k, :n], wave[k, 0], wave[k, 1], wave[k, 2],
                    steps[k] * control_dt,
                )
    for k in range(lo, hi):
        if active[k]:
            tg[k - lo] = info[k, 1]
    advance_rows(c, x, ext, current, u, tg, h, n_sub, lo, hi, active)
    n_done = 0
    n_refill = 0
    for k in range(lo, hi):
        if active[k]:
            # rip_env.core.sense on row k: with the delay the previous sample is reported.
            h0, h1, h2, h3 = out[k, 0], out[k, 1], out[k, 2], out[k, 3]
            for j in range(ss.shape[0]):
                ss[j] = sc[k, j]
            for j in range(4):
                xx[j] = x[k, j]
            measure(ss, xx, current[k], ext[k, 0], noise[k, noise_index[k]], oo)
            for j in range(4):
                out[k, j] = oo[j]
            if delay[k]:
                held[k, 0], held[k, 1], held[k, 2], held[k, 3] = h0, h1, h2, h3
                m0, m1, m2, m3 = h0, h1, h2, h3
            else:
                m0, m1, m2, m3 = out[k, 0], out[k, 1], out[k, 2], out[k, 3]
            noise_index[k] += 1
            steps[k] += 1
            for j in range(cf.shape[0]):
                cf[j] = cfg[k, j]
            r, done = task_step(cf, last[k, 0], last[k, 1], m0, m1, m2, m3, u[k - lo], ob)
            for j in range(ob.shape[0]):
                obs[k, j] = ob[j]
            last[k, 0] = m0
            last[k, 1] = m1
            last[k, 2] = m2
            last[k, 3] = m3
            rew[k] = r
            term[k] = done
            trunc[k] = max_steps > 0 and steps[k] >= max_steps
            info[k, 0] = steps[k] * control_dt
            for j in range(cc.shape[0]):
                cc[j] = c[k, j]
            d = ext[k, 0]
            sigma_at(cc, d, sg)
            for j in range(6):
                info[k, 2 + j] = sg[j]
            info[k, 8] = d
            info[k, 9] = ext[k, 1]
            for j in range(4):
                info[k, 10 + j] = x[k, j]
            info[k, 14] = current[k]
            if done or trunc[k]:
                n_done += 1
            if noise_index[k] == noise.shape[1]:
                n_refill += 1
    return n_done, n_refill


@numba.njit(nogil=True)
def reset_rows(
    ks: NDArray[np.int64],
    draws: NDArray[np.float64],
    x_low: float,
    x_width: float,
    x_fixed: NDArray[np.float64],
    c0: NDArray[np.float64],
    sc0: NDArray[np.float64],
    delay0: NDArray[np.bool_],
    cfg0: NDArray[np.float64],
    times0: NDArray[np.float64],
    values0: NDArray[np.float64],
    n_points0: NDArray[np.int64],
    wave0: NDArray[np.float64],
    target0: NDArray[np.float64],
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
    cfg: NDArray[np.float64],
    last: NDArray[np.float64],
    obs: NDArray[np.float32],
    info: NDArray[np.float64],
) -> None:
    """Reset envs ``ks`` to their default episode (no reset options), as the single env does.

    For the j-th env k = ks[j]: the default plant, sensor, task and profile rows (``*0``, one
    row per env, layout of the module docstring) replace the episode's; the initial state is
    x_low + x_width·draws[j] (the single env's ``uniform(-init_noise, init_noise, 4)``, whose
    value is low + (high - low)·u for the standard uniforms u its generator draws) or, with
    ``x_width < 0``, ``x_fixed`` (the hanging task); the extension starts at rest at
    target0[k]; the current and the step count are 0; ``noise[k]`` must already hold the
    reset's fresh block of standard normals. Then the first measurement (noise[k, 0], no
    delay yet: the single backend's reset) gives last[k], held[k], obs[k] (rates 0) and
    info[k] (``N_INFO`` columns, as ``step_block`` writes them).
    """
    cc = np.empty(c.shape[1])
    xx = np.empty(4)
    ss = np.empty(sc.shape[1])
    oo = np.empty(4)
    cf = np.empty(cfg.shape[1])
    ob = np.empty(obs.shape[1], dtype=np.float32)
    sg = np.empty(6)
    for j in range(ks.shape[0]):
        k = ks[j]
        for i in range(cc.shape[0]):
            cc[i] = c0[k, i]
            c[k, i] = cc[i]
        for i in range(ss.shape[0]):
            ss[i] = sc0[k, i]
            sc[k, i] = ss[i]
        for i in range(cf.shape[0]):
            cf[i] = cfg0[k, i]
            cfg[k, i] = cf[i]
        delay[k] = delay0[k]
        m = n_points0[k]
        for i in range(m):
            times[k, i] = times0[k, i]
            values[k, i] = values0[k, i]
        n_points[k] = m
        for i in range(3):
            wave[k, i] = wave0[k, i]
        for i in range(4):
            xx[i] = x_low + x_width * draws[j, i] if x_width >= 0.0 else x_fixed[i]
            x[k, i] = xx[i]
        d = target0[k]
        ext[k, 0], ext[k, 1], ext[k, 2] = d, 0.0, 0.0
        current[k] = 0.0
        steps[k] = 0
        measure(ss, xx, 0.0, d, noise[k, 0], oo)
        noise_index[k] = 1
        for i in range(4):
            out[k, i] = oo[i]
            held[k, i] = oo[i]
            last[k, i] = oo[i]
        observation(cf, oo[0], 0.0, oo[1], 0.0, oo[2], oo[3], ob)
        for i in range(ob.shape[0]):
            obs[k, i] = ob[i]
        info[k, 0] = 0.0
        info[k, 1] = d
        sigma_at(cc, d, sg)
        for i in range(6):
            info[k, 2 + i] = sg[i]
        info[k, 8] = d
        info[k, 9] = 0.0
        for i in range(4):
            info[k, 10 + i] = xx[i]
        info[k, 14] = 0.0


def _entry_points(stamp: str) -> tuple[Any, Any, Any, Any]:
    """Build the cached kernels called from Python (``stamp``: see ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True)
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
        h [s] with the command i_cmd [A] held (``rip_env.dynamics.advance``), then ``sense``.

        Returns
        -------
        (true current A, reported θ1 rad, θ2 rad, i A, d m)
        """
        stamp  # noqa: B018  (part of numba's cache key)
        current = advance(c, x, ext, current, i_cmd, d_target, h, n_sub)
        m0, m1, m2, m3 = sense(sc, x, ext, current, noise, noise_index, out, held, delay)
        return current, m0, m1, m2, m3

    @numba.njit(cache=True, nogil=True)
    def batch_step(
        active: NDArray[np.bool_],
        actions: NDArray[np.float64],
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
        """``step_block`` over all N envs, block after block (``actions`` (N, 1) float64).

        Returns (envs done, envs whose noise block is used up). Inactive envs (being reset this
        step) are left untouched.
        """
        stamp  # noqa: B018  (part of numba's cache key)
        n = x.shape[0]
        n_done = 0
        n_refill = 0
        for b in range((n + BLOCK - 1) // BLOCK):
            lo = b * BLOCK
            done, refill = step_block(
                lo, min(lo + BLOCK, n), active, actions, c, sc, x, ext, current, steps, noise,
                noise_index, out, held, delay, times, values, n_points, wave, h, n_sub,
                control_dt, max_steps, cfg, last, obs, rew, term, trunc, info,
            )
            n_done += done
            n_refill += refill
        return n_done, n_refill

    @numba.njit(cache=True, nogil=True, parallel=True)
    def batch_step_parallel(
        active: NDArray[np.bool_],
        actions: NDArray[np.float64],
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
        """``batch_step`` with the blocks spread over numba's threads (``prange``).

        A separate function rather than a second compilation of ``batch_step``: numba's cache
        keys entries by function and signature, not by the ``parallel`` flag.
        """
        stamp  # noqa: B018  (part of numba's cache key)
        n = x.shape[0]
        n_done = 0
        n_refill = 0
        for b in numba.prange((n + BLOCK - 1) // BLOCK):
            lo = b * BLOCK
            done, refill = step_block(
                lo, min(lo + BLOCK, n), active, actions, c, sc, x, ext, current, steps, noise,
                noise_index, out, held, delay, times, values, n_points, wave, h, n_sub,
                control_dt, max_steps, cfg, last, obs, rew, term, trunc, info,
            )
            n_done += done
            n_refill += refill
        return n_done, n_refill

    @numba.njit(cache=True, nogil=True)
    def batch_reset(
        ks: NDArray[np.int64],
        draws: NDArray[np.float64],
        x_low: float,
        x_width: float,
        x_fixed: NDArray[np.float64],
        c0: NDArray[np.float64],
        sc0: NDArray[np.float64],
        delay0: NDArray[np.bool_],
        cfg0: NDArray[np.float64],
        times0: NDArray[np.float64],
        values0: NDArray[np.float64],
        n_points0: NDArray[np.int64],
        wave0: NDArray[np.float64],
        target0: NDArray[np.float64],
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
        cfg: NDArray[np.float64],
        last: NDArray[np.float64],
        obs: NDArray[np.float32],
        info: NDArray[np.float64],
    ) -> None:
        """``reset_rows``, called from Python (the vector env's autoresets)."""
        stamp  # noqa: B018  (part of numba's cache key)
        reset_rows(
            ks, draws, x_low, x_width, x_fixed, c0, sc0, delay0, cfg0, times0, values0,
            n_points0, wave0, target0, c, sc, x, ext, current, steps, noise, noise_index, out,
            held, delay, times, values, n_points, wave, cfg, last, obs, info,
        )

    return sim_step, batch_step, batch_step_parallel, batch_reset


sim_step, batch_step, batch_step_parallel, batch_reset = _entry_points(
    source_stamp(dynamics, extension, params, sensors, task)
)
