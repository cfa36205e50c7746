"""Physical parameters of the extensible rotary pendulum and the basic parameter σ.

The plant is the paper's equation (1) in *current units*: every torque is divided by the
torque constant kτ, so the input is the motor current i [A] and the lumped parameters are
σ = δ/kτ = [J1, J2, r, b1, b2, d1]/kτ (paper eq. 6-7, Table 1).

The pendulum is a base link fixed to the pivot plus an extension that a rack and pinion
drives out along the pendulum axis by d [m] (0 = fully retracted, the nominal length). Only
the extension moves, so with the total pendulum mass constant

    J2(d) = Ib + mb·ab² + Ie + me·(ae + d)²        [kg m²]
    r(d)  = mb·ab + me·(ae + d)                     [kg m]

and σ1 (which holds m2·(l1/2)²) does not change with d.

Geometry convention (NOTES.md): the pendulum pivot sits at l1/2 from the motor axis, which is
what the paper's M12 = -r·l1·cos θ2/2 implies; l1 = 0.435 m reproduces Table 2. J1 is therefore
built as ``arm_inertia + m2·(l1/2)²``; the paper prints m2·l1², which only moves a constant
inside the lumped σ1 and changes nothing in the equations of motion.

Default geometry (kτ = 0.5 N·m/A), chosen so that σ(0) is exactly Table 1:

==========================  =========  =====================================
quantity                    value      note
==========================  =========  =====================================
base link mass / CoM        0.10 kg / 0.18 m  slender rod of 0.36 m
base link inertia (CoM)     1.08e-3 kg m²     0.10·0.36²/12
extension mass / CoM at 0   0.20 kg / 0.30 m
extension inertia (CoM)     7.98e-3 kg m²     fitted so J2(0)/kτ = 0.0606
stroke                      0.60 m
J2(stroke)/J2(0)            5.75
σ3(stroke)/σ3(0)            2.54
nominal LQR unstable from   d ≈ 0.53 m  (88 % of the stroke; see docs/geometry.md)
==========================  =========  =====================================
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from rip_env.errors import InvalidParameterError

TABLE1_SIGMA: tuple[float, ...] = (0.1125, 0.0606, 0.156, 0.03, 0.01, 0.1)
"""Table 1 of the paper: σ1 [A s²], σ2 [A s²], σ3 [A s²/m], σ4 [A s], σ5 [A s], σ6 [A]."""


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the rotary pendulum with an extensible link (SI units).

    Derived quantities (σ, J2 at an extension, the kernel coefficients) are computed by the
    functions of this module, never stored here.
    """

    torque_constant: float = 0.5
    """kτ [N·m/A]: arm motor torque per ampere."""
    arm_length: float = 0.435
    """l1 [m]: arm length of the paper; the pendulum pivot is at l1/2 from the motor axis."""
    arm_inertia: float = 0.042058125
    """Arm, hub and rotor inertia about the motor axis, without the pendulum [kg m²]."""
    base_mass: float = 0.10
    """mb [kg]: pendulum base link (carries the rack-and-pinion drive)."""
    base_com: float = 0.18
    """ab [m]: distance of the base link's centre of mass from the pivot."""
    base_inertia: float = 1.08e-3
    """Ib [kg m²]: base link inertia about its own centre of mass (perpendicular axis)."""
    extension_mass: float = 0.20
    """me [kg]: the sliding extension."""
    extension_com: float = 0.30
    """ae [m]: distance of the extension's centre of mass from the pivot when d = 0."""
    extension_inertia: float = 7.98e-3
    """Ie [kg m²]: extension inertia about its own centre of mass (perpendicular axis)."""
    stroke: float = 0.60
    """Travel of the extension [m]; d ranges over [0, stroke]."""
    extension_speed_max: float = 0.20
    """Extension drive speed limit [m/s]."""
    extension_accel_max: float = 1.0
    """Extension drive acceleration limit [m/s²]."""
    arm_viscous: float = 0.015
    """b1 [N·m·s/rad]: viscous friction of the arm joint (σ4 = b1/kτ)."""
    pendulum_viscous: float = 0.005
    """b2 [N·m·s/rad]: viscous friction of the pendulum joint (σ5 = b2/kτ)."""
    arm_coulomb: float = 0.05
    """d1 [N·m]: Coulomb friction of the arm joint (σ6 = d1/kτ)."""
    gravity: float = 9.81
    """g [m/s²]."""
    current_max: float = 10.0
    """i_max [A]: the current command saturates at ±i_max."""
    current_time_constant: float = 0.0
    """Time constant of the first-order current loop [s]; 0 means the current follows the command."""
    arm_travel: float = math.pi
    """Arm travel [rad]: |θ1| beyond this ends an episode (cable wrap, end stops)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise InvalidParameterError(
                    f"PlantParams.{f.name}: expected a real number, found {value!r}"
                )
            if not math.isfinite(value):
                raise InvalidParameterError(
                    f"PlantParams.{f.name}: expected a finite number, found {value!r}"
                )
        positive = (
            "torque_constant",
            "arm_length",
            "arm_inertia",
            "base_mass",
            "extension_mass",
            "stroke",
            "extension_speed_max",
            "extension_accel_max",
            "gravity",
            "current_max",
            "arm_travel",
        )
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise InvalidParameterError(
                    f"PlantParams.{name}: expected > 0, found {getattr(self, name)!r}"
                )
        non_negative = (
            "base_com",
            "base_inertia",
            "extension_com",
            "extension_inertia",
            "arm_viscous",
            "pendulum_viscous",
            "arm_coulomb",
            "current_time_constant",
        )
        for name in non_negative:
            if getattr(self, name) < 0.0:
                raise InvalidParameterError(
                    f"PlantParams.{name}: expected >= 0, found {getattr(self, name)!r}"
                )

    def replace(self, **changes: float) -> PlantParams:
        """Return a copy with ``changes`` applied (validated; unknown names raise)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise InvalidParameterError(
                f"unknown PlantParams field(s) {unknown}; expected some of {sorted(known)}"
            )
        return dataclasses.replace(self, **changes)


def pendulum_mass(p: PlantParams) -> float:
    """m2 = mb + me [kg], constant over the stroke."""
    return p.base_mass + p.extension_mass


def pivot_radius(p: PlantParams) -> float:
    """Distance of the pendulum pivot from the motor axis, l1/2 [m]."""
    return 0.5 * p.arm_length


def sigma(p: PlantParams, extension: float = 0.0) -> NDArray[np.float64]:
    """Basic parameter σ at extension ``extension`` = d [m].

    Returns
    -------
    σ = [σ1 A s², σ2 A s², σ3 A s²/m, σ4 A s, σ5 A s, σ6 A] (paper eq. 7), shape (6,).
    """
    d = float(extension)
    kt = p.torque_constant
    s_e = p.extension_com + d
    j1 = p.arm_inertia + pendulum_mass(p) * pivot_radius(p) ** 2
    j2 = p.base_inertia + p.base_mass * p.base_com**2 + p.extension_inertia + p.extension_mass * s_e**2
    r = p.base_mass * p.base_com + p.extension_mass * s_e
    return np.array(
        [j1 / kt, j2 / kt, r / kt, p.arm_viscous / kt, p.pendulum_viscous / kt, p.arm_coulomb / kt]
    )


# Layout of the coefficient vector passed to the compiled kernels (rip_env.dynamics).
(K_S1, K_S20, K_S21, K_S22, K_S30, K_S31, K_S4, K_S5, K_S6, K_L1, K_G, K_TAU_I, K_IMAX,
 K_STROKE, K_VMAX, K_AMAX) = range(16)
N_COEFFS = 16


def kernel_coefficients(p: PlantParams) -> NDArray[np.float64]:
    """Coefficients of σ2(d) and σ3(d) as polynomials in d, and the other constants.

    σ2(d) = c20 + c21·d + c22·d²,  σ3(d) = c30 + c31·d  (current units).

    Returns
    -------
    Array of length ``N_COEFFS`` in the order of the ``K_*`` indices of this module:
    [σ1, c20, c21, c22, c30, c31, σ4, σ5, σ6, l1 m, g m/s², τ_i s, i_max A,
    stroke m, extension speed limit m/s, extension acceleration limit m/s²].
    """
    s0 = sigma(p, 0.0)
    me_kt = p.extension_mass / p.torque_constant
    c = np.empty(N_COEFFS)
    c[K_S1] = s0[0]
    c[K_S20] = s0[1]
    c[K_S21] = 2.0 * me_kt * p.extension_com
    c[K_S22] = me_kt
    c[K_S30] = s0[2]
    c[K_S31] = me_kt
    c[K_S4], c[K_S5], c[K_S6] = s0[3], s0[4], s0[5]
    c[K_L1] = p.arm_length
    c[K_G] = p.gravity
    c[K_TAU_I] = p.current_time_constant
    c[K_IMAX] = p.current_max
    c[K_STROKE] = p.stroke
    c[K_VMAX] = p.extension_speed_max
    c[K_AMAX] = p.extension_accel_max
    return c


def params_from_sigma(
    sig: tuple[float, ...] | NDArray[np.float64],
    *,
    base: PlantParams | None = None,
) -> PlantParams:
    """Physical parameters whose σ at d = 0 equals ``sig``, keeping ``base``'s masses and kτ.

    The base link inertia and CoM are scaled so that J2 and r match; the arm inertia absorbs
    σ1. Useful to build a plant directly from a table of σ (for example Table 1).

    Raises
    ------
    InvalidParameterError
        If ``sig`` cannot be met with positive inertias (for example σ2 < σ3²/m2 in current units).
    """
    base = base or PlantParams()
    s = np.asarray(sig, dtype=float)
    if s.shape != (6,) or not np.all(np.isfinite(s)):
        raise InvalidParameterError(f"expected 6 finite σ values, found {sig!r}")
    kt = base.torque_constant
    j1, j2, r, b1, b2, d1 = (s * kt).tolist()
    m2 = pendulum_mass(base)
    arm_inertia = j1 - m2 * pivot_radius(base) ** 2
    # Extension keeps its mass, CoM and inertia; the base link takes up the rest of r and J2.
    mb, me, ae, ie = base.base_mass, base.extension_mass, base.extension_com, base.extension_inertia
    ab = (r - me * ae) / mb
    ib = j2 - ie - me * ae**2 - mb * ab**2
    if arm_inertia <= 0 or ab < 0 or ib < 0:
        raise InvalidParameterError(
            f"σ={s.tolist()} is not reachable with masses mb={mb}, me={me} kg and kτ={kt}: "
            f"expected a positive arm inertia, base CoM and base inertia, found "
            f"{arm_inertia:.4g}, {ab:.4g}, {ib:.4g}"
        )
    return base.replace(
        arm_inertia=arm_inertia,
        base_com=ab,
        base_inertia=ib,
        arm_viscous=b1,
        pendulum_viscous=b2,
        arm_coulomb=d1,
    )


@dataclass(frozen=True)
class SensorParams:
    """Sensor and timing model. ``SensorParams.ideal()`` gives exact, noise-free values."""

    arm_counts_per_rev: int = 4096
    """Arm encoder counts per revolution (1024-line quadrature); 0 disables quantization."""
    pendulum_counts_per_rev: int = 4096
    """Pendulum encoder counts per revolution; 0 disables quantization."""
    current_noise_std: float = 0.02
    """Standard deviation of the current-sensor noise [A]."""
    current_offset: float = 0.01
    """Constant current-sensor offset [A]."""
    current_range: float = 12.5
    """The current sensor saturates at ±current_range [A] (ADC full scale)."""
    extension_resolution: float = 1e-4
    """Quantization step of the extension position sensor [m]; 0 disables it."""
    delay_samples: int = 0
    """Measurements reach the host this many control periods late (0 or 1)."""

    def __post_init__(self) -> None:
        for name in ("arm_counts_per_rev", "pendulum_counts_per_rev", "delay_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InvalidParameterError(
                    f"SensorParams.{name}: expected a non-negative integer, found {v!r}"
                )
        if self.delay_samples > 1:
            raise InvalidParameterError(
                f"SensorParams.delay_samples: expected 0 or 1, found {self.delay_samples!r}"
            )
        for name in ("current_noise_std", "current_offset", "current_range", "extension_resolution"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise InvalidParameterError(
                    f"SensorParams.{name}: expected a finite real number, found {v!r}"
                )
        for name in ("current_noise_std", "extension_resolution"):
            if getattr(self, name) < 0:
                raise InvalidParameterError(
                    f"SensorParams.{name}: expected >= 0, found {getattr(self, name)!r}"
                )
        if self.current_range <= 0:
            raise InvalidParameterError(
                f"SensorParams.current_range: expected > 0, found {self.current_range!r}"
            )

    @staticmethod
    def ideal() -> SensorParams:
        """Exact angles, current and extension; no delay."""
        return SensorParams(
            arm_counts_per_rev=0,
            pendulum_counts_per_rev=0,
            current_noise_std=0.0,
            current_offset=0.0,
            current_range=1e9,
            extension_resolution=0.0,
            delay_samples=0,
        )

    def replace(self, **changes: float) -> SensorParams:
        """Return a copy with ``changes`` applied (validated; unknown names raise)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise InvalidParameterError(
                f"unknown SensorParams field(s) {unknown}; expected some of {sorted(known)}"
            )
        return dataclasses.replace(self, **changes)


__all__ = [
    "TABLE1_SIGMA",
    "PlantParams",
    "SensorParams",
    "sigma",
    "kernel_coefficients",
    "params_from_sigma",
    "pendulum_mass",
    "pivot_radius",
]
