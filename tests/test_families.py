"""benchmarks/families.py: the seeded plant families of the mismatch benchmarks."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.families import HELD_OUT_SEED, RANGES, TUNING_SEED, family
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams


def test_family_is_a_pure_function_of_its_seed() -> None:
    a, b = family(TUNING_SEED, 5), family(TUNING_SEED, 5)
    assert [m.params for m in a] == [m.params for m in b]
    assert [m.seed for m in a] == [m.seed for m in b]
    # a longer family starts with the same plants
    assert [m.params for m in family(TUNING_SEED, 8)[:5]] == [m.params for m in a]
    held = family(HELD_OUT_SEED, 5)
    assert not {m.seed for m in held} & {m.seed for m in family(TUNING_SEED, 100)}


def test_factors_lie_in_their_ranges_and_inertias_follow_the_masses() -> None:
    base = PlantParams()
    members = family(HELD_OUT_SEED, 200)
    for m in members:
        p = m.plant()
        for name in ("base_mass", "extension_mass"):
            assert RANGES["mass"][0] <= getattr(p, name) / getattr(base, name) <= RANGES["mass"][1]
        assert RANGES["torque_constant"][0] <= p.torque_constant / base.torque_constant <= RANGES["torque_constant"][1]
        for name in ("arm_viscous", "arm_coulomb"):
            assert RANGES["arm_friction"][0] <= getattr(p, name) / getattr(base, name) <= RANGES["arm_friction"][1]
        assert RANGES["arm_inertia"][0] <= p.arm_inertia / base.arm_inertia <= RANGES["arm_inertia"][1]
        assert p.base_inertia / base.base_inertia == pytest.approx(p.base_mass / base.base_mass)
        assert p.extension_inertia / base.extension_inertia == pytest.approx(p.extension_mass / base.extension_mass)
        assert RANGES["length"][0] <= m.length <= RANGES["length"][1]
        assert m.extension(3.0) == {"profile": "step", "start": 0.0, "end": m.length, "at": 3.0}
        # untouched fields keep the default
        assert p.arm_length == base.arm_length and p.pendulum_viscous == base.pendulum_viscous
    lengths = np.array([m.length for m in members])
    assert lengths.min() < 0.32 and lengths.max() > 0.58  # the draws cover the range


@pytest.mark.parametrize(("seed", "n"), [(-1, 3), (1, 0), (True, 3), (1, 2.0)])
def test_bad_family_arguments(seed: object, n: object) -> None:
    with pytest.raises(InvalidOptionError, match="family"):
        family(seed, n)  # type: ignore[arg-type]
