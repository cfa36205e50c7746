"""Benchmark scenarios: what the extension does and what the sensors are like in an episode.

Every scenario is a balance task starting near upright (θ1, θ2, θ̇1, θ̇2 ~ U(±0.05)) with the
default realistic sensors (4096-count encoders, 0.02 A current noise, 0.01 A offset) unless
it says otherwise. The extension follows its target through the drive's limits (0.2 m/s,
1 m/s²), so a "step" takes about 3.2 s to travel 0.6 m. The lengths are chosen against the
nominal fixed gain (LQR at d = 0, Q = diag(1, 1, 100, 1), r = 1), whose slowest closed-loop
pole pair has damping ζ = 0.17 at d = 0.40 m, 0.10 at 0.45 m, 0.035 at 0.50 m, and turns
unstable at ≈ 0.53 m (linear model, continuous time; sampling, filters and sensor delay make
it worse).

Measured on this plant: a nominal gain that is linearly unstable at full stroke still keeps a
pendulum that was extended *while balanced* up, in a small limit cycle (|θ2| ≈ 0.004 rad) that
the arm's Coulomb friction holds; it falls when it starts at the long length with the initial
error (``long``) or when pushed there (``step-push``). Hence the push scenario.

==============  ============================================================================
name            what happens (default 20 s episodes)
==============  ============================================================================
nominal         constant d = 0 m: the nominal length every LQR is designed for
long            constant d = 0.58 m from the start: the nominal gain is unstable there, so an
                agent that starts from it must identify faster than the pendulum falls
ramp            slow ramp d = 0 → 0.60 m (full stroke) from t = 2 s over 12 s (0.05 m/s),
                then held: crosses the nominal gain's stability limit while balanced
step            fast step of the target 0 → 0.60 m at t = 5 s (the drive moves at its limit)
periodic        sinusoid d = 0.30 ± 0.30 m, period 10 s: the length never settles and spends
                a fifth of the time beyond the nominal gain's stability limit
random-steps    four targets drawn U(0.1, 0.6) m at t = 4, 8, 12, 16 s (drawn from the
                episode's seed)
step-push       the step to 0.60 m at t = 2 s, then three 0.1 s pushes of +2, −2, +2 A added
                to the command at t = 8, 12, 16 s (a tap on the arm; the env's
                ``current_pulse`` disturbances): tests the damping at the new length, which
                an extension made while balanced does not
sensor-stress   1024-count encoders, 0.10 A current noise, 0.05 A offset, one-sample
                measurement delay, and a step 0 → 0.50 m at t = 5 s
==============  ============================================================================

More scenarios come from a YAML file (``benchmarks/run.py --scenario-file FILE``,
``load_scenarios``); ``first_event`` gives the time a scenario starts to do something (the
``tiny`` preset's episodes reach every first event).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rip_env.errors import InvalidOptionError


@dataclass(frozen=True)
class Scenario:
    """One benchmark condition: reset options for ``RotaryPendulumExtensible-v0``.

    ``extension`` is the env's ``extension`` reset option (a profile mapping, metres and
    seconds; ``rip_env.extension``); ``sensors`` holds ``SensorParams`` field overrides.
    """

    name: str
    description: str
    extension: Mapping[str, Any]
    sensors: Mapping[str, Any] = field(default_factory=dict)
    pushes: tuple[tuple[float, float, float], ...] = ()
    """Input disturbances (start s, duration s, current A) added to the agent's command,
    like a tap on the arm; the agent sees them only through the measured current. The env
    applies them: each is a ``current_pulse`` of the ``disturbances`` reset option
    (``rip_env.disturbances``)."""

    def reset_options(self) -> dict[str, Any]:
        """The ``options`` mapping for ``env.reset``."""
        options: dict[str, Any] = {"extension": dict(self.extension)}
        if self.sensors:
            options["sensors"] = dict(self.sensors)
        if self.pushes:
            options["disturbances"] = [
                {"kind": "current_pulse", "time": start, "duration": duration, "current": current}
                for start, duration, current in self.pushes
            ]
        return options


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "nominal",
            "constant d = 0 m (the design length of every fixed gain)",
            {"profile": "constant", "value": 0.0},
        ),
        Scenario(
            "long",
            "constant d = 0.58 m from the start (nominal gain unstable)",
            {"profile": "constant", "value": 0.58},
        ),
        Scenario(
            "ramp",
            "slow ramp d = 0 → 0.60 m from t = 2 s over 12 s, then held",
            {"profile": "ramp", "start": 0.0, "end": 0.60, "t0": 2.0, "duration": 12.0},
        ),
        Scenario(
            "step",
            "fast step 0 → 0.60 m at t = 5 s (drive at its 0.2 m/s limit)",
            {"profile": "step", "start": 0.0, "end": 0.60, "at": 5.0},
        ),
        Scenario(
            "periodic",
            "sinusoid d = 0.30 ± 0.30 m, period 10 s",
            {"profile": "sinusoid", "mean": 0.30, "amplitude": 0.30, "period": 10.0},
        ),
        Scenario(
            "random-steps",
            "4 targets ~ U(0.1, 0.6) m at t = 4, 8, 12, 16 s (seeded)",
            {"profile": "random_steps", "low": 0.1, "high": 0.60, "interval": 4.0, "count": 4,
             "start": 0.0},
        ),
        Scenario(
            "step-push",
            "step 0 → 0.60 m at t = 2 s, then 0.1 s pushes of +2, −2, +2 A at t = 8, 12, 16 s",
            {"profile": "step", "start": 0.0, "end": 0.60, "at": 2.0},
            pushes=((8.0, 0.1, 2.0), (12.0, 0.1, -2.0), (16.0, 0.1, 2.0)),
        ),
        Scenario(
            "sensor-stress",
            "1024-count encoders, 0.10 A noise, 0.05 A offset, 1-sample delay; step 0 → 0.50 m at 5 s",
            {"profile": "step", "start": 0.0, "end": 0.50, "at": 5.0},
            {
                "arm_counts_per_rev": 1024,
                "pendulum_counts_per_rev": 1024,
                "current_noise_std": 0.10,
                "current_offset": 0.05,
                "delay_samples": 1,
            },
        ),
    )
}
"""Every scenario by name, in the order the tables list them."""


def first_event(scenario: Scenario) -> float | None:
    """Time [s] of the scenario's first event: the start of an extension move (ramp ``t0``,
    step ``at``, the first random step, a sinusoid or a nonzero constant from t = 0) or of a
    push; ``None`` for a scenario where nothing happens (constant 0, no push)."""
    e = scenario.extension
    profile = e.get("profile", "constant")
    times: list[float] = [float(p[0]) for p in scenario.pushes]
    if profile == "constant":
        if float(e.get("value", 0.0)) != 0.0:
            times.append(0.0)
    elif profile == "ramp":
        times.append(float(e.get("t0", 0.0)))
    elif profile == "step":
        times.append(float(e.get("at", 0.0)))
    elif profile == "random_steps":
        times.append(float(e.get("interval", 0.0)))
    else:  # sinusoid and anything that moves from the start
        times.append(0.0)
    return min(times) if times else None


_SCENARIO_KEYS = ("description", "extension", "sensors", "pushes")


def scenario_from_dict(name: str, d: Any) -> Scenario:
    """A ``Scenario`` from its mapping form (a YAML entry): ``extension`` (a number [m] or a
    profile mapping, ``rip_env.extension``), optional ``description``, ``sensors``
    (``SensorParams`` field overrides) and ``pushes`` (a list of [start s, duration s, current A]).

    The extension profile and the sensor fields are checked by building an env and resetting
    it with the scenario's options, so a bad entry fails here, not in a worker.
    """
    if not isinstance(d, Mapping):
        raise InvalidOptionError(f"scenario {name!r}: expected a mapping, found {d!r}")
    unknown = sorted(set(d) - set(_SCENARIO_KEYS))
    if unknown:
        raise InvalidOptionError(f"scenario {name!r}: unknown key(s) {unknown}; expected some of {list(_SCENARIO_KEYS)}")
    if "extension" not in d:
        raise InvalidOptionError(f"scenario {name!r}: expected an 'extension' (m or a profile mapping), found none")
    ext = d["extension"]
    extension = {"profile": "constant", "value": float(ext)} if isinstance(ext, (int, float)) else ext
    if not isinstance(extension, Mapping):
        raise InvalidOptionError(f"scenario {name!r}: expected extension as a number or a mapping, found {ext!r}")
    sensors = d.get("sensors") or {}
    if not isinstance(sensors, Mapping):
        raise InvalidOptionError(f"scenario {name!r}: expected sensors as a mapping of fields, found {sensors!r}")
    pushes = []
    for p in d.get("pushes") or []:
        try:
            start, duration, current = (float(v) for v in p)
        except (TypeError, ValueError) as e:
            raise InvalidOptionError(
                f"scenario {name!r}: expected pushes as [start s, duration s, current A] triples, found {p!r}"
            ) from e
        if not (start >= 0 and duration > 0 and np.isfinite(current)):
            raise InvalidOptionError(f"scenario {name!r}: expected start >= 0, duration > 0, finite current, found {p!r}")
        pushes.append((start, duration, current))
    scenario = Scenario(name, str(d.get("description", name)), dict(extension), dict(sensors), tuple(pushes))
    _check_options(scenario)
    return scenario


def _check_options(scenario: Scenario) -> None:
    import gymnasium as gym

    import rip_env

    env = gym.make(rip_env.ENV_ID)
    try:
        env.reset(seed=0, options=scenario.reset_options())
    except ValueError as e:
        raise InvalidOptionError(f"scenario {scenario.name!r}: {e}") from e
    finally:
        env.close()


def load_scenarios(path: str | Path) -> dict[str, Scenario]:
    """The scenarios of a YAML file: a mapping of name → ``scenario_from_dict`` entry, e.g.::

        slow-ramp:
          description: ramp 0 → 0.5 m over 15 s from t = 1 s
          extension: {profile: ramp, start: 0.0, end: 0.5, t0: 1.0, duration: 15.0}
        noisy:
          extension: 0.3
          sensors: {current_noise_std: 0.08}
          pushes: [[5.0, 0.1, 2.0]]
    """
    import yaml

    path = Path(path)
    if not path.is_file():
        raise InvalidOptionError(f"scenario file: expected a YAML file, found no file at {path}")
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    if not isinstance(data, Mapping) or not data:
        raise InvalidOptionError(f"scenario file {path}: expected a mapping of scenario names, found {data!r}")
    return {str(name): scenario_from_dict(str(name), entry) for name, entry in data.items()}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; raises ``InvalidOptionError`` for an unknown one."""
    if name not in SCENARIOS:
        raise InvalidOptionError(f"scenario: expected one of {list(SCENARIOS)}, found {name!r}")
    return SCENARIOS[name]


def help_text() -> str:
    """One line per scenario, for ``--help``."""
    width = max(len(n) for n in SCENARIOS)
    return "\n".join(f"  {s.name:<{width}}  {s.description}" for s in SCENARIOS.values())
