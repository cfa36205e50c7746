"""Seeded families of plants that differ from the nominal one (issue 11's acceptance).

A family member is a ``PlantParams`` drawn around the default plant (the agents are told only
``PlantParams()``), plus the length the extension steps to in its episode. Factors are drawn
independently and uniformly:

=====================================  ==============  ====================================
quantity                               factor          note
=====================================  ==============  ====================================
base link (pendulum) mass              × [0.6, 1.4]    its inertia about its CoM scales too
extension mass                         × [0.6, 1.4]    its inertia about its CoM scales too
torque constant kτ                     × [0.75, 1.25]  every σ scales by 1/factor
arm viscous friction b1                × [0.5, 2]
arm Coulomb friction d1                × [0.5, 2]
arm inertia                            × [0.8, 1.2]    arm, hub and rotor, without the pendulum
extension length after the step        U[0.3, 0.6] m
=====================================  ==============  ====================================

A mass change of a rigid link changes its inertia about its own centre of mass in proportion
(same shape, different density), hence the two inertia columns. The family is a pure function
of its seed: ``family(seed, n)`` gives the same plants on any machine. Two seeds are named:
``TUNING_SEED`` (the plants the agents are tuned on) and ``HELD_OUT_SEED`` (run once, at the
end, to report figures on plants nobody tuned on).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams

TUNING_SEED = 11
"""Seed of the family the agents are tuned on."""
HELD_OUT_SEED = 1011
"""Seed of the held-out family (a different stream: no plant in common with the tuning one)."""

RANGES: dict[str, tuple[float, float]] = {
    "mass": (0.6, 1.4),
    "torque_constant": (0.75, 1.25),
    "arm_friction": (0.5, 2.0),
    "arm_inertia": (0.8, 1.2),
    "length": (0.3, 0.6),
}
"""Factor ranges (and the extension length range [m]) of the module docstring."""


@dataclass(frozen=True)
class FamilyMember:
    """One plant of a family and the episode's extension step."""

    index: int
    """Position in the family."""
    seed: int
    """Episode seed (env reset and sensor noise)."""
    factors: dict[str, float]
    """The drawn factors, by ``PlantParams`` field name."""
    params: dict[str, float]
    """``PlantParams`` field overrides (the ``params`` reset option)."""
    length: float
    """Extension after the step [m]."""

    def plant(self) -> PlantParams:
        """The member's ``PlantParams``."""
        return PlantParams().replace(**self.params)

    def extension(self, at: float) -> dict[str, Any]:
        """The ``extension`` reset option: a step 0 → ``length`` at ``at`` [s]."""
        return {"profile": "step", "start": 0.0, "end": self.length, "at": at}


def draw_factors(rng: np.random.Generator) -> dict[str, float]:
    """One plant's factors on the nominal parameters, each uniform in its ``RANGES`` range, drawn
    from ``rng`` in this order (the order is part of every seeded family)."""
    u = rng.uniform
    return {
        "base_mass": u(*RANGES["mass"]),
        "extension_mass": u(*RANGES["mass"]),
        "torque_constant": u(*RANGES["torque_constant"]),
        "arm_viscous": u(*RANGES["arm_friction"]),
        "arm_coulomb": u(*RANGES["arm_friction"]),
        "arm_inertia": u(*RANGES["arm_inertia"]),
    }


def family(seed: int, n: int) -> list[FamilyMember]:
    """``n`` plants drawn from ``numpy.random.default_rng(seed)`` (module docstring)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidOptionError(f"family seed: expected an integer >= 0, found {seed!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidOptionError(f"family size: expected an integer >= 1, found {n!r}")
    rng = np.random.default_rng(seed)
    base = PlantParams()
    out: list[FamilyMember] = []
    for i in range(n):
        f = draw_factors(rng)
        length = float(rng.uniform(*RANGES["length"]))
        episode_seed = int(rng.integers(0, 2**31 - 1))
        params = {name: float(getattr(base, name) * v) for name, v in f.items()}
        params["base_inertia"] = float(base.base_inertia * f["base_mass"])
        params["extension_inertia"] = float(base.extension_inertia * f["extension_mass"])
        out.append(FamilyMember(i, episode_seed, {k: float(v) for k, v in f.items()}, params, length))
    return out
