"""Equations of motion of the extensible rotary pendulum: the one physics core.

Everything that simulates the plant (single env, vector env, device emulator, benchmarks)
calls the compiled kernels of this module. They work on plain floats and float64 arrays so
that numba compiles them; with ``NUMBA_DISABLE_JIT=1`` the same code runs as Python, and
``kernel.py_func`` is the uncompiled reference path that tests compare against.

Model, in current units (paper eq. 1-3 divided by kτ), state x = [θ1 rad, θ̇1 rad/s,
θ2 rad, θ̇2 rad/s] with θ2 = 0 upright, input i [A], extension d(t) [m] a prescribed
coordinate with speed ḋ [m/s] and acceleration d̈ [m/s²]; R = l1/2, S = sin θ2, C = cos θ2:

    M(θ, d) θ̈ + c(θ, θ̇, d) + g(θ, d) + friction + h(θ, θ̇, d, ḋ, d̈) = [i, 0]

    M = [[σ1 + σ2 S²,  -σ3 R C],
         [-σ3 R C,      σ2     ]]
    c = [2 σ2 S C θ̇1 θ̇2 + σ3 R S θ̇2²,  -σ2 S C θ̇1²]
    g = [0, -σ3 g S],  friction = [σ4 θ̇1 + σ6 sgn θ̇1,  σ5 θ̇2]
    h = [σ2' ḋ S² θ̇1 - 2 σ3' R C ḋ θ̇2 - σ3' R S d̈,   σ2' ḋ θ̇2]

with σ2' = dσ2/dd = 2 me (ae + d)/kτ and σ3' = dσ3/dd = me/kτ. The h terms follow from the
Lagrangian with d(t) prescribed (derivation in docs/physics.md, checked against sympy in the
tests); they vanish at ḋ = d̈ = 0, where the model is exactly the paper's (1)-(3).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env.params import (
    K_AMAX,
    K_G,
    K_IMAX,
    K_L1,
    K_S1,
    K_S4,
    K_S5,
    K_S6,
    K_S20,
    K_S21,
    K_S22,
    K_S30,
    K_S31,
    K_STROKE,
    K_TAU_I,
    K_VMAX,
    PlantParams,
    kernel_coefficients,
)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)
# The RK4 stages are inlined into their callers at numba's IR level (their code is cached
# within the callers): as separate calls they cost advance_rows most of its gain.
_jit_inline = numba.njit(fastmath=False, nogil=True, inline="always")


@_jit
def accelerations(
    c: NDArray[np.float64],
    th2: float,
    w1: float,
    w2: float,
    i: float,
    d: float,
    v: float,
    a: float,
) -> tuple[float, float]:
    """Joint accelerations (θ̈1, θ̈2) [rad/s²].

    ``c`` are the coefficients of ``rip_env.params.kernel_coefficients``; θ2 [rad],
    θ̇1 = w1, θ̇2 = w2 [rad/s], current i [A], extension d [m], ḋ = v [m/s], d̈ = a [m/s²].
    θ1 does not enter the dynamics.
    """
    s = math.sin(th2)
    co = math.cos(th2)
    s2 = c[K_S20] + (c[K_S21] + c[K_S22] * d) * d
    s3 = c[K_S30] + c[K_S31] * d
    s2p = c[K_S21] + 2.0 * c[K_S22] * d
    s3p = c[K_S31]
    rr = 0.5 * c[K_L1]
    if w1 > 0.0:
        sgn = 1.0
    elif w1 < 0.0:
        sgn = -1.0
    else:
        sgn = 0.0
    m11 = c[K_S1] + s2 * s * s
    m12 = -s3 * rr * co
    m22 = s2
    f1 = (
        i
        - (2.0 * s2 * s * co * w1 * w2 + s3 * rr * s * w2 * w2)
        - c[K_S4] * w1
        - c[K_S6] * sgn
        - (s2p * v * s * s * w1 - 2.0 * s3p * rr * co * v * w2 - s3p * rr * s * a)
    )
    f2 = s2 * s * co * w1 * w1 + s3 * c[K_G] * s - c[K_S5] * w2 - s2p * v * w2
    det = m11 * m22 - m12 * m12
    return (m22 * f1 - m12 * f2) / det, (m11 * f2 - m12 * f1) / det


@_jit
def energy(c: NDArray[np.float64], th2: float, w1: float, w2: float, d: float) -> float:
    """Mechanical energy in current units [A s² · (rad/s)² = J/kτ]: ½ θ̇ᵀ M θ̇ + σ3 g cos θ2."""
    s = math.sin(th2)
    co = math.cos(th2)
    s2 = c[K_S20] + (c[K_S21] + c[K_S22] * d) * d
    s3 = c[K_S30] + c[K_S31] * d
    rr = 0.5 * c[K_L1]
    kin = 0.5 * ((c[K_S1] + s2 * s * s) * w1 * w1 + s2 * w2 * w2) - s3 * rr * co * w1 * w2
    return kin + s3 * c[K_G] * co


@_jit
def _current_at(c: NDArray[np.float64], i0: float, i_cmd: float, t: float) -> float:
    """Motor current [A] a time t [s] into a step that started at i0 with command i_cmd."""
    tau = c[K_TAU_I]
    if tau <= 0.0:
        return i_cmd
    return i_cmd + (i0 - i_cmd) * math.exp(-t / tau)


@_jit_inline
def rk4_first(
    c: NDArray[np.float64],
    th2: float,
    w1: float,
    w2: float,
    i0: float,
    i_cmd: float,
    d: float,
    v: float,
    a: float,
) -> tuple[float, float, float, float]:
    """Stage 1 of ``rk4_step`` (t = 0): the slope k1 = (θ̇1, θ̈1, θ̇2, θ̈2) at (θ2, θ̇1, θ̇2)."""
    a1, b1 = accelerations(c, th2, w1, w2, _current_at(c, i0, i_cmd, 0.0), d, v, a)
    return w1, a1, w2, b1


@_jit_inline
def rk4_mid(
    c: NDArray[np.float64],
    th2: float,
    w1: float,
    w2: float,
    i0: float,
    i_cmd: float,
    d: float,
    v: float,
    a: float,
    h: float,
    ka1: float,
    kw2: float,
    kb2: float,
) -> tuple[float, float, float, float]:
    """Stage 2 or 3 of ``rk4_step`` (t = h/2): the slope at the state moved by h/2 along the
    previous stage's slope (·, ka1, kw2, kb2)."""
    hh = 0.5 * h
    dm = d + v * hh + 0.5 * a * hh * hh
    vm = v + a * hh
    i_b = _current_at(c, i0, i_cmd, hh)
    wm1 = w1 + hh * ka1
    wm2 = w2 + hh * kb2
    am, bm = accelerations(c, th2 + hh * kw2, wm1, wm2, i_b, dm, vm, a)
    return wm1, am, wm2, bm


@_jit_inline
def rk4_last(
    c: NDArray[np.float64],
    th1: float,
    w1: float,
    th2: float,
    w2: float,
    i0: float,
    i_cmd: float,
    d: float,
    v: float,
    a: float,
    h: float,
    k1: tuple[float, float, float, float],
    k2: tuple[float, float, float, float],
    k3: tuple[float, float, float, float],
) -> tuple[float, float, float, float, float]:
    """Stage 4 of ``rk4_step`` (t = h) and the update from the slopes k1, k2, k3: returns
    the new (θ1, θ̇1, θ2, θ̇2) and the current [A] at the step's end."""
    de = d + v * h + 0.5 * a * h * h
    ve = v + a * h
    i_e = _current_at(c, i0, i_cmd, h)
    a4, b4 = accelerations(c, th2 + h * k3[2], w1 + h * k3[1], w2 + h * k3[3], i_e, de, ve, a)
    k4 = (w1 + h * k3[1], a4, w2 + h * k3[3], b4)
    return (
        th1 + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        w1 + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        th2 + h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        w2 + h / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        i_e,
    )


@_jit
def rk4_step(
    c: NDArray[np.float64],
    x: NDArray[np.float64],
    i0: float,
    i_cmd: float,
    d: float,
    v: float,
    a: float,
    h: float,
) -> float:
    """Advance x = [θ1, θ̇1, θ2, θ̇2] in place by one RK4 step of h [s].

    The current command i_cmd [A] is held (zero-order hold; it must already be saturated) and
    the current follows it through the first-order loop from i0; the extension moves with
    constant acceleration a over the step from (d, v). Returns the current at the step's end.
    The four stages are ``rk4_first``, ``rk4_mid`` (twice) and ``rk4_last``, which
    ``advance_rows`` runs stage by stage across many plants.
    """
    th1, w1, th2, w2 = x[0], x[1], x[2], x[3]
    k1 = rk4_first(c, th2, w1, w2, i0, i_cmd, d, v, a)
    k2 = rk4_mid(c, th2, w1, w2, i0, i_cmd, d, v, a, h, k1[1], k1[2], k1[3])
    k3 = rk4_mid(c, th2, w1, w2, i0, i_cmd, d, v, a, h, k2[1], k2[2], k2[3])
    x[0], x[1], x[2], x[3], i_e = rk4_last(c, th1, w1, th2, w2, i0, i_cmd, d, v, a, h, k1, k2, k3)
    return i_e


@_jit_inline
def extension_update(
    c: NDArray[np.float64], d: float, v: float, a: float, h: float
) -> tuple[float, float]:
    """Extension (d m, ḋ m/s) after a step of h [s] at constant acceleration a [m/s²] from
    (d, v), stopped at the ends of the stroke."""
    d_new = d + v * h + 0.5 * a * h * h
    v_new = v + a * h
    if d_new < 0.0:
        d_new, v_new = 0.0, 0.0
    elif d_new > c[K_STROKE]:
        d_new, v_new = c[K_STROKE], 0.0
    return d_new, v_new


@_jit
def drive_acceleration(
    c: NDArray[np.float64], d: float, v: float, target: float, h: float
) -> float:
    """Extension drive: acceleration [m/s²] for the next step of h [s] towards ``target`` [m].

    A discrete time-optimal tracker within the drive's speed and acceleration limits. With
    e = target - (d + v·h/2) (the distance left once this step's mean speed is spent), it asks
    for the end-of-step speed V from which it can still stop at the target with constant
    deceleration a_max, V² + a_max·h·V = 2·a_max·|e|, i.e. the braking curve evaluated at the
    end of the step rather than at its start (which overshoots by about v·h/2). Close to the
    target that curve has slope 2/h, which makes the discrete loop marginally stable (it
    chatters at ±a_max around the target), so the speed is also capped at |e|/(2h): there
    the distance left halves every step. The result is clipped to ±v_max and the
    acceleration to ±a_max; the target is clipped to the stroke.
    """
    vmax = c[K_VMAX]
    amax = c[K_AMAX]
    tgt = min(max(target, 0.0), c[K_STROKE])
    e = tgt - (d + 0.5 * v * h)
    half = 0.5 * amax * h
    v_des = math.sqrt(half * half + 2.0 * amax * abs(e)) - half
    v_lin = abs(e) / (2.0 * h)
    if v_lin < v_des:
        v_des = v_lin
    if v_des > vmax:
        v_des = vmax
    if e < 0.0:
        v_des = -v_des
    acc = (v_des - v) / h
    if acc > amax:
        acc = amax
    elif acc < -amax:
        acc = -amax
    return acc


@_jit
def advance(
    c: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: float,
    i_cmd: float,
    d_target: float,
    h: float,
    n_sub: int,
) -> float:
    """Advance one plant by ``n_sub`` physics steps of h [s] with the command held.

    x = [θ1, θ̇1, θ2, θ̇2] and ext = [d m, ḋ m/s, d̈ m/s²] are updated in place; the command
    i_cmd [A] is saturated at ±i_max here. Returns the motor current [A] at the end.
    """
    imax = c[K_IMAX]
    u = min(max(i_cmd, -imax), imax)
    for _ in range(n_sub):
        d, v = ext[0], ext[1]
        acc = drive_acceleration(c, d, v, d_target, h)
        current = rk4_step(c, x, current, u, d, v, acc, h)
        d_new, v_new = extension_update(c, d, v, acc, h)
        ext[0], ext[1], ext[2] = d_new, v_new, acc
    return current


@_jit
def advance_rows(
    c: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: NDArray[np.float64],
    i_cmd: NDArray[np.float64],
    d_target: NDArray[np.float64],
    h: float,
    n_sub: int,
    lo: int,
    hi: int,
    active: NDArray[np.bool_],
) -> None:
    """``advance`` for the plants lo <= k < hi with active[k], stage by stage across them.

    c (N, N_COEFFS), x (N, 4), ext (N, 3), current (N,) are updated in place; i_cmd and
    d_target are indexed by k - lo (length hi - lo). Each plant gets exactly the operations
    of ``advance`` (the drive, ``rk4_step``'s four stages and its update, the stroke clamp), in
    the same order, hence bit-identical results (the same stage kernels ``rk4_first``,
    ``rk4_mid``, ``rk4_last`` and ``extension_update``). The order across plants differs: each
    RK4 stage runs for all plants of the range before the next stage. One plant's step is a long
    chain of dependent operations (sin, cos and two divisions per stage), which leaves the
    CPU waiting; the stages of different plants are independent, so the CPU overlaps them.
    """
    m = hi - lo
    # Per plant: u, d, v, a, i0, then the slopes k1, k2, k3 (4 each).
    s = np.empty((m, 17))
    for k in range(lo, hi):
        if active[k]:
            imax = c[k, K_IMAX]
            s[k - lo, 0] = min(max(i_cmd[k - lo], -imax), imax)
    for _ in range(n_sub):
        for k in range(lo, hi):
            if active[k]:
                j = k - lo
                ck = c[k]
                d, v, i0 = ext[k, 0], ext[k, 1], current[k]
                acc = drive_acceleration(ck, d, v, d_target[j], h)
                s[j, 1], s[j, 2], s[j, 3], s[j, 4] = d, v, acc, i0
                s[j, 5], s[j, 6], s[j, 7], s[j, 8] = rk4_first(
                    ck, x[k, 2], x[k, 1], x[k, 3], i0, s[j, 0], d, v, acc
                )
        for p in (5, 9):
            for k in range(lo, hi):
                if active[k]:
                    j = k - lo
                    s[j, p + 4], s[j, p + 5], s[j, p + 6], s[j, p + 7] = rk4_mid(
                        c[k], x[k, 2], x[k, 1], x[k, 3], s[j, 4], s[j, 0], s[j, 1], s[j, 2],
                        s[j, 3], h, s[j, p + 1], s[j, p + 2], s[j, p + 3],
                    )
        for k in range(lo, hi):
            if active[k]:
                j = k - lo
                ck = c[k]
                d, v, acc = s[j, 1], s[j, 2], s[j, 3]
                x[k, 0], x[k, 1], x[k, 2], x[k, 3], current[k] = rk4_last(
                    ck, x[k, 0], x[k, 1], x[k, 2], x[k, 3], s[j, 4], s[j, 0], d, v, acc, h,
                    (s[j, 5], s[j, 6], s[j, 7], s[j, 8]),
                    (s[j, 9], s[j, 10], s[j, 11], s[j, 12]),
                    (s[j, 13], s[j, 14], s[j, 15], s[j, 16]),
                )
                d_new, v_new = extension_update(ck, d, v, acc, h)
                ext[k, 0], ext[k, 1], ext[k, 2] = d_new, v_new, acc


@_jit
def advance_batch(
    c: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: NDArray[np.float64],
    i_cmd: NDArray[np.float64],
    d_target: NDArray[np.float64],
    h: float,
    n_sub: int,
) -> None:
    """``advance`` for N plants: c (N, N_COEFFS), x (N, 4), ext (N, 3), current, i_cmd,
    d_target (N,). All arrays are updated in place."""
    # Each env's rows go through small scratch arrays, copied element by element, rather than
    # as row views (c[k], ...): a view is an array structure with a reference count, whose
    # bookkeeping costs a noticeable part of one plant's step.
    cc = np.empty(c.shape[1])
    xx = np.empty(4)
    ee = np.empty(3)
    for k in range(x.shape[0]):
        for j in range(cc.shape[0]):
            cc[j] = c[k, j]
        for j in range(4):
            xx[j] = x[k, j]
        for j in range(3):
            ee[j] = ext[k, j]
        current[k] = advance(cc, xx, ee, current[k], i_cmd[k], d_target[k], h, n_sub)
        for j in range(4):
            x[k, j] = xx[j]
        for j in range(3):
            ext[k, j] = ee[j]


def forward_dynamics(
    params: PlantParams,
    x: NDArray[np.float64],
    current: float,
    extension: float = 0.0,
    extension_rate: float = 0.0,
    extension_accel: float = 0.0,
) -> NDArray[np.float64]:
    """ẋ = f(x, i, d, ḋ, d̈) for x = [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s], i [A], d [m],
    ḋ [m/s], d̈ [m/s²]. Convenience wrapper (not for the hot path)."""
    c = kernel_coefficients(params)
    xx = np.asarray(x, dtype=float)
    a1, a2 = accelerations(
        c, xx[2], xx[1], xx[3], float(current), extension, extension_rate, extension_accel
    )
    return np.array([xx[1], a1, xx[3], a2])


def mass_matrix(params: PlantParams, theta2: float, extension: float = 0.0) -> NDArray[np.float64]:
    """M(θ2, d) in current units [A s²], shape (2, 2)."""
    c = kernel_coefficients(params)
    s, co = math.sin(theta2), math.cos(theta2)
    s2 = c[K_S20] + (c[K_S21] + c[K_S22] * extension) * extension
    s3 = c[K_S30] + c[K_S31] * extension
    m12 = -s3 * 0.5 * c[K_L1] * co
    return np.array([[c[K_S1] + s2 * s * s, m12], [m12, s2]])


def mechanical_energy(params: PlantParams, x: NDArray[np.float64], extension: float = 0.0) -> float:
    """Energy in current units for x = [θ1, θ̇1, θ2, θ̇2] at extension d [m] (see ``energy``)."""
    c = kernel_coefficients(params)
    return float(energy(c, float(x[2]), float(x[1]), float(x[3]), float(extension)))
