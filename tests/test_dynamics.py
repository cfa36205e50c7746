"""Integrator, energy and actuator checks of the physics core ``rip_env.dynamics``.

The references are independent of the kernel's own bookkeeping: conservation of the
mechanical energy, the power balance of NOTES.md (dE/dt = i·θ̇1 - σ4θ̇1² - σ5θ̇2² - σ6|θ̇1|),
the work of the extension drive derived from the Lagrangian with d as a coordinate
(closed form checked symbolically in tests/test_sympy_derivation.py), scipy's DOP853, and
closed-form actuator responses.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rip_env.dynamics import (
    accelerations,
    advance,
    drive_acceleration,
    energy,
    forward_dynamics,
    mass_matrix,
    mechanical_energy,
    rk4_step,
)
from rip_env.params import PlantParams, kernel_coefficients, pivot_radius, sigma

H = 1e-3  # the paper's sampling period and the default physics step [s]
FRICTIONLESS = PlantParams().replace(arm_viscous=0.0, pendulum_viscous=0.0, arm_coulomb=0.0)


def _energy_scale(c: np.ndarray, x: np.ndarray, d: float) -> float:
    """Energy scale for relative drift: σ3·g (the potential's amplitude) + initial kinetic."""
    e_kin = energy(c, x[2], x[1], x[3], d) - energy(c, x[2], 0.0, 0.0, d)
    s3 = sigma(FRICTIONLESS, d)[2]
    return s3 * FRICTIONLESS.gravity + abs(e_kin)


# --------------------------------------------------------------------------- energy


@pytest.mark.parametrize("extension", [0.0, 0.3, 0.6])
@pytest.mark.parametrize(
    "x0",
    [
        (0.0, 0.0, 0.2, 0.0),  # small swing off upright
        (0.0, 2.0, 0.5, -3.0),  # large swing through the bottom, arm spinning
        (0.0, 0.0, math.pi - 0.3, 0.0),  # small oscillation about hanging
        (0.0, -4.0, 1.0, 6.0),  # fast: pendulum loops over the top, |θ̇| up to 19 rad/s
    ],
)
def test_frictionless_energy_drift_below_1e_8(x0: tuple[float, ...], extension: float) -> None:
    c = kernel_coefficients(FRICTIONLESS)
    x = np.array(x0, dtype=float)
    ext = np.array([extension, 0.0, 0.0])
    e0 = energy(c, x[2], x[1], x[3], extension)
    scale = _energy_scale(c, x, extension)
    worst = 0.0
    for _ in range(100):  # 100 × 100 steps = 10 s at 1 ms
        advance(c, x, ext, 0.0, 0.0, extension, H, 100)
        worst = max(worst, abs(energy(c, x[2], x[1], x[3], ext[0]) - e0) / scale)
    print(f"drift {x0} at {extension} m: {worst:.3e}")
    assert ext[0] == extension and ext[1] == 0.0
    assert worst < 1e-8, f"relative energy drift {worst:.3e}"


def _drift(h: float, x0: tuple[float, ...], extension: float, seconds: float = 10.0) -> float:
    c = kernel_coefficients(FRICTIONLESS)
    x, ext = np.array(x0, dtype=float), np.array([extension, 0.0, 0.0])
    e0 = energy(c, x[2], x[1], x[3], extension)
    scale = _energy_scale(c, x, extension)
    worst = 0.0
    for _ in range(100):
        advance(c, x, ext, 0.0, 0.0, extension, h, int(round(seconds / 100 / h)))
        worst = max(worst, abs(energy(c, x[2], x[1], x[3], extension) - e0) / scale)
    return worst


def test_energy_drift_is_rk4_truncation_error() -> None:
    """The residual drift is the integrator's, not the model's: it falls as h⁴.

    Stress case: fast loops at full extension (|θ̇| reaches 24 rad/s), where 1 ms gives
    1.1e-8 (just above the bound that the moderate cases meet with 40× margin). Halving the
    step must divide the drift by about 2⁴ = 16; a model whose energy is not conserved would
    leave a floor. This also shows the drift check can fail (2 ms gives ~2e-7)."""
    x0 = (0.0, -6.0, 1.0, 9.0)
    d2, d1 = _drift(2e-3, x0, 0.6), _drift(1e-3, x0, 0.6)
    assert d2 > 1e-8
    assert 12.0 < d2 / d1 < 20.0, f"drift ratio {d2 / d1:.2f} for h = 2 ms → 1 ms"


def _full_energy(p: PlantParams, c: np.ndarray, x: np.ndarray, d: float, v: float) -> float:
    """T + V with the extension's own motion: the kernel's energy (ḋ = 0) plus
    (me/kτ)(½ḋ² - R sin θ2 θ̇1 ḋ)  [current units]."""
    me_kt = p.extension_mass / p.torque_constant
    extra = me_kt * (0.5 * v * v - pivot_radius(p) * math.sin(x[2]) * x[1] * v)
    return energy(c, x[2], x[1], x[3], d) + extra


def _drive_force(p: PlantParams, x: np.ndarray, a1: float, d: float, acc: float) -> float:
    """Force along the extension that realizes d(t), divided by kτ [A/m]:
    Q_d = (me/kτ)(d̈ - R sin θ2 θ̈1 + g cos θ2 - (ae + d)(sin²θ2 θ̇1² + θ̇2²))."""
    s, co = math.sin(x[2]), math.cos(x[2])
    me_kt = p.extension_mass / p.torque_constant
    radial = (p.extension_com + d) * (s * s * x[1] ** 2 + x[3] ** 2)
    return me_kt * (acc - pivot_radius(p) * s * a1 + p.gravity * co - radial)


def _dissipation(p: PlantParams, x: np.ndarray) -> float:
    s = sigma(p, 0.0)
    return s[3] * x[1] ** 2 + s[4] * x[3] ** 2 + s[5] * abs(x[1])


def test_power_balance_pointwise_at_random_states() -> None:
    """d/dt of E along the vector field (central difference, ε = 1e-6 s) equals
    i θ̇1 - friction (+ Q_d ḋ for the full energy when the extension moves)."""
    p = PlantParams()
    c = kernel_coefficients(p)
    rng = np.random.default_rng(7)
    eps = 1e-6
    worst = 0.0
    for _ in range(300):
        x = np.array([0.0, *rng.uniform(-8, 8, 1), *rng.uniform(-np.pi, np.pi, 1), *rng.uniform(-8, 8, 1)])
        i = rng.uniform(-10, 10)
        d, v, acc = rng.uniform(0, 0.6), rng.uniform(-0.2, 0.2), rng.uniform(-1, 1)
        a1, a2 = accelerations(c, x[2], x[1], x[3], i, d, v, acc)
        f = np.array([x[1], a1, x[3], a2])
        # Along the flow, d moves with (v, acc) too.
        xp, xm = x + eps * f, x - eps * f
        dp, dm = d + eps * v + 0.5 * acc * eps**2, d - eps * v + 0.5 * acc * eps**2
        de_dt = (_full_energy(p, c, xp, dp, v + eps * acc) - _full_energy(p, c, xm, dm, v - eps * acc)) / (2 * eps)
        power = i * x[1] - _dissipation(p, x) + _drive_force(p, x, a1, d, acc) * v
        scale = abs(i * x[1]) + _dissipation(p, x) + abs(_drive_force(p, x, a1, d, acc) * v) + 1.0
        worst = max(worst, abs(de_dt - power) / scale)
    print(f"pointwise power balance: max relative mismatch {worst:.3e}")
    assert worst < 1e-7, f"max relative power mismatch {worst:.3e}"


def _simulate_power(
    p: PlantParams,
    x0: tuple[float, ...],
    current: Callable[[float], float],
    target: Callable[[float], float],
    seconds: float,
    d0: float = 0.0,
) -> dict[str, float]:
    """Step the plant with ``advance`` (one physics step per call, the command held over it)
    and integrate every power term along the way.

    ∫ i θ̇1 dt is exact per step (i is held, so it is i·Δθ1); the friction and drive powers use
    the trapezoid rule per step, with the step's constant extension acceleration.
    """
    c = kernel_coefficients(p)
    x = np.array(x0, dtype=float)
    ext = np.array([d0, 0.0, 0.0])
    e_fix0 = energy(c, x[2], x[1], x[3], ext[0])
    e_full0 = _full_energy(p, c, x, ext[0], ext[1])
    w_in = w_fric = w_drive = 0.0
    n = int(round(seconds / H))
    for k in range(n):
        t = k * H
        i = current(t)
        x_prev, d_prev, v_prev = x.copy(), ext[0], ext[1]
        advance(c, x, ext, 0.0, i, target(t), H, 1)
        acc = ext[2]
        a1_prev = accelerations(c, x_prev[2], x_prev[1], x_prev[3], i, d_prev, v_prev, acc)[0]
        a1_now = accelerations(c, x[2], x[1], x[3], i, ext[0], ext[1], acc)[0]
        w_in += i * (x[0] - x_prev[0])
        w_fric += 0.5 * H * (_dissipation(p, x_prev) + _dissipation(p, x))
        w_drive += 0.5 * H * (
            _drive_force(p, x_prev, a1_prev, d_prev, acc) * v_prev
            + _drive_force(p, x, a1_now, ext[0], acc) * ext[1]
        )
    return {
        "dE_fixed": energy(c, x[2], x[1], x[3], ext[0]) - e_fix0,
        "dE_full": _full_energy(p, c, x, ext[0], ext[1]) - e_full0,
        "w_in": w_in,
        "w_fric": w_fric,
        "w_drive": w_drive,
        "scale": abs(w_in) + w_fric + abs(w_drive),
    }


@pytest.mark.parametrize(
    "current",
    [lambda t: 1.5, lambda t: 4.0 * math.sin(2 * math.pi * 1.3 * t)],
    ids=["constant", "sinusoid"],
)
@pytest.mark.parametrize("extension", [0.0, 0.45])
def test_power_balance_with_friction_and_input(current: Callable[[float], float], extension: float) -> None:
    """E(T) - E(0) = ∫(i θ̇1 - σ4θ̇1² - σ5θ̇2² - σ6|θ̇1|) dt within 1e-5 of the work scale
    over 5 s (trapezoid error for the friction power at 1 ms is ~1e-7 of it)."""
    r = _simulate_power(PlantParams(), (0.0, 0.5, 2.0, -1.0), current, lambda t: extension, 5.0, extension)
    assert r["w_drive"] == 0.0
    mismatch = abs(r["dE_fixed"] - (r["w_in"] - r["w_fric"])) / r["scale"]
    print(f"power balance ({extension} m): relative mismatch {mismatch:.3e}")
    assert r["w_fric"] > 0.05 * r["scale"]  # friction really matters in this run
    assert mismatch < 1e-5, f"relative mismatch {mismatch:.3e}"


def test_power_balance_with_moving_extension_needs_the_drive_work() -> None:
    """Extension driven 0 → 0.6 → 0.1 m: the full energy balances only with the drive's
    work ∫Q_d ḋ dt; the fixed-extension balance misses by orders of magnitude more."""
    p = PlantParams()

    def target(t: float) -> float:
        return 0.6 if t < 3.5 else 0.1

    # Swinging about the hanging position, so extending lowers the extension's mass in gravity.
    r = _simulate_power(p, (0.0, 0.5, math.pi - 0.8, 0.0), lambda t: 2.0 * math.sin(3.0 * t), target, 6.0)
    print(f"moving extension: mismatch with drive work {r['dE_full'] - (r['w_in'] - r['w_fric'] + r['w_drive']):.3e}, "
          f"without {r['dE_fixed'] - (r['w_in'] - r['w_fric']):.3e}, work scale {r['scale']:.3e}")
    with_drive = abs(r["dE_full"] - (r["w_in"] - r["w_fric"] + r["w_drive"])) / r["scale"]
    without = abs(r["dE_fixed"] - (r["w_in"] - r["w_fric"])) / r["scale"]
    assert with_drive < 1e-5, f"relative mismatch with the drive's work {with_drive:.3e}"
    assert without > 1e3 * with_drive and without > 1e-2, f"no-drive mismatch only {without:.3e}"


# --------------------------------------------------------------------------- integrator


def test_rk4_with_zoh_matches_dop853() -> None:
    """1 s of RK4 at 1 ms with a held current equals scipy's DOP853 (rtol 1e-12) on the
    same held-input ODE within 1e-8 rad; error ∝ h⁴ is far below that."""
    p = PlantParams()
    c = kernel_coefficients(p)
    x0 = np.array([0.0, 1.0, 0.6, -2.0])
    i_cmd, d, v, acc = 2.0, 0.2, 0.1, 0.0

    def rhs(t: float, y: np.ndarray) -> list[float]:
        a1, a2 = accelerations(c, y[2], y[1], y[3], i_cmd, d + v * t, v, acc)
        return [y[1], a1, y[3], a2]

    ref = solve_ivp(rhs, (0.0, 1.0), x0, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    x = x0.copy()
    for k in range(1000):
        rk4_step(c, x, i_cmd, i_cmd, d + v * k * H, v, acc, H)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-8)


def test_first_order_current_loop_follows_the_exponential() -> None:
    """τ > 0: the returned current is i_cmd(1 - e^(-t/τ)) and the trajectory equals DOP853
    driven by that exponential current."""
    tau = 0.02
    p = PlantParams().replace(current_time_constant=tau)
    c = kernel_coefficients(p)
    # θ̇1 starts and stays positive so that the Coulomb term sgn(θ̇1) is smooth along the way
    # (at θ̇1 = 0 the two integrators would resolve the switch differently).
    x0 = np.array([0.0, 1.0, 0.3, 0.0])
    x = x0.copy()
    ext = np.zeros(3)
    current, i_cmd = 0.0, 3.0
    for k in range(1, 201):
        current = advance(c, x, ext, current, i_cmd, 0.0, H, 1)
        assert current == pytest.approx(i_cmd * (1.0 - math.exp(-k * H / tau)), rel=1e-12, abs=1e-14)

    def rhs(t: float, y: np.ndarray) -> list[float]:
        i = i_cmd * (1.0 - math.exp(-t / tau))
        a1, a2 = accelerations(c, y[2], y[1], y[3], i, 0.0, 0.0, 0.0)
        return [y[1], a1, y[3], a2]

    ref = solve_ivp(rhs, (0.0, 0.2), x0, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-8)


@pytest.mark.parametrize("command, held", [(50.0, 10.0), (-1e6, -10.0), (10.0, 10.0), (-3.0, -3.0)])
def test_current_saturates_at_i_max(command: float, held: float) -> None:
    """A command beyond ±i_max behaves exactly like ±i_max (same trajectory, same current)."""
    c = kernel_coefficients(PlantParams())
    xa, xb = np.array([0.0, 0.0, 0.1, 0.0]), np.array([0.0, 0.0, 0.1, 0.0])
    ea, eb = np.zeros(3), np.zeros(3)
    ia = advance(c, xa, ea, 0.0, command, 0.0, H, 50)
    ib = advance(c, xb, eb, 0.0, held, 0.0, H, 50)
    assert ia == held and ib == held
    np.testing.assert_array_equal(xa, xb)


# --------------------------------------------------------------------------- extension drive


@pytest.mark.parametrize(
    "d0, target, reached",
    [(0.0, 0.5, 0.5), (0.6, 0.1, 0.1), (0.2, 0.25, 0.25), (0.1, 5.0, 0.6), (0.3, -1.0, 0.0)],
)
def test_drive_respects_limits_and_reaches_target(d0: float, target: float, reached: float) -> None:
    """|ḋ| ≤ v_max, |d̈| ≤ a_max at every step, no overshoot, and the drive settles at the
    (stroke-clipped) target by the time-optimal bound + 0.1 s, then stays there at rest."""
    p = PlantParams()
    c = kernel_coefficients(p)
    x, ext = np.zeros(4), np.array([d0, 0.0, 0.0])
    dist = abs(reached - d0)
    v, a = p.extension_speed_max, p.extension_accel_max
    t_opt = dist / v + v / a if dist > v * v / a else 2.0 * math.sqrt(dist / a)
    n = int((t_opt + 0.1) / H)
    lo, hi = min(d0, reached), max(d0, reached)
    for _ in range(n):
        advance(c, x, ext, 0.0, 0.0, target, H, 1)
        assert abs(ext[1]) <= v * (1 + 1e-12) and abs(ext[2]) <= a * (1 + 1e-12)
        assert lo - 1e-12 <= ext[0] <= hi + 1e-12
    assert ext[0] == pytest.approx(reached, abs=1e-9) and abs(ext[1]) < 1e-9
    advance(c, x, ext, 0.0, 0.0, target, H, 1000)
    assert ext[0] == pytest.approx(reached, abs=1e-12) and ext[1] == 0.0 and ext[2] == 0.0


def test_drive_is_not_faster_than_its_limits_allow() -> None:
    """0 → 0.5 m cannot be done before the time-optimal 2.7 s (0.2 s ramps at 1 m/s²)."""
    c = kernel_coefficients(PlantParams())
    x, ext = np.zeros(4), np.zeros(3)
    advance(c, x, ext, 0.0, 0.0, 0.5, H, 2650)
    assert ext[0] < 0.5 - 1e-4


def test_drive_acceleration_reverses_a_moving_extension() -> None:
    """Moving out at full speed with the target behind: full braking."""
    c = kernel_coefficients(PlantParams())
    assert drive_acceleration(c, 0.3, 0.2, 0.1, H) == -PlantParams().extension_accel_max


# --------------------------------------------------------------------------- compiled paths


def test_compiled_kernels_equal_python_reference() -> None:
    """numba (fastmath off) and the uncompiled ``py_func`` agree to 1e-14 relative."""
    p = PlantParams().replace(current_time_constant=0.01)
    c = kernel_coefficients(p)
    rng = np.random.default_rng(11)
    for _ in range(50):
        th2, w1, w2 = rng.uniform(-3, 3), rng.uniform(-8, 8), rng.uniform(-8, 8)
        i, d, v, a = rng.uniform(-10, 10), rng.uniform(0, 0.6), rng.uniform(-0.2, 0.2), rng.uniform(-1, 1)
        np.testing.assert_allclose(
            accelerations(c, th2, w1, w2, i, d, v, a),
            accelerations.py_func(c, th2, w1, w2, i, d, v, a), rtol=1e-14, atol=1e-14,
        )
        assert energy(c, th2, w1, w2, d) == pytest.approx(energy.py_func(c, th2, w1, w2, d), rel=1e-14)
        tg = rng.uniform(0, 0.6)
        assert drive_acceleration(c, d, v, tg, H) == pytest.approx(
            drive_acceleration.py_func(c, d, v, tg, H), rel=1e-14, abs=1e-14
        )
        x0 = np.array([0.0, w1, th2, w2])
        xa, xb = x0.copy(), x0.copy()
        ia = rk4_step(c, xa, 0.5, i, d, v, a, H)
        ib = rk4_step.py_func(c, xb, 0.5, i, d, v, a, H)
        np.testing.assert_allclose(xa, xb, rtol=1e-14, atol=1e-14)
        assert ia == pytest.approx(ib, rel=1e-14)
    x0, e0 = np.array([0.0, 1.0, 0.4, -1.0]), np.array([0.1, 0.0, 0.0])
    xa, xb, ea, eb = x0.copy(), x0.copy(), e0.copy(), e0.copy()
    ia = advance(c, xa, ea, 0.0, 3.0, 0.5, H, 500)
    ib = advance.py_func(c, xb, eb, 0.0, 3.0, 0.5, H, 500)
    np.testing.assert_allclose(xa, xb, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ea, eb, rtol=1e-12, atol=1e-12)
    assert ia == pytest.approx(ib, rel=1e-14)


def test_convenience_wrappers_agree_with_kernels() -> None:
    p = PlantParams()
    c = kernel_coefficients(p)
    x = np.array([0.1, 0.5, 0.3, -0.7])
    a1, a2 = accelerations(c, 0.3, 0.5, -0.7, 1.2, 0.2, 0.1, 0.5)
    np.testing.assert_array_equal(forward_dynamics(p, x, 1.2, 0.2, 0.1, 0.5), [0.5, a1, -0.7, a2])
    m = mass_matrix(p, 0.3, 0.2)
    kin = 0.5 * x[[1, 3]] @ m @ x[[1, 3]]
    pot = sigma(p, 0.2)[2] * p.gravity * math.cos(0.3)
    assert mechanical_energy(p, x, 0.2) == pytest.approx(kin + pot, rel=1e-14)
