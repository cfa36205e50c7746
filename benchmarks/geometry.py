#!/usr/bin/env python
"""The default geometry's numbers, printed as markdown (the source of docs/geometry.md).

``python benchmarks/geometry.py`` prints: the physical parameters of ``PlantParams()``, the
derived σ at both ends of the stroke, the J2 and σ3 ratios, the continuous-time LQR gain
designed at the nominal length (Q = diag(1, 1, 100, 1), r = 1, paper section 3), the
extension at which that fixed gain loses linear stability (continuous time, and sampled at
the paper's T = 1 ms with a zero-order hold), and a table of the closed loop's largest real
part over the stroke. Every number is computed here from ``rip_env``; nothing is typed in.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

if __package__ in (None, ""):
    # Run as a script: make the checkout importable (``benchmarks`` is not installed).
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import control  # noqa: E402
import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402
from numpy.typing import NDArray  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from rip_env.linear import linearize  # noqa: E402
from rip_env.params import TABLE1_SIGMA, PlantParams, pendulum_mass, pivot_radius, sigma  # noqa: E402

Q = np.diag([1.0, 1.0, 100.0, 1.0])
R = np.array([[1.0]])
T_SAMPLE = 1e-3  # the paper's sampling period [s]


def nominal_gain(p: PlantParams) -> NDArray[np.float64]:
    """F (1, 4) of u = -F x, continuous LQR on (9)-(10) at d = 0."""
    a, b = linearize(p, 0.0)
    k, _, _ = control.lqr(a, b, Q, R)
    return np.asarray(k)


def max_real_part(p: PlantParams, gain: NDArray[np.float64], d: float) -> float:
    """Largest real part [1/s] of eig(A(d) - B(d) F)."""
    a, b = linearize(p, d)
    return float(np.max(np.linalg.eigvals(a - b @ gain).real))


def sampled_radius(p: PlantParams, gain: NDArray[np.float64], d: float, h: float = T_SAMPLE) -> float:
    """Spectral radius of the ZOH-sampled loop x(k+1) = (Φ - Γ F) x(k) at period h [s]."""
    a, b = linearize(p, d)
    n = a.shape[0]
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n:] = a * h, b * h
    e = scipy.linalg.expm(block)
    phi, gam = e[:n, :n], e[:n, n:]
    return float(np.max(np.abs(np.linalg.eigvals(phi - gam @ gain))))


def open_loop_pole(p: PlantParams, d: float) -> float:
    """The unstable open-loop pole [1/s] of the upright pendulum at extension d."""
    a, _ = linearize(p, d)
    return float(np.max(np.linalg.eigvals(a).real))


def critical_extension(p: PlantParams, gain: NDArray[np.float64]) -> tuple[float, float]:
    """Extensions [m] where the fixed gain loses stability: continuous time, sampled at 1 ms."""
    grid = np.linspace(0.0, p.stroke, 121)
    results = []
    for margin in (lambda d: max_real_part(p, gain, d), lambda d: sampled_radius(p, gain, d) - 1.0):
        values = np.array([margin(d) for d in grid])
        unstable = np.nonzero(values > 0)[0]
        if unstable.size == 0:
            results.append(float("nan"))
            continue
        j = int(unstable[0])
        results.append(brentq(margin, grid[j - 1], grid[j], xtol=1e-10) if j > 0 else 0.0)
    return results[0], results[1]


def report(p: PlantParams | None = None) -> str:
    """The markdown report for plant ``p`` (default ``PlantParams()``)."""
    p = p or PlantParams()
    s0, s1 = sigma(p, 0.0), sigma(p, p.stroke)
    gain = nominal_gain(p)
    d_c, d_s = critical_extension(p, gain)
    kt = p.torque_constant
    lines = [
        "## Physical parameters (`PlantParams()`)",
        "",
        "| quantity | symbol | value | unit |",
        "|---|---|---|---|",
        f"| torque constant | kτ | {kt:.4g} | N·m/A |",
        f"| arm length (pivot at l1/2) | l1 | {p.arm_length:.4g} | m |",
        f"| pivot radius | R = l1/2 | {pivot_radius(p):.5g} | m |",
        f"| arm + hub + rotor inertia (without pendulum) | I_arm | {p.arm_inertia:.6g} | kg m² |",
        f"| base link mass | mb | {p.base_mass:.4g} | kg |",
        f"| base link CoM from pivot | ab | {p.base_com:.4g} | m |",
        f"| base link inertia about its CoM | Ib | {p.base_inertia:.4g} | kg m² |",
        f"| extension mass | me | {p.extension_mass:.4g} | kg |",
        f"| extension CoM from pivot at d = 0 | ae | {p.extension_com:.4g} | m |",
        f"| extension inertia about its CoM | Ie | {p.extension_inertia:.4g} | kg m² |",
        f"| pendulum mass | m2 = mb + me | {pendulum_mass(p):.4g} | kg |",
        f"| stroke | d ∈ [0, stroke] | {p.stroke:.4g} | m |",
        f"| drive speed / acceleration limit | | {p.extension_speed_max:.4g} / {p.extension_accel_max:.4g} | m/s, m/s² |",
        f"| viscous friction arm / pendulum | b1 / b2 | {p.arm_viscous:.4g} / {p.pendulum_viscous:.4g} | N·m·s/rad |",
        f"| Coulomb friction arm | d1 | {p.arm_coulomb:.4g} | N·m |",
        f"| current limit | i_max | {p.current_max:.4g} | A |",
        f"| gravity | g | {p.gravity:.4g} | m/s² |",
        "",
        "## σ over the stroke (current units)",
        "",
        "| | σ1 [A s²] | σ2 [A s²] | σ3 [A s²/m] | σ4 [A s] | σ5 [A s] | σ6 [A] |",
        "|---|---|---|---|---|---|---|",
        "| Table 1 | " + " | ".join(f"{v:.6g}" for v in TABLE1_SIGMA) + " |",
        "| d = 0 | " + " | ".join(f"{v:.6g}" for v in s0) + " |",
        f"| d = {p.stroke:g} m | " + " | ".join(f"{v:.6g}" for v in s1) + " |",
        "",
        f"- max |σ(0) − Table 1| = {np.max(np.abs(s0 - np.array(TABLE1_SIGMA))):.2e}",
        f"- J2(stroke)/J2(0) = σ2 ratio = **{s1[1] / s0[1]:.3f}**; "
        f"J2(0) = {s0[1] * kt:.5g} kg m², J2(stroke) = {s1[1] * kt:.5g} kg m²",
        f"- σ3(stroke)/σ3(0) = **{s1[2] / s0[2]:.3f}** "
        f"(pendulum CoM {s0[2] * kt / pendulum_mass(p):.4g} m → {s1[2] * kt / pendulum_mass(p):.4g} m from the pivot)",
        "",
        "## Nominal LQR gain and where it fails",
        "",
        f"Continuous LQR at d = 0, Q = diag(1, 1, 100, 1), r = 1 (u = −F x): "
        f"F = [{', '.join(f'{v:.4f}' for v in gain.ravel())}] (paper Table 2: [−0.98, −1.5, 35.9, 6.61]).",
        "",
        f"- continuous-time closed loop loses stability at **d = {d_c:.4f} m** "
        f"({100 * d_c / p.stroke:.1f} % of the stroke; σ2 ratio {sigma(p, d_c)[1] / s0[1]:.3f}, "
        f"σ3 ratio {sigma(p, d_c)[2] / s0[2]:.3f})",
        f"- sampled at T = {T_SAMPLE * 1e3:g} ms with ZOH: at d = {d_s:.4f} m",
        "",
        "| d [m] | σ2 [A s²] | σ3 [A s²/m] | open-loop pole [1/s] | max Re eig(A − BF) [1/s] | ρ(Φ − ΓF) at 1 ms |",
        "|---|---|---|---|---|---|",
    ]
    for d in np.linspace(0.0, p.stroke, 13):
        s = sigma(p, d)
        lines.append(
            f"| {d:.2f} | {s[1]:.4f} | {s[2]:.4f} | {open_loop_pole(p, d):.3f} | "
            f"{max_real_part(p, gain, d):+.4f} | {sampled_radius(p, gain, d):.6f} |"
        )
    return "\n".join(lines)


def main() -> None:
    print(report())


if __name__ == "__main__":
    main()
