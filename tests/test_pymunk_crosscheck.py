"""Cross-check against another engine: pymunk simulates the pendulum with the arm held.

With the arm held the pivot is fixed and the pendulum (base link + sliding extension) swings
in the vertical plane, which pymunk (2-D rigid bodies, iterative impulse solver) can model
without any of our equations:

* base link: a dynamic body of mass mb and moment Ib, its CoM at ab from the pivot, pinned to
  the static world at the pivot (``PivotJoint``);
* extension: a dynamic body of mass me and moment Ie, kept on the base's long axis
  (``GrooveJoint``) and at the base's angle (``GearJoint``, ratio 1); its CoM's distance
  from the pivot is prescribed as ae + d(t) by a ``PinJoint`` whose ``distance`` is updated
  before every substep;
* gravity (0, -g); pendulum joint friction as a torque -b2·θ̇2 on the base each substep.

The plant side is ``rip_env.dynamics.advance`` itself (drive included) on a plant whose arm
inertia is 1e9 kg m² and whose current is zero, so that θ̈1 ≈ 0 (|θ̇1| stays below 1e-9
rad/s): the arm is held without writing a second copy of the equations. pymunk then follows
the extension trajectory d(t) that the plant's drive produced, exactly (piecewise constant
acceleration per 1 ms step, evaluated at every pymunk substep).

Tolerance. All joints have ``error_bias = 0`` so that every constraint error is removed
within one substep (pymunk's default bias leaves the pin joint lagging by ~0.1 rad here).
pymunk integrates with semi-implicit Euler, first order in its step; with 50 solver
iterations the constraints converge and that discretization is the only error left: at
0.1 ms the θ2 difference over 5 s is ≤ 2.3e-4 rad, it halves when the step halves, and the
Richardson extrapolation 2·θ(h/2) − θ(h) agrees with the plant to ~1e-7 rad. The bound is
therefore 1e-3 rad at 0.1 ms (4× the largest measured error) and 1e-5 rad for the
extrapolation; dropping the moving-extension terms h from the plant moves θ2 by 0.4-1.6 rad
away from pymunk.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

pymunk = pytest.importorskip("pymunk")

from rip_env.dynamics import advance, rk4_step  # noqa: E402
from rip_env.params import PlantParams, kernel_coefficients  # noqa: E402

H = 1e-3  # plant physics step [s]
SECONDS = 5.0
TOL_RAD = 1e-3  # pymunk at 0.1 ms vs the plant (see module docstring)
TOL_EXTRAPOLATED_RAD = 1e-5  # Richardson-extrapolated pymunk vs the plant


def _held_arm(p: PlantParams) -> PlantParams:
    return p.replace(arm_inertia=1e9, arm_viscous=0.0, arm_coulomb=0.0)


def plant_trajectory(
    p: PlantParams, theta2: float, rate2: float, target: Callable[[float], float], *, with_h: bool = True
) -> tuple[np.ndarray, np.ndarray, float]:
    """θ2 at every 1 ms step [rad], the extension's (d, ḋ, d̈) over each step, and max |θ̇1|.

    ``with_h=False`` replays the same d(t) with ḋ = d̈ = 0 handed to the kernel, i.e. the
    plant without the moving-extension terms h (σ2(d), σ3(d) still follow d).
    """
    c = kernel_coefficients(_held_arm(p))
    x = np.array([0.0, 0.0, theta2, rate2])
    ext = np.zeros(3)
    n = int(round(SECONDS / H))
    th = np.empty(n + 1)
    th[0] = theta2
    steps = np.empty((n, 3))
    w1 = 0.0
    for k in range(n):
        d, v = ext[0], ext[1]
        before = x.copy()
        advance(c, x, ext, 0.0, 0.0, target(k * H), H, 1)
        steps[k] = (d, v, ext[2])
        if not with_h:
            x[:] = before
            rk4_step(c, x, 0.0, 0.0, d, 0.0, 0.0, H)
        th[k + 1] = x[2]
        w1 = max(w1, abs(x[1]))
    return th, steps, w1


def pymunk_trajectory(
    p: PlantParams, theta2: float, rate2: float, steps: np.ndarray, substeps: int
) -> np.ndarray:
    """θ2 [rad] at every 1 ms from pymunk, the extension following ``steps`` (d, ḋ, d̈)."""
    dt = H / substeps
    space = pymunk.Space()
    space.gravity = (0.0, -p.gravity)
    space.iterations = 50
    # Long axis u = (-sin θ2, cos θ2) in the swing plane (x along the arm's travel, y up);
    # a pymunk body at angle θ2 maps its local +y onto u, so body angle = θ2.
    u = np.array([-math.sin(theta2), math.cos(theta2)])
    normal = np.array([-math.cos(theta2), -math.sin(theta2)])  # du/dθ2
    s0, v0 = p.extension_com + steps[0, 0], steps[0, 1]
    base = pymunk.Body(p.base_mass, p.base_inertia)
    base.position = tuple(p.base_com * u)
    base.velocity = tuple(p.base_com * rate2 * normal)
    ext = pymunk.Body(p.extension_mass, p.extension_inertia)
    ext.position = tuple(s0 * u)
    ext.velocity = tuple(s0 * rate2 * normal + v0 * u)
    for body in (base, ext):
        body.angle = theta2
        body.angular_velocity = rate2
    pivot = pymunk.PivotJoint(space.static_body, base, (0.0, 0.0), (0.0, -p.base_com))
    groove = pymunk.GrooveJoint(base, ext, (0.0, -p.base_com - 1.0), (0.0, -p.base_com + 2.0), (0.0, 0.0))
    gear = pymunk.GearJoint(base, ext, 0.0, 1.0)
    pin = pymunk.PinJoint(space.static_body, ext, (0.0, 0.0), (0.0, 0.0))
    for joint in (pivot, groove, gear, pin):
        joint.error_bias = 0.0  # remove each constraint error within one substep
    space.add(base, ext, pivot, groove, gear, pin)
    th = np.empty(steps.shape[0] + 1)
    th[0] = theta2
    for k, (d, v, a) in enumerate(steps):
        for j in range(substeps):
            tau = (j + 1) * dt  # the distance the pin must reach at the end of this substep
            pin.distance = p.extension_com + d + v * tau + 0.5 * a * tau * tau
            base.torque = -p.pendulum_viscous * base.angular_velocity
            space.step(dt)
        th[k + 1] = base.angle
    return th


def _out_and_back(t: float) -> float:
    return 0.6 if t < 3.2 else 0.05


def _sinusoid(t: float) -> float:
    return 0.3 + 0.25 * math.sin(2.0 * math.pi * t / 1.5)


SCENARIOS = {
    # large swing about hanging, extension driven out to the stroke's end and back
    "out_and_back": (math.pi - 1.2, 0.0, _out_and_back),
    # moderate swing with initial speed, extension oscillating as fast as the drive allows
    "sinusoid": (math.pi - 0.5, 3.0, _sinusoid),
}


Runs = dict[tuple[str, float], dict[str, np.ndarray]]


@pytest.fixture(scope="module")
def runs() -> Runs:
    """Every scenario with and without pendulum friction: plant, plant without h, and pymunk
    at 0.1 ms and 0.05 ms."""
    out: Runs = {}
    for name, (th0, w0, target) in SCENARIOS.items():
        for b2 in (0.0, PlantParams().pendulum_viscous):
            p = PlantParams().replace(pendulum_viscous=b2)
            ref, steps, w1 = plant_trajectory(p, th0, w0, target)
            no_h, _, _ = plant_trajectory(p, th0, w0, target, with_h=False)
            out[(name, b2)] = {
                "ref": ref,
                "no_h": no_h,
                "steps": steps,
                "w1": np.array(w1),
                "pm10": pymunk_trajectory(p, th0, w0, steps, 10),
                "pm20": pymunk_trajectory(p, th0, w0, steps, 20),
            }
    return out


CASES = [(name, b2) for name in SCENARIOS for b2 in (0.0, PlantParams().pendulum_viscous)]


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-b2={b}" for n, b in CASES])
def test_scenario_really_moves_the_extension_and_holds_the_arm(runs: Runs, case: tuple[str, float]) -> None:
    r = runs[case]
    steps = r["steps"]
    assert np.ptp(steps[:, 0]) > 0.3  # metres of travel
    assert np.max(np.abs(steps[:, 1])) == pytest.approx(PlantParams().extension_speed_max)
    assert r["w1"] < 1e-9


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-b2={b}" for n, b in CASES])
def test_pymunk_follows_the_plant(runs: Runs, case: tuple[str, float]) -> None:
    r = runs[case]
    err = np.max(np.abs(r["pm10"] - r["ref"]))
    print(f"{case}: max |θ2 pymunk(0.1 ms) - plant| = {err:.3e} rad")
    assert err < TOL_RAD


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-b2={b}" for n, b in CASES])
def test_pymunk_error_is_its_first_order_discretization(runs: Runs, case: tuple[str, float]) -> None:
    """Halving pymunk's step halves the difference, and the extrapolation removes it: the
    residual is pymunk's Euler error, not a difference between the models."""
    r = runs[case]
    e10 = np.max(np.abs(r["pm10"] - r["ref"]))
    e20 = np.max(np.abs(r["pm20"] - r["ref"]))
    extrapolated = np.max(np.abs(2.0 * r["pm20"] - r["pm10"] - r["ref"]))
    print(f"{case}: error ratio {e10 / e20:.3f}, extrapolated {extrapolated:.3e} rad")
    assert 1.8 < e10 / e20 < 2.2
    assert extrapolated < TOL_EXTRAPOLATED_RAD


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-b2={b}" for n, b in CASES])
def test_crosscheck_detects_missing_extension_terms(runs: Runs, case: tuple[str, float]) -> None:
    """Without h the plant leaves pymunk by far more than the tolerance."""
    r = runs[case]
    gap = np.max(np.abs(r["pm10"] - r["no_h"]))
    print(f"{case}: max |θ2 pymunk - plant without h| = {gap:.3f} rad")
    assert gap > 100 * TOL_RAD
