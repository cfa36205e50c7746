"""Training wrappers: domain randomization, a fixed reward scale and (from ``rip_env.rl``) the
fixed observation scaling.

They wrap ``RotaryPendulumExtensible-v0`` for learning only; each takes plain keyword
arguments, so rl-zoo's ``env_wrapper`` YAML key can name it (``agents/config/ppo.yml``). Deployment goes through
``agents.policy.PolicyAgent``, which folds the observation scale into the exported network, so
nothing here runs on the hardware path.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray

from rip_env.errors import InvalidOptionError
from rip_env.rl import ScaledObservation

__all__ = ["DomainRandomization", "RandomizationConfig", "RewardScale", "ScaledObservation", "draw_extension"]

EXTENSION_PROFILES = ("constant", "ramp", "step", "sinusoid", "random_steps")


def _bounds(name: str, value: Any) -> tuple[float, float]:
    try:
        b = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise InvalidOptionError(f"{name}: expected (low, high), found {value!r}") from e
    if b.shape != (2,) or not np.all(np.isfinite(b)) or b[0] > b[1]:
        raise InvalidOptionError(f"{name}: expected (low, high) with low <= high, found {value!r}")
    return float(b[0]), float(b[1])


@dataclass(frozen=True)
class RandomizationConfig:
    """What ``DomainRandomization`` draws at every reset.

    Attributes
    ----------
    nominal_fraction:
        Probability in [0, 1] that an episode is nominal (no override at all, extension 0).
    extension_max:
        Largest target extension a drawn profile reaches [m].
    extension_profiles:
        Profile names to draw from uniformly (``rip_env.extension``).
    params:
        ``PlantParams`` field → (low, high), passed to the env's ``randomize`` reset option.
    sensors:
        ``SensorParams`` float field → (low, high), drawn here and passed as ``sensors``.
    episode_seconds:
        Episode length [s]; profile event times are drawn within it.
    """

    nominal_fraction: float = 0.3
    extension_max: float = 0.55
    extension_profiles: tuple[str, ...] = EXTENSION_PROFILES
    params: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    sensors: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    episode_seconds: float = 20.0

    @staticmethod
    def from_dict(d: Mapping[str, Any] | None) -> RandomizationConfig:
        """Build from the ``DomainRandomization`` block of ``agents/config/ppo.yml``."""
        if d is None:
            return RandomizationConfig(nominal_fraction=1.0)
        known = {"nominal_fraction", "extension_max", "extension_profiles", "params", "sensors", "episode_seconds"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InvalidOptionError(f"randomization: unknown key(s) {unknown}; expected some of {sorted(known)}")
        frac = float(d.get("nominal_fraction", 0.3))
        if not 0.0 <= frac <= 1.0:
            raise InvalidOptionError(f"randomization.nominal_fraction: expected a number in [0, 1], found {frac!r}")
        profiles = tuple(d.get("extension_profiles", EXTENSION_PROFILES))
        bad = [p for p in profiles if p not in EXTENSION_PROFILES]
        if bad or not profiles:
            raise InvalidOptionError(
                f"randomization.extension_profiles: expected a non-empty subset of {EXTENSION_PROFILES}, found {list(profiles)}"
            )
        ext_max = float(d.get("extension_max", 0.55))
        if not ext_max >= 0.0:
            raise InvalidOptionError(f"randomization.extension_max: expected >= 0 m, found {ext_max!r}")
        params = {k: _bounds(f"randomization.params.{k}", v) for k, v in dict(d.get("params", {})).items()}
        sensors = {k: _bounds(f"randomization.sensors.{k}", v) for k, v in dict(d.get("sensors", {})).items()}
        seconds = float(d.get("episode_seconds", 20.0))
        if not seconds > 0:
            raise InvalidOptionError(f"randomization.episode_seconds: expected > 0 s, found {seconds!r}")
        return RandomizationConfig(frac, ext_max, profiles, params, sensors, seconds)


def draw_extension(rng: np.random.Generator, name: str, d_max: float, seconds: float) -> dict[str, Any]:
    """A random extension profile mapping (``rip_env.extension``) reaching at most ``d_max`` [m]."""
    u = rng.uniform
    if name == "constant":
        return {"profile": "constant", "value": u(0.0, d_max)}
    if name == "ramp":
        return {
            "profile": "ramp", "start": u(0.0, d_max), "end": u(0.0, d_max),
            "t0": u(0.0, 0.5 * seconds), "duration": u(1.0, 0.5 * seconds),
        }
    if name == "step":
        return {"profile": "step", "start": u(0.0, d_max), "end": u(0.0, d_max), "at": u(0.5, 0.75 * seconds)}
    if name == "sinusoid":
        amplitude = u(0.0, 0.5 * d_max)
        return {
            "profile": "sinusoid", "mean": u(amplitude, d_max - amplitude), "amplitude": amplitude,
            "period": u(2.0, 10.0), "phase": u(0.0, 2.0 * np.pi),
        }
    if name == "random_steps":
        interval = u(1.5, 5.0)
        return {
            "profile": "random_steps", "low": 0.0, "high": d_max, "interval": interval,
            "count": int(np.ceil(seconds / interval)), "start": u(0.0, d_max),
        }
    raise InvalidOptionError(f"extension profile: expected one of {EXTENSION_PROFILES}, found {name!r}")


class DomainRandomization(gym.Wrapper[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]):
    """Draw an extension profile, plant parameters and sensor noise at every reset.

    All draws come from the wrapped env's own generator (``env.np_random``), seeded by
    ``reset(seed=...)``, so a seeded training run is reproducible. Options passed to ``reset``
    by the caller take precedence over the drawn ones (an evaluation can pin a scenario).
    """

    def __init__(
        self, env: gym.Env[Any, Any], config: RandomizationConfig | Mapping[str, Any] | None = None,
        **fields: Any,
    ) -> None:
        """``config`` a ``RandomizationConfig`` or its mapping form; or its fields as keyword
        arguments (rl-zoo's ``env_wrapper`` form). ``episode_seconds`` defaults to the env's."""
        super().__init__(env)
        if not isinstance(config, RandomizationConfig):
            d = {**dict(config or {}), **fields}
            seconds = getattr(env.unwrapped, "episode_seconds", None)
            if "episode_seconds" not in d and seconds is not None:
                d["episode_seconds"] = seconds
            config = RandomizationConfig.from_dict(d)
        elif fields:
            raise InvalidOptionError(f"DomainRandomization: expected a config or fields, found both ({sorted(fields)})")
        self.config = config

    def draw_options(self) -> dict[str, Any]:
        """The reset options of one randomized episode (may be empty: a nominal episode)."""
        rng = self.np_random
        c = self.config
        if rng.uniform() < c.nominal_fraction:
            return {}
        name = c.extension_profiles[int(rng.integers(len(c.extension_profiles)))]
        options: dict[str, Any] = {"extension": draw_extension(rng, name, c.extension_max, c.episode_seconds)}
        if c.params:
            options["randomize"] = dict(c.params)
        if c.sensors:
            options["sensors"] = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in c.sensors.items()}
        return options

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if seed is not None:
            # Seed the env's generator before drawing, so the draws belong to this seed.
            self.np_random, _ = seeding.np_random(seed)
        drawn = self.draw_options()
        drawn.update(options or {})
        return self.env.reset(options=drawn)


class RewardScale(gym.RewardWrapper[NDArray[np.float32], NDArray[np.float32]], gym.utils.RecordConstructorArgs):
    """Multiply the reward by a fixed positive ``scale`` (training envs only; SAC's entropy term
    would swamp the env's ~0.02 per 10 ms step)."""

    def __init__(self, env: gym.Env[Any, Any], scale: float) -> None:
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (np.isfinite(scale) and scale > 0):
            raise InvalidOptionError(f"RewardScale.scale: expected a positive number, found {scale!r}")
        gym.utils.RecordConstructorArgs.__init__(self, scale=float(scale))
        gym.RewardWrapper.__init__(self, env)
        self.scale = float(scale)

    def reward(self, reward: Any) -> float:
        return self.scale * float(reward)
