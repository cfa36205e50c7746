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
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from rip_env import params, vecmath
from rip_env.jitcache import source_stamp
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
from rip_env.vecmath import sincos

# error_model="numpy": a division by zero gives inf/NaN instead of raising, which keeps the
# loops over envs free of exception branches, so that LLVM can vectorize them.
_jit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
# The per-plant kernels: compiled on their own and linked into their callers (their code is
# cached within the callers); LLVM inlines them into the vector env's loop over plants
# (rip_env.simd.compile_wide), as only inlined code can be vectorized across envs.
_jit_inline = numba.njit(fastmath=False, nogil=True, error_model="numpy")

Coefficients = tuple[
    float, float, float, float, float, float, float, float,
    float, float, float, float, float, float, float, float,
]
"""The ``N_COEFFS`` plant coefficients as a tuple, in the order of the ``K_*`` indices."""


@_jit_inline
def coefficients(c: NDArray[np.float64]) -> Coefficients:
    """The coefficient vector ``c`` (length ``N_COEFFS``) as a tuple, for the plant kernels."""
    return (
        c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7],
        c[8], c[9], c[10], c[11], c[12], c[13], c[14], c[15],
    )


@_jit_inline
def coefficients_at(c: NDArray[np.float64], k: int) -> Coefficients:
    """Column k of a (``N_COEFFS``, N) coefficient array (one plant per column) as a tuple."""
    return (
        c[0, k], c[1, k], c[2, k], c[3, k], c[4, k], c[5, k], c[6, k], c[7, k],
        c[8, k], c[9, k], c[10, k], c[11, k], c[12, k], c[13, k], c[14, k], c[15, k],
    )


@_jit_inline
def joint_accelerations(
    p: Coefficients, th2: float, w1: float, w2: float, i: float, d: float, v: float, a: float
) -> tuple[float, float]:
    """The equations of motion: (θ̈1, θ̈2) [rad/s²] for the coefficients ``p``, θ2 [rad],
    θ̇1 = w1, θ̇2 = w2 [rad/s], current i [A], extension d [m], ḋ = v [m/s], d̈ = a [m/s²]."""
    s, co = sincos(th2)
    s2 = p[K_S20] + (p[K_S21] + p[K_S22] * d) * d
    s3 = p[K_S30] + p[K_S31] * d
    s2p = p[K_S21] + 2.0 * p[K_S22] * d
    s3p = p[K_S31]
    rr = 0.5 * p[K_L1]
    sgn = 1.0 if w1 > 0.0 else (-1.0 if w1 < 0.0 else 0.0)
    m11 = p[K_S1] + s2 * s * s
    m12 = -s3 * rr * co
    m22 = s2
    f1 = (
        i
        - (2.0 * s2 * s * co * w1 * w2 + s3 * rr * s * w2 * w2)
        - p[K_S4] * w1
        - p[K_S6] * sgn
        - (s2p * v * s * s * w1 - 2.0 * s3p * rr * co * v * w2 - s3p * rr * s * a)
    )
    f2 = s2 * s * co * w1 * w1 + s3 * p[K_G] * s - p[K_S5] * w2 - s2p * v * w2
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    return (m22 * f1 - m12 * f2) * inv_det, (m11 * f2 - m12 * f1) * inv_det


@_jit_inline
def current_decay(tau: float, h: float) -> tuple[float, float]:
    """(exp(−h/2τ), exp(−h/τ)): how much of the gap between the current and its command is left
    after half a step and a step of h [s] of the first-order current loop with time constant
    τ [s]; (0, 0) for τ <= 0 (the current follows the command at once).

    They depend only on τ and h, so the vector env computes them when a plant is set, not at
    every step (``exp`` is a C library call, which would keep its loop from vectorizing).
    """
    if tau <= 0.0:
        return 0.0, 0.0
    return math.exp(-(0.5 * h) / tau), math.exp(-h / tau)


@_jit_inline
def rk4(
    p: Coefficients,
    th1: float,
    w1: float,
    th2: float,
    w2: float,
    i0: float,
    i_cmd: float,
    decay_half: float,
    decay_full: float,
    d: float,
    v: float,
    a: float,
    h: float,
) -> tuple[float, float, float, float, float]:
    """One RK4 step of h [s] of x = (θ1, θ̇1, θ2, θ̇2): returns the new x and the current [A].

    The command i_cmd [A] is held (zero-order hold; it must already be saturated) and the
    current follows it from i0 through the first-order loop (``current_decay`` gives
    ``decay_half``, ``decay_full``); the extension moves with constant acceleration a [m/s²]
    over the step from (d m, v m/s).
    """
    hh = 0.5 * h
    # Without a current loop (decays 0) the current is the command from the step's start.
    i_s = i0 if decay_half > 0.0 else i_cmd
    i_h = i_cmd + (i0 - i_cmd) * decay_half
    i_e = i_cmd + (i0 - i_cmd) * decay_full
    dm = d + v * hh + 0.5 * a * hh * hh
    vm = v + a * hh
    de = d + v * h + 0.5 * a * h * h
    ve = v + a * h
    a1, b1 = joint_accelerations(p, th2, w1, w2, i_s, d, v, a)
    w1_2, w2_2 = w1 + hh * a1, w2 + hh * b1
    a2, b2 = joint_accelerations(p, th2 + hh * w2, w1_2, w2_2, i_h, dm, vm, a)
    w1_3, w2_3 = w1 + hh * a2, w2 + hh * b2
    a3, b3 = joint_accelerations(p, th2 + hh * w2_2, w1_3, w2_3, i_h, dm, vm, a)
    w1_4, w2_4 = w1 + h * a3, w2 + h * b3
    a4, b4 = joint_accelerations(p, th2 + h * w2_3, w1_4, w2_4, i_e, de, ve, a)
    return (
        th1 + h / 6.0 * (w1 + 2.0 * w1_2 + 2.0 * w1_3 + w1_4),
        w1 + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        th2 + h / 6.0 * (w2 + 2.0 * w2_2 + 2.0 * w2_3 + w2_4),
        w2 + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
        i_e,
    )


@_jit_inline
def extension_update(p: Coefficients, d: float, v: float, a: float, h: float) -> tuple[float, float]:
    """Extension (d m, ḋ m/s) after a step of h [s] at constant acceleration a [m/s²] from
    (d, v), stopped at the ends of the stroke."""
    d_new = d + v * h + 0.5 * a * h * h
    v_new = v + a * h
    stroke = p[K_STROKE]
    if d_new < 0.0:
        d_new, v_new = 0.0, 0.0
    if d_new > stroke:
        d_new, v_new = stroke, 0.0
    return d_new, v_new


@_jit_inline
def drive(p: Coefficients, d: float, v: float, target: float, h: float) -> float:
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
    vmax = p[K_VMAX]
    amax = p[K_AMAX]
    tgt = min(max(target, 0.0), p[K_STROKE])
    e = tgt - (d + 0.5 * v * h)
    half = 0.5 * amax * h
    v_des = math.sqrt(half * half + 2.0 * amax * abs(e)) - half
    # Reciprocals of the step rather than divisions: the same for every env of a vector env,
    # so computed once per loop, which leaves the plant loop four divisions per RK4 step.
    v_lin = abs(e) * (0.5 / h)
    v_des = v_lin if v_lin < v_des else v_des
    v_des = vmax if v_des > vmax else v_des
    v_des = -v_des if e < 0.0 else v_des
    acc = (v_des - v) * (1.0 / h)
    acc = amax if acc > amax else acc
    acc = -amax if acc < -amax else acc
    return acc


@_jit_inline
def substep(
    p: Coefficients,
    th1: float,
    w1: float,
    th2: float,
    w2: float,
    d: float,
    v: float,
    i0: float,
    u: float,
    target: float,
    decay_half: float,
    decay_full: float,
    h: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    """One physics step of h [s] of one plant: the drive, ``rk4``, the stroke clamp.

    u [A] is the saturated command, ``target`` [m] the extension target. Returns the new
    (θ1, θ̇1, θ2, θ̇2, d, ḋ, d̈, i). Every simulator path runs each plant through this.
    """
    acc = drive(p, d, v, target, h)
    th1, w1, th2, w2, i_e = rk4(p, th1, w1, th2, w2, i0, u, decay_half, decay_full, d, v, acc, h)
    d_new, v_new = extension_update(p, d, v, acc, h)
    return th1, w1, th2, w2, d_new, v_new, acc, i_e


@_jit_inline
def advance_columns(
    c: NDArray[np.float64],
    x: NDArray[np.float64],
    ext: NDArray[np.float64],
    current: NDArray[np.float64],
    i_cmd: NDArray[np.float64],
    d_target: NDArray[np.float64],
    decay: NDArray[np.float64],
    h: float,
    n_sub: int,
    lo: int,
    hi: int,
) -> None:
    """``advance`` for the plants lo <= k < hi, stored one per column, in a loop that LLVM
    vectorizes.

    c (``N_COEFFS``, N), x (4, N), ext (3, N), current (N,) are updated in place; decay
    (2, N) holds each plant's ``current_decay(τ_i, h)``; i_cmd [A] (saturated here) and
    d_target [m] are indexed by k - lo (length hi - lo). Each plant gets exactly the
    operations of ``advance``, hence bit-identical results: SIMD lanes compute IEEE operations
    as the scalar unit does, and no C library call (``rip_env.vecmath``) or exception branch
    (error_model "numpy") breaks the loop. Inlined into the vector env's step
    (``rip_env.core``).
    """
    # A loop from 0 and lo >= 0 let LLVM prove every index non-negative, which removes
    # numba's negative-index wraparound from the addresses; without that it cannot vectorize.
    lo = max(lo, 0)
    for _ in range(n_sub):
        for j in range(hi - lo):
            k = lo + j
            p = coefficients_at(c, k)
            imax = p[K_IMAX]
            u = min(max(i_cmd[j], -imax), imax)
            (x[0, k], x[1, k], x[2, k], x[3, k], ext[0, k], ext[1, k], ext[2, k],
             current[k]) = substep(
                p, x[0, k], x[1, k], x[2, k], x[3, k], ext[0, k], ext[1, k], current[k], u,
                d_target[j], decay[0, k], decay[1, k], h,
            )


def _entry_points(stamp: str) -> tuple[Any, Any, Any, Any, Any]:
    """Build the cached kernels called from Python and from ``rip_env.core`` (``stamp``: the
    sources of the modules they compile in, see ``rip_env.jitcache``)."""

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
        """Joint accelerations (θ̈1, θ̈2) [rad/s²] (``joint_accelerations``).

        ``c`` are the coefficients of ``rip_env.params.kernel_coefficients``; θ2 [rad],
        θ̇1 = w1, θ̇2 = w2 [rad/s], current i [A], extension d [m], ḋ = v [m/s], d̈ = a [m/s²].
        θ1 does not enter the dynamics.
        """
        stamp  # noqa: B018  (part of numba's cache key: rip_env.jitcache)
        return joint_accelerations(coefficients(c), th2, w1, w2, i, d, v, a)

    @_jit
    def energy(c: NDArray[np.float64], th2: float, w1: float, w2: float, d: float) -> float:
        """Mechanical energy in current units [A s² · (rad/s)² = J/kτ]: ½ θ̇ᵀ M θ̇ + σ3 g cos θ2."""
        stamp  # noqa: B018  (part of numba's cache key: rip_env.jitcache)
        s, co = sincos(th2)
        s2 = c[K_S20] + (c[K_S21] + c[K_S22] * d) * d
        s3 = c[K_S30] + c[K_S31] * d
        rr = 0.5 * c[K_L1]
        kin = 0.5 * ((c[K_S1] + s2 * s * s) * w1 * w1 + s2 * w2 * w2) - s3 * rr * co * w1 * w2
        return kin + s3 * c[K_G] * co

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
        """Advance x = [θ1, θ̇1, θ2, θ̇2] in place by one RK4 step of h [s] (``rk4``).

        The current command i_cmd [A] is held (it must already be saturated) and the current
        follows it from i0; the extension moves with constant acceleration a over the step from
        (d, v). Returns the current at the step's end.
        """
        stamp  # noqa: B018  (part of numba's cache key: rip_env.jitcache)
        dh, df = current_decay(c[K_TAU_I], h)
        x[0], x[1], x[2], x[3], i_e = rk4(coefficients(c), x[0], x[1], x[2], x[3], i0, i_cmd, dh, df, d, v, a, h)
        return i_e

    @_jit
    def drive_acceleration(c: NDArray[np.float64], d: float, v: float, target: float, h: float) -> float:
        """``drive`` for the coefficient vector ``c``: acceleration [m/s²] towards ``target`` [m]
        from (d m, v m/s) for a step of h [s]."""
        stamp  # noqa: B018  (part of numba's cache key: rip_env.jitcache)
        return drive(coefficients(c), d, v, target, h)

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
        stamp  # noqa: B018  (part of numba's cache key: rip_env.jitcache)
        p = coefficients(c)
        imax = p[K_IMAX]
        u = min(max(i_cmd, -imax), imax)
        dh, df = current_decay(p[K_TAU_I], h)
        th1, w1, th2, w2, d, v, acc = x[0], x[1], x[2], x[3], ext[0], ext[1], ext[2]
        for _ in range(n_sub):
            th1, w1, th2, w2, d, v, acc, current = substep(
                p, th1, w1, th2, w2, d, v, current, u, d_target, dh, df, h
            )
        x[0], x[1], x[2], x[3] = th1, w1, th2, w2
        ext[0], ext[1], ext[2] = d, v, acc
        return current

    return accelerations, energy, rk4_step, drive_acceleration, advance



accelerations, energy, rk4_step, drive_acceleration, advance = _entry_points(
    source_stamp(params, vecmath)
)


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


def mass_matrix_entries(
    c: NDArray[np.float64], theta2: float, extension: float
) -> tuple[float, float, float]:
    """(M11, M12, M22) of the mass matrix M(θ2, d) in current units [A s²] from the
    coefficient vector ``c`` (``rip_env.params.kernel_coefficients``), θ2 [rad], d [m]: the
    matrix of ``joint_accelerations``."""
    s, co = sincos(theta2)
    s2 = c[K_S20] + (c[K_S21] + c[K_S22] * extension) * extension
    s3 = c[K_S30] + c[K_S31] * extension
    m12 = -s3 * 0.5 * c[K_L1] * co
    return float(c[K_S1] + s2 * s * s), float(m12), float(s2)


def mass_matrix(params: PlantParams, theta2: float, extension: float = 0.0) -> NDArray[np.float64]:
    """M(θ2, d) in current units [A s²], shape (2, 2)."""
    m11, m12, m22 = mass_matrix_entries(kernel_coefficients(params), theta2, extension)
    return np.array([[m11, m12], [m12, m22]])


def impulse_response(
    c: NDArray[np.float64], theta2: float, extension: float, p1: float, p2: float
) -> tuple[float, float]:
    """Jump (Δθ̇1, Δθ̇2) [rad/s] of the joint velocities under the generalized impulses
    (p1, p2) on the arm and pendulum joints, in current units [A s] (a torque impulse
    [N·m·s] divided by kτ): Δθ̇ = M(θ2, d)⁻¹·[p1, p2], the limit of a torque that acts for a
    vanishing time (every other term of the equations of motion is bounded, so it adds
    nothing in that limit). ``c``: ``rip_env.params.kernel_coefficients``; θ2 [rad], d [m].
    """
    m11, m12, m22 = mass_matrix_entries(c, theta2, extension)
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    return (m22 * p1 - m12 * p2) * inv_det, (m11 * p2 - m12 * p1) * inv_det


def mechanical_energy(params: PlantParams, x: NDArray[np.float64], extension: float = 0.0) -> float:
    """Energy in current units for x = [θ1, θ̇1, θ2, θ̇2] at extension d [m] (see ``energy``)."""
    c = kernel_coefficients(params)
    return float(energy(c, float(x[2]), float(x[1]), float(x[3]), float(extension)))
