"""Scenario families with a severity axis (issue 14, item 2): each a sweep from mild to hard.

A family is a list of levels (severities, increasing) and, for a level and a seed, the env's
reset options of one episode. Every agent runs the same (level, seed) episodes (paired seeds),
and every seed keeps its random draws across the levels (the same plant direction, the same
initial state), so going up a level makes *that* episode harder, not a different one.

=================  ==========================================  ===========================  =====
family             what grows with the level                   levels (mild → hard)         task
=================  ==========================================  ===========================  =====
mismatch           spread s of a seeded plant family around     s = 0.5, 1, 1.5, 2           bal.
                   the nominal (factor = 1 + s·(f − 1), f of
                   ``benchmarks.families.RANGES``: s = 1 is
                   issue 11's family); d = 0.5 m from the
                   start (the nominal gain's damping there is
                   ζ = 0.035 on the nominal plant)
extension-speed    peak speed v of a sinusoidal extension       v = 1, 2, 4, 8 m/s           bal.
                   d = 0.3 ± 0.3 m (period 2π·0.3 m / v:
                   1.9, 0.94, 0.47, 0.24 s) from t = 0; drive
                   limits raised to 10 m/s, 400 m/s²
sensors            degradation grade: encoders, current noise   1, 2, 3, 4 (table below)     bal.
                   and measurement delay together; step
                   0 → 0.5 m at 0.5 s
swingup            extension d held during a swing-up from      d = 0, 0.2, 0.4, 0.6 m       swing
                   hanging (``task="swingup"``) on a plant of
                   the ``mismatch`` family at s = 1
taps               impulse J [N·m·s] on the pendulum joint at   0.02, 0.05, 0.1, 0.2         bal.
                   t = 1 s, d = 0.3 m (the env's
                   ``disturbances`` option)
=================  ==========================================  ===========================  =====

Sensor grades (pendulum and arm encoders, current noise std, measurement delay):
1: 1024 counts, 0.10 A, 0 samples; 2: 512, 0.20 A, 1; 3: 256, 0.40 A, 1; 4: 128, 0.80 A, 1
(the default sensors are 4096 counts, 0.02 A, 0; the env allows a delay of 0 or 1 sample).

Outcome: a balance episode succeeds when it runs its whole horizon (|θ2| never reaches the
env's limit, the arm stays within its travel). A swing-up episode succeeds when it runs its
horizon and |θ2| (wrapped) stays below 0.2 rad over its last second (``benchmarks.episode
.UP_THETA2``, ``UP_WINDOW``): caught and held. An agent that cannot swing up (its factory does not take ``task``) is *n/a* in
``swingup``, not a failure.

The swing-up levels go to full stroke (0.6 m), whose float32 reading (0.6000000238 m) the
pipeline takes as the stroke (``agents.self_tuning.EXTENSION_TOL``).

Which agents are told what: every agent is built from ``PlantParams()`` (the nominal plant),
except that in a family that changes the plant (``changes_plant``: mismatch, swingup) the
agents of ``benchmarks.episode.TRUTH_AGENTS`` (the oracle) are built from the episode's true
parameters.

The ``taps`` family is written against the env option
``reset(options={"disturbances": [{"kind": "tap", "time": t, "impulse": J}]})``; an env that
refuses that option makes ``available`` say why, and the family is skipped with that note.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmarks.families import draw_factors
from rip_env.errors import InvalidOptionError
from rip_env.params import PlantParams

SURVIVAL_TARGET = 0.9
"""A level counts as survived when at least this share of its seeds succeed."""
DRAW_SEED = 14
"""Root of the per-seed draws (plant directions): ``default_rng([DRAW_SEED, seed])``."""

SENSOR_GRADES: dict[int, dict[str, Any]] = {
    1: {"counts": 1024, "current_noise_std": 0.10, "delay_samples": 0},
    2: {"counts": 512, "current_noise_std": 0.20, "delay_samples": 1},
    3: {"counts": 256, "current_noise_std": 0.40, "delay_samples": 1},
    4: {"counts": 128, "current_noise_std": 0.80, "delay_samples": 1},
}
"""The ``sensors`` family's grades (module docstring)."""


@dataclass(frozen=True)
class SeverityFamily:
    """A sweep of one kind of difficulty: ``levels`` [``unit``] from mild to hard."""

    name: str
    description: str
    unit: str
    levels: tuple[float, ...]
    duration: float
    """Episode horizon [s]."""
    task: str = "balance"
    changes_plant: bool = False
    """The episode's plant differs from the nominal one (the oracle is then told the truth)."""
    needs_option: str | None = None
    """An env reset option the family needs that an older env may refuse (``available``)."""

    def options(self, level: float, seed: int) -> dict[str, Any]:
        """The reset options of the episode at ``level`` with ``seed``."""
        if level not in self.levels:
            raise InvalidOptionError(f"{self.name} level: expected one of {list(self.levels)}, found {level!r}")
        return _BUILDERS[self.name](level, seed)


def spread_params(spread: float, seed: int) -> dict[str, float]:
    """``PlantParams`` overrides of a plant ``spread`` × issue 11's factor ranges away from the
    nominal one, in the direction drawn for ``seed`` (the same direction at every spread).

    Each factor f1 is drawn uniformly in its ``RANGES`` range; at spread s the factor is
    1 + s·(f1 − 1) (s = 1: the family of ``benchmarks.families``; s = 0: the nominal plant).
    Inertias about the links' own centres of mass follow their masses."""
    if not (isinstance(spread, (int, float)) and 0.0 <= spread <= 2.0):
        raise InvalidOptionError(f"spread: expected a number in [0, 2] (factors stay >= 0), found {spread!r}")
    f1 = draw_factors(np.random.default_rng([DRAW_SEED, seed]))
    f = {k: 1.0 + spread * (float(v) - 1.0) for k, v in f1.items()}
    base = PlantParams()
    params = {k: float(getattr(base, k) * v) for k, v in f.items()}
    params["base_inertia"] = float(base.base_inertia * f["base_mass"])
    params["extension_inertia"] = float(base.extension_inertia * f["extension_mass"])
    return params


def _step(end: float, at: float) -> dict[str, Any]:
    return {"profile": "step", "start": 0.0, "end": end, "at": at}


def _mismatch(level: float, seed: int) -> dict[str, Any]:
    return {"params": spread_params(level, seed), "extension": {"profile": "constant", "value": 0.5}}


def _extension_speed(level: float, seed: int) -> dict[str, Any]:
    period = 2.0 * np.pi * 0.3 / float(level)
    return {"params": {"extension_speed_max": 10.0, "extension_accel_max": 400.0},
            "extension": {"profile": "sinusoid", "mean": 0.3, "amplitude": 0.3, "period": float(period)}}


def sensor_options(grade: int) -> dict[str, Any]:
    """The ``sensors`` reset option of ``SENSOR_GRADES[grade]``; {} for grade 0 (the env's
    realistic default sensors)."""
    if grade == 0:
        return {}
    g = SENSOR_GRADES[grade]
    return {"sensors": {"arm_counts_per_rev": g["counts"], "pendulum_counts_per_rev": g["counts"],
                        "current_noise_std": g["current_noise_std"], "delay_samples": g["delay_samples"]}}


def _sensors(level: float, seed: int) -> dict[str, Any]:
    return {**sensor_options(int(level)), "extension": _step(0.5, 0.5)}


def _swingup(level: float, seed: int) -> dict[str, Any]:
    return {"params": spread_params(1.0, seed), "extension": {"profile": "constant", "value": float(level)}}


def _taps(level: float, seed: int) -> dict[str, Any]:
    return {"extension": {"profile": "constant", "value": 0.3},
            "disturbances": [{"kind": "tap", "time": 1.0, "impulse": float(level)}]}


_BUILDERS: dict[str, Callable[[float, int], dict[str, Any]]] = {
    "mismatch": _mismatch, "extension-speed": _extension_speed, "sensors": _sensors,
    "swingup": _swingup, "taps": _taps,
}

FAMILIES: dict[str, SeverityFamily] = {
    f.name: f
    for f in (
        SeverityFamily("mismatch", "plant spread s × issue 11's ranges (told the nominal); d = 0.5 m",
                       "spread", (0.5, 1.0, 1.5, 2.0), 6.0, changes_plant=True),
        SeverityFamily("extension-speed", "peak speed of a sinusoidal extension d = 0.3 ± 0.3 m", "m/s",
                       (1.0, 2.0, 4.0, 8.0), 5.0),
        SeverityFamily("sensors", "sensor grade (encoders 1024 → 128 counts, noise 0.1 → 0.8 A, delay 0 → 1); "
                       "step 0 → 0.5 m at 0.5 s", "grade", (1.0, 2.0, 3.0, 4.0), 4.0),
        SeverityFamily("swingup", "swing-up from hanging with the extension held at d, plant of spread 1 "
                       "(told the nominal)", "m", (0.0, 0.2, 0.4, 0.6), 20.0, task="swingup", changes_plant=True),
        SeverityFamily("taps", "pendulum tap of impulse J at t = 1 s, d = 0.3 m", "N·m·s",
                       (0.02, 0.05, 0.1, 0.2), 4.0, needs_option="disturbances"),
    )
}
"""Every family by name, in table order."""


def get_family(name: str) -> SeverityFamily:
    """The family called ``name``; raises ``InvalidOptionError`` for an unknown one."""
    if name not in FAMILIES:
        raise InvalidOptionError(f"family: expected one of {list(FAMILIES)}, found {name!r}")
    return FAMILIES[name]


def available(family: SeverityFamily) -> str | None:
    """``None`` if the env accepts the family's options, else a one-line reason to skip it.

    Resets one env with the options of the family's hardest level (seed 0)."""
    import gymnasium as gym

    import rip_env  # noqa: F401  (registers the env id)

    env = gym.make(rip_env.ENV_ID, obs_mode="sensors", task=family.task)
    try:
        env.reset(seed=0, options=family.options(family.levels[-1], 0))
    except InvalidOptionError as e:
        what = f"the env refuses the {family.needs_option!r} option" if family.needs_option else "the env refuses its options"
        return f"skipped family {family.name}: {what} ({e})"
    finally:
        env.close()
    return None


def survived_level(levels: tuple[float, ...], rates: Mapping[float, float],
                   target: float = SURVIVAL_TARGET) -> float | None:
    """The largest level L such that the success rate is ≥ ``target`` at L and at every milder
    level (``None`` when even the mildest level is below it). A level without a rate (n/a)
    ends the sweep."""
    best: float | None = None
    for lv in levels:
        r = rates.get(lv)
        if r is None or not r >= target:
            break
        best = lv
    return best


def help_text() -> str:
    """One line per family, for ``--help``."""
    width = max(len(n) for n in FAMILIES)
    return "\n".join(
        f"  {f.name:<{width}}  {f.description}; levels {', '.join(f'{v:g}' for v in f.levels)} {f.unit}"
        for f in FAMILIES.values()
    )
