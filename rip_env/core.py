"""Fused simulation kernels: one control period of the plant, for one env and for N envs.

Nothing here is new physics or new task logic. ``sim_step`` chains the plant kernel
(``rip_env.dynamics.advance``) and ``sense`` (the sensor kernel ``rip_env.sensors.sample``
plus the one-sample delay), which the simulated backend runs each control period;
``batch_step`` runs, for every env of a vector env, the extension profile
(``rip_env.extension.profile_value``), the plant (``rip_env.dynamics.advance_columns``: each
plant through ``rip_env.dynamics.substep``, as ``advance`` does), the sensor kernel with the
delay of ``sense``, and the task kernels (``rip_env.task.rates``, ``reward``, ``terminated``):
the same operations, in the same order per env, that the single env makes through its
backend, hence bit-identical results. In the same call it writes the default episodes of the
envs that autoreset (``reset_columns``). The sensor noise is one uniform draw u per control
period from the env's own generator (the noise is Φ⁻¹(u)), made inside the kernels
(``rip_env.bitgen``), as are the draws of a reset. Fusing them into one compiled
call per step is what makes the simulator fast: the Python overhead of a call is paid once
per step, not once per kernel or per env.

The batch arrays hold one env per column (structure of arrays), and the loops over envs are
free of C library calls (``rip_env.vecmath``) and exception branches (error_model "numpy"), so
LLVM compiles them to SIMD code (``rip_env.simd``): several envs per instruction, each lane
computing exactly what the scalar code computes for one env.

The entry points (``sim_step``, ``batch_step``, ``batch_step_parallel``, ``first_nonfinite``)
are numba ``njit(cache=True)`` kernels whose cache entries are keyed by the sources of the
modules they compile in (``rip_env.jitcache``); the small kernels they call are plain numba
functions that LLVM inlines into the batch loop (``rip_env.simd``).
``batch_step_parallel`` is the same loop as ``batch_step`` compiled with ``parallel=True``
(``prange`` over blocks of ``BLOCK`` envs; the envs are independent, so the results do not
depend on the thread count, which ``NUMBA_NUM_THREADS`` sets). With
``NUMBA_DISABLE_JIT=1`` everything runs as Python with the same results, only slower;
``kernel.py_func`` is the uncompiled reference path that tests compare against.

Batch array layout (N envs; all float64 unless noted):

==================  ==========  ================================================================
array               shape       content
==================  ==========  ================================================================
``c``               (16, N)     plant coefficients (``rip_env.params.kernel_coefficients``)
``decay``           (2, N)      ``rip_env.dynamics.current_decay(τ_i, h)`` of each plant
``sc``              (9, N)      sensor coefficients (``rip_env.sensors.sensor_coefficients``)
``x``               (4, N)      true state [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s]
``ext``             (3, N)      true extension [d m, ḋ m/s, d̈ m/s²]
``current``         (N,)        true motor current [A]
``steps``           (N,) int64  control periods since reset
``pcg``             (4, N)      uint64: each env generator's PCG64 state (``rip_env.bitgen``:
                                ``pcg64_load``; its noise draws u ∈ [0, 1); ν = Φ⁻¹(u):
                                ``rip_env.sensors.normal_quantile``)
``out``, ``held``   (4, N)      newest and previous sensor sample [θ1, θ2, i, d]
``delay``           (N,) bool   report ``held`` (one sample late) instead of ``out``
``times``,          (N, L)      extension profile breakpoints [s] and values [m], first
``values``                      ``n_points[k]`` columns used
``n_points``        (N,) int64  breakpoints of each profile
``wave``            (N, 3)      profile sinusoid [amplitude m, period s, phase rad]
``cfg``             (8,)        task configuration (``rip_env.task.task_config``), shared: a
                                vector env's envs differ in plant, sensors and profile only
``last``            (4, N)      the last reported measurement [θ1, θ2, i, d]
``obs``             (N, D)      observations, float32, the single env's layout
``info``            (15, N)     info rows (``N_INFO``)
``resets``          (N,) int64  written: the envs reset by the step, first n of them
==================  ==========  ================================================================
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from typing import Any

from rip_env import bitgen, dynamics, extension, params, sensors, simd, task, vecmath
from rip_env.bitgen import next_double, pcg64_draw, pcg64_step
from rip_env.dynamics import Coefficients, advance, advance_columns, coefficients, coefficients_at
from rip_env.extension import profile_value
from rip_env.jitcache import source_stamp
from rip_env.params import K_IMAX, K_S1, K_S4, K_S5, K_S6, K_S20, K_S21, K_S22, K_S30, K_S31
from rip_env.simd import NoAliasCompiler
from rip_env.sensors import normal_quantile, sample, sensor_tuple, sensor_tuple_at
from rip_env.task import T_STATE_OBS, observation, rates, reward, task_tuple, terminated

# The small kernels of the batch loop: compiled on their own (not cached: their code is cached
# within the entry points) and inlined into the loop by LLVM (rip_env.simd.compile_wide), as
# only inlined code vectorizes.
_jit_inline = numba.njit(nogil=True, error_model="numpy")

BLOCK = 256
"""Envs per block of the batch kernels (and per task of ``batch_step_parallel``): the block's
columns stay in the L1/L2 caches from the physics pass to the sensor and task pass."""

N_INFO = 15
"""Rows of the batch ``info`` array: [time s, target m, σ (6), d m, ḋ m/s, x (4), i A]."""


@_jit_inline
def sense(
    sc: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: float,
    u: float,
    out: NDArray[np.float64],
    held: NDArray[np.float64],
    delay: bool,
) -> tuple[float, float, float, float]:
    """Sample the sensors of one plant and return what reaches the host.

    Measures the true state x = [θ1, θ̇1, θ2, θ̇2], current [A] and extension ext[0] [m]
    with the noise Φ⁻¹(u) (u: a uniform draw) into ``out`` = [θ1, θ2, i, d]
    (``rip_env.sensors.sample``); with ``delay`` the previous sample is moved to ``held``
    first and reported instead. Returns the reported (θ1 rad, θ2 rad, i A, d m).
    """
    h0, h1, h2, h3 = out[0], out[1], out[2], out[3]
    out[0], out[1], out[2], out[3] = sample(
        sensor_tuple(sc), x[0], x[2], current, ext[0], normal_quantile(u)
    )
    if delay:
        held[0], held[1], held[2], held[3] = h0, h1, h2, h3
        return h0, h1, h2, h3
    return out[0], out[1], out[2], out[3]


@_jit_inline
def sigma_values(p: Coefficients, d: float) -> tuple[float, float, float, float, float, float]:
    """σ = (σ1, ..., σ6) at extension d [m] from the plant coefficients ``p``: the σ2(d) and
    σ3(d) polynomials the dynamics evaluate; equal to ``rip_env.params.sigma(params, d)`` to
    rounding (a few ulp)."""
    return (
        p[K_S1],
        p[K_S20] + (p[K_S21] + p[K_S22] * d) * d,
        p[K_S30] + p[K_S31] * d,
        p[K_S4],
        p[K_S5],
        p[K_S6],
    )


@_jit_inline
def sigma_at(c: NDArray[np.float64], d: float, out: NDArray[np.float64]) -> None:
    """Write ``sigma_values`` at extension d [m] into ``out`` (length 6) for the coefficient
    vector ``c``."""
    out[0], out[1], out[2], out[3], out[4], out[5] = sigma_values(coefficients(c), d)


@numba.njit(cache=True, nogil=True)
def first_nonfinite(a: NDArray[np.floating]) -> int:
    """Index of the first NaN or infinite entry of a 2-D array in C order, or -1."""
    flat = a.reshape(-1)
    for j in range(flat.shape[0]):
        if not np.isfinite(flat[j]):
            return j
    return -1


@_jit_inline
def write_info(
    info: NDArray[np.float64], k: int, time: float, target: float, p: Coefficients,
    th1: float, w1: float, th2: float, w2: float, d: float, v: float, i: float,
) -> None:
    """Write column k of the batch ``info`` array (``N_INFO`` rows)."""
    info[0, k] = time
    info[1, k] = target
    info[2, k], info[3, k], info[4, k], info[5, k], info[6, k], info[7, k] = sigma_values(p, d)
    info[8, k] = d
    info[9, k] = v
    info[10, k], info[11, k], info[12, k], info[13, k] = th1, w1, th2, w2
    info[14, k] = i


@_jit_inline
def step_block(
    b: int,
    resetting: NDArray[np.bool_],
    inputs: NDArray[np.float64],
    c: NDArray[np.float64],
    decay: NDArray[np.float64],
    sc: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: NDArray[np.float64],
    steps: NDArray[np.int64],
    pcg: NDArray[np.uint64],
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
    """One control period of the envs of block b, lo = b·BLOCK <= k < hi = min(lo + BLOCK, N)
    (array layout: module docstring).

    Per env, the sequence of ``RotaryPendulumExtensibleEnv.step`` with the simulated backend:
    saturate the command, evaluate the extension target at the previous sample time, advance
    the plant, ``sense``, then the task against the last reported measurement. It runs as
    passes over the block: the noise draws and constant extension targets, the other
    profiles (scalar code: profiles differ in length), the plants (``advance_columns``), the
    sensors and task, and the observations; all but the profile pass are SIMD loops.

    Every env of the block is computed, including those with ``resetting[k]`` (done at the
    previous step): these reset right after this step, which overwrites every row written
    here except their reward 0 and terminated = truncated = False (Gymnasium's next-step
    autoreset). Writes obs[k], rew[k], term[k], trunc[k] (``steps >= max_steps``; never when
    ``max_steps <= 0``), info[:, k] and resetting[k] for the next step (terminated or
    truncated now).
    """
    # Block index rather than (lo, hi): a call with more than 30 arguments compiles to
    # CALL_FUNCTION_EX, which numba cannot inline.
    lo = max(b * BLOCK, 0)  # >= 0, and loops from 0: see rip_env.dynamics.advance_columns
    hi = min(lo + BLOCK, current.shape[0])
    m = hi - lo
    t = task_tuple(cfg)
    u = inputs[0, lo:hi]
    tg = inputs[1, lo:hi]
    nz = inputs[2, lo:hi]
    # Each env's uniform noise draw from its generator's state (a resetting env draws nothing:
    # its state is kept, and its reset draws right after this step), and the extension target
    # of a constant profile (profile_value returns values[0] for every t >= 0). Every lane
    # computes the draw and keeps it or not, so that the loop vectorizes.
    for j in range(m):
        k = lo + j
        s_lo, s_hi, draw = pcg64_step(pcg[0, k], pcg[1, k], pcg[2, k], pcg[3, k])
        keep_state = resetting[k]
        nz[j] = 0.5 if keep_state else draw
        pcg[0, k] = pcg[0, k] if keep_state else s_lo
        pcg[1, k] = pcg[1, k] if keep_state else s_hi
        tg[j] = values[k, 0]
    # Scalar pass for the other profiles (they differ in length).
    for j in range(m):
        k = lo + j
        n = n_points[k]
        if n > 1 or wave[k, 0] != 0.0:
            tg[j] = profile_value(
                times[k, :n], values[k, :n], wave[k, 0], wave[k, 1], wave[k, 2],
                steps[k] * control_dt,
            )
    advance_columns(c, x, ext, current, u, tg, decay, h, n_sub, lo, hi)
    for j in range(m):
        k = lo + j
        p = coefficients_at(c, k)
        imax = p[K_IMAX]
        uk = min(max(u[j], -imax), imax)
        # sense on column k: with the delay the previous sample is reported (and moved to
        # held, so that what is reported is held if delayed, else out).
        h0, h1, h2, h3 = out[0, k], out[1, k], out[2, k], out[3, k]
        m0, m1, m2, m3 = sample(
            sensor_tuple_at(sc, k), x[0, k], x[2, k], current[k], ext[0, k],
            normal_quantile(nz[j]),
        )
        out[0, k], out[1, k], out[2, k], out[3, k] = m0, m1, m2, m3
        dl = delay[k]
        held[0, k] = h0 if dl else held[0, k]
        held[1, k] = h1 if dl else held[1, k]
        held[2, k] = h2 if dl else held[2, k]
        held[3, k] = h3 if dl else held[3, k]
        r0 = h0 if dl else m0
        r1 = h1 if dl else m1
        steps[k] += 1
        keep = not resetting[k]
        done = terminated(t, r0, r1) & keep
        tr = (max_steps > 0) & (steps[k] >= max_steps) & keep
        rew[k] = reward(t, r0, r1, uk) if keep else 0.0
        term[k] = done
        trunc[k] = tr
        # The info column (N_INFO rows), written here rather than by a helper: an inlined
        # helper that writes into an array argument keeps this loop from vectorizing.
        d = ext[0, k]
        info[0, k] = steps[k] * control_dt
        info[1, k] = tg[j]
        info[2, k], info[3, k], info[4, k], info[5, k], info[6, k], info[7, k] = sigma_values(p, d)
        info[8, k] = d
        info[9, k] = ext[1, k]
        info[10, k], info[11, k], info[12, k], info[13, k] = x[0, k], x[1, k], x[2, k], x[3, k]
        info[14, k] = current[k]
        resetting[k] = done | tr
    # The observations (rates against the last reported measurement, which is then
    # replaced), one loop per layout: with the row length a constant, the stores of an env's
    # row form one group that LLVM vectorizes (``obs`` is C-contiguous).
    flat = obs.reshape(-1)
    if cfg[T_STATE_OBS] != 0.0:
        for j in range(m):
            k = lo + j
            dl = delay[k]
            r0 = held[0, k] if dl else out[0, k]
            r1 = held[1, k] if dl else out[1, k]
            r2 = held[2, k] if dl else out[2, k]
            r3 = held[3, k] if dl else out[3, k]
            rate1, rate2 = rates(t, last[0, k], last[1, k], r0, r1)
            flat[6 * k], flat[6 * k + 1], flat[6 * k + 2] = r0, rate1, r1
            flat[6 * k + 3], flat[6 * k + 4], flat[6 * k + 5] = rate2, r3, r2
            last[0, k], last[1, k], last[2, k], last[3, k] = r0, r1, r2, r3
    else:
        for j in range(m):
            k = lo + j
            dl = delay[k]
            r0 = held[0, k] if dl else out[0, k]
            r1 = held[1, k] if dl else out[1, k]
            r2 = held[2, k] if dl else out[2, k]
            r3 = held[3, k] if dl else out[3, k]
            flat[4 * k], flat[4 * k + 1], flat[4 * k + 2], flat[4 * k + 3] = r0, r1, r2, r3
            last[0, k], last[1, k], last[2, k], last[3, k] = r0, r1, r2, r3


@_jit_inline
def list_resets(resetting: NDArray[np.bool_], resets: NDArray[np.int64]) -> int:
    """Before a batch step: list in ``resets`` the envs that reset at this step (done at the
    previous one) and return their count."""
    n_reset = 0
    for k in range(resetting.shape[0]):
        if resetting[k]:
            resets[n_reset] = k
            n_reset += 1
    return n_reset


@numba.njit(nogil=True, error_model="numpy")
def reset_columns(
    ks: NDArray[np.int64],
    n_ks: int,
    fast: NDArray[np.bool_],
    pcg: NDArray[np.uint64],
    x_low: float,
    x_width: float,
    x_fixed: NDArray[np.float64],
    c0: NDArray[np.float64],
    decay0: NDArray[np.float64],
    sc0: NDArray[np.float64],
    delay0: NDArray[np.bool_],
    times0: NDArray[np.float64],
    values0: NDArray[np.float64],
    n_points0: NDArray[np.int64],
    wave0: NDArray[np.float64],
    target0: NDArray[np.float64],
    c: NDArray[np.float64],
    decay: NDArray[np.float64],
    sc: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: NDArray[np.float64],
    steps: NDArray[np.int64],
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
    """Reset the envs k = ks[j], j < n_ks, with ``fast[k]`` to their default episode (no reset
    options), as the single env does.

    The default plant, sensor and profile columns (``*0``, layout of the module docstring, with
    ``times0``, ``values0``, ``wave0`` one row per env) replace the episode's. Env k's generator
    (``pcg[:, k]``, ``rip_env.bitgen``) draws what the single env's reset draws, in order: with
    ``x_width >= 0`` four uniforms for the initial state x_fixed + (x_low + x_width·u) (the
    single env's ``uniform(-init_noise, init_noise, 4)``, whose value is low + (high - low)·u,
    plus its offset: 0 for the balance task, [0, 0, π, 0] for the swing-up task), then the
    noise draw of the first measurement; with ``x_width < 0`` the state is ``x_fixed`` (the
    hanging task) and only the noise is drawn. The extension starts at rest at target0[k]; the
    current and the step count are 0. The first measurement (no delay yet: the single backend's
    reset) gives last[:, k], held[:, k], obs[k] (rates 0) and info[:, k].
    """
    ob = np.empty(obs.shape[1], dtype=np.float32)
    for j in range(n_ks):
        k = ks[j]
        if not fast[k]:
            continue
        for i in range(c.shape[0]):
            c[i, k] = c0[i, k]
        decay[0, k], decay[1, k] = decay0[0, k], decay0[1, k]
        for i in range(sc.shape[0]):
            sc[i, k] = sc0[i, k]
        delay[k] = delay0[k]
        m = n_points0[k]
        for i in range(m):
            times[k, i] = times0[k, i]
            values[k, i] = values0[k, i]
        n_points[k] = m
        for i in range(3):
            wave[k, i] = wave0[k, i]
        for i in range(4):
            x[i, k] = (
                x_fixed[i] + (x_low + x_width * pcg64_draw(pcg, k))
                if x_width >= 0.0
                else x_fixed[i]
            )
        u = pcg64_draw(pcg, k)
        d = target0[k]
        ext[0, k], ext[1, k], ext[2, k] = d, 0.0, 0.0
        current[k] = 0.0
        steps[k] = 0
        m0, m1, m2, m3 = sample(
            sensor_tuple_at(sc, k), x[0, k], x[2, k], 0.0, d, normal_quantile(u)
        )
        out[0, k], out[1, k], out[2, k], out[3, k] = m0, m1, m2, m3
        held[0, k], held[1, k], held[2, k], held[3, k] = m0, m1, m2, m3
        last[0, k], last[1, k], last[2, k], last[3, k] = m0, m1, m2, m3
        observation(cfg, m0, 0.0, m1, 0.0, m2, m3, ob)
        for i in range(ob.shape[0]):
            obs[k, i] = ob[i]
        write_info(
            info, k, 0.0, d, coefficients_at(c, k), x[0, k], x[1, k], x[2, k], x[3, k],
            d, 0.0, 0.0,
        )


def _entry_points(stamp: str) -> tuple[Any, Any, Any]:
    """Build the cached kernels called from Python (``stamp``: see ``rip_env.jitcache``)."""

    @numba.njit(cache=True, nogil=True, error_model="numpy")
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
        rng_fn: int,
        rng_state: int,
        out: NDArray[np.float64],
        held: NDArray[np.float64],
        delay: bool,
    ) -> tuple[float, float, float, float, float]:
        """One control period of one simulated plant and its sensors.

        Advances x = [θ1, θ̇1, θ2, θ̇2] and ext = [d, ḋ, d̈] in place by ``n_sub`` RK4 steps of
        h [s] with the command i_cmd [A] held (``rip_env.dynamics.advance``), then ``sense``
        with the next uniform of the generator whose ``rip_env.bitgen.generator_pointers``
        are (rng_fn, rng_state).

        Returns
        -------
        (true current A, reported θ1 rad, θ2 rad, i A, d m)
        """
        stamp  # noqa: B018  (part of numba's cache key)
        current = advance(c, x, ext, current, i_cmd, d_target, h, n_sub)
        u = next_double(rng_fn, rng_state)
        m0, m1, m2, m3 = sense(sc, x, ext, current, u, out, held, delay)
        return current, m0, m1, m2, m3

    @numba.njit(cache=True, nogil=True, error_model="numpy", pipeline_class=NoAliasCompiler)
    def batch_step(
        resetting: NDArray[np.bool_],
        inputs: NDArray[np.float64],
        c: NDArray[np.float64],
        decay: NDArray[np.float64],
        sc: NDArray[np.float64],
        x: NDArray[np.float64],
        ext: NDArray[np.float64],
        current: NDArray[np.float64],
        steps: NDArray[np.int64],
        pcg: NDArray[np.uint64],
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
        resets: NDArray[np.int64],
        fast: NDArray[np.bool_],
        x_low: float,
        x_width: float,
        x_fixed: NDArray[np.float64],
        c0: NDArray[np.float64],
        decay0: NDArray[np.float64],
        sc0: NDArray[np.float64],
        delay0: NDArray[np.bool_],
        times0: NDArray[np.float64],
        values0: NDArray[np.float64],
        n_points0: NDArray[np.int64],
        wave0: NDArray[np.float64],
        target0: NDArray[np.float64],
    ) -> int:
        """One step of the vector env: ``step_block`` over all N envs, block after block, then
        ``reset_columns`` for the envs done at the previous step (``list_resets``).

        ``inputs`` (3, N): row 0 the commands [A]; rows 1 and 2 are written (the extension
        targets and noise draws). ``pcg`` (4, N) uint64: each env generator's PCG64 state
        (``rip_env.bitgen.pcg64_load``), from which its noise and its resets draw, advanced in
        place. Envs with
        ``fast[k]`` False (a default profile that itself draws) are listed but not reset: the
        caller resets them after the call. The ``*0`` arrays, ``x_low``, ``x_width`` and
        ``x_fixed`` are the default episodes (``reset_columns``).

        Returns the number of envs reset by this step, listed in ``resets[:n]``; or, before
        anything changes (nothing drawn), -1 - k if the command of env k is not finite.
        """
        stamp  # noqa: B018  (part of numba's cache key)
        n = current.shape[0]
        bad = first_nonfinite(inputs[0:1])
        if bad >= 0:
            return -1 - bad
        n_reset = list_resets(resetting, resets)
        for b in range((n + BLOCK - 1) // BLOCK):
            step_block(
                b, resetting, inputs, c, decay, sc, x, ext, current, steps,
                pcg, out, held, delay, times, values, n_points, wave, h, n_sub,
                control_dt, max_steps, cfg, last, obs, rew, term, trunc, info,
            )
        reset_columns(
            resets, n_reset, fast, pcg, x_low, x_width, x_fixed, c0, decay0, sc0, delay0,
            times0, values0, n_points0, wave0, target0, c, decay, sc, x, ext, current, steps,
            out, held, delay, times, values, n_points, wave, cfg, last, obs, info,
        )
        return n_reset

    @numba.njit(
        cache=True, nogil=True, error_model="numpy", parallel=True, pipeline_class=NoAliasCompiler
    )
    def batch_step_parallel(
        resetting: NDArray[np.bool_],
        inputs: NDArray[np.float64],
        c: NDArray[np.float64],
        decay: NDArray[np.float64],
        sc: NDArray[np.float64],
        x: NDArray[np.float64],
        ext: NDArray[np.float64],
        current: NDArray[np.float64],
        steps: NDArray[np.int64],
        pcg: NDArray[np.uint64],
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
        resets: NDArray[np.int64],
        fast: NDArray[np.bool_],
        x_low: float,
        x_width: float,
        x_fixed: NDArray[np.float64],
        c0: NDArray[np.float64],
        decay0: NDArray[np.float64],
        sc0: NDArray[np.float64],
        delay0: NDArray[np.bool_],
        times0: NDArray[np.float64],
        values0: NDArray[np.float64],
        n_points0: NDArray[np.int64],
        wave0: NDArray[np.float64],
        target0: NDArray[np.float64],
    ) -> int:
        """``batch_step`` with the blocks spread over numba's threads (``prange``); the resets
        stay serial.

        A separate function rather than a second compilation of ``batch_step``: numba's cache
        keys entries by function and signature, not by the ``parallel`` flag.
        """
        stamp  # noqa: B018  (part of numba's cache key)
        n = current.shape[0]
        bad = first_nonfinite(inputs[0:1])
        if bad >= 0:
            return -1 - bad
        n_reset = list_resets(resetting, resets)
        for b in numba.prange((n + BLOCK - 1) // BLOCK):
            step_block(
                b, resetting, inputs, c, decay, sc, x, ext, current, steps,
                pcg, out, held, delay, times, values, n_points, wave, h, n_sub,
                control_dt, max_steps, cfg, last, obs, rew, term, trunc, info,
            )
        reset_columns(
            resets, n_reset, fast, pcg, x_low, x_width, x_fixed, c0, decay0, sc0, delay0,
            times0, values0, n_points0, wave0, target0, c, decay, sc, x, ext, current, steps,
            out, held, delay, times, values, n_points, wave, cfg, last, obs, info,
        )
        return n_reset

    return sim_step, batch_step, batch_step_parallel


sim_step, batch_step, batch_step_parallel = _entry_points(
    source_stamp(bitgen, dynamics, extension, params, sensors, simd, task, vecmath)
)
