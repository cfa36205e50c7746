"""``RotaryPendulumExtensible-v0``: the Gymnasium environment."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from numpy.typing import NDArray

from rip_env import EPISODE_SECONDS
from rip_env.backends.base import Backend, Measurement
from rip_env.disturbances import Disturbances, parse_disturbances
from rip_env.errors import InvalidActionError, InvalidOptionError, InvalidParameterError
from rip_env.extension import ExtensionProfile, constant, parse_extension
from rip_env.params import K_S4, K_S6, PlantParams, SensorParams, sigma
from rip_env.task import evaluate, task_config, write_observation

OBS_MODES = ("state", "sensors")
TASKS = ("balance", "hanging", "swingup")
RESET_OPTIONS = ("state", "extension", "params", "randomize", "sensors", "disturbances")


def _sensor_params(spec: str | SensorParams | Mapping[str, Any]) -> SensorParams:
    if isinstance(spec, SensorParams):
        return spec
    if isinstance(spec, Mapping):
        # The realistic model with these fields changed: the form YAML and --env-kwargs give.
        return _replace_fields("sensors", SensorParams(), spec)
    if spec == "realistic":
        return SensorParams()
    if spec == "ideal":
        return SensorParams.ideal()
    raise InvalidOptionError(
        f"sensors: expected 'realistic', 'ideal', a SensorParams or a mapping of its fields, found {spec!r}"
    )


def _plant_params(spec: PlantParams | Mapping[str, Any] | None) -> PlantParams:
    if spec is None:
        return PlantParams()
    if isinstance(spec, PlantParams):
        return spec
    if isinstance(spec, Mapping):
        return _replace_fields("params", PlantParams(), spec)
    raise InvalidOptionError(
        f"params: expected a PlantParams or a mapping of its fields, found {spec!r}"
    )


def _replace_fields(name: str, base: Any, fields: Mapping[str, Any]) -> Any:
    """``base.replace(**fields)`` with every refusal raised as ``InvalidOptionError`` naming ``name``."""
    bad = [k for k in fields if not isinstance(k, str)]
    if bad:
        raise InvalidOptionError(f"{name}: expected field names (str) as keys, found {bad!r}")
    try:
        return base.replace(**dict(fields))
    except (InvalidParameterError, TypeError) as e:
        raise InvalidOptionError(f"{name}: {e}") from e


def episode_steps(episode_seconds: float | None, control_dt: float) -> int | None:
    """Control steps in an episode of ``episode_seconds`` [s] at ``control_dt`` [s] (``None``: no limit).

    Raises ``InvalidOptionError`` unless ``episode_seconds`` is ``None`` or a positive whole
    number of control periods.
    """
    if episode_seconds is None:
        return None
    expected = f"episode_seconds: expected None or a positive multiple of control_dt = {control_dt!r} s"
    if isinstance(episode_seconds, bool) or not isinstance(episode_seconds, (int, float, np.floating)):
        raise InvalidOptionError(f"{expected}, found {episode_seconds!r}")
    t = float(episode_seconds)
    if not (math.isfinite(t) and t > 0):
        raise InvalidOptionError(f"{expected}, found {episode_seconds!r}")
    n = round(t / control_dt)
    if n < 1 or abs(n * control_dt - t) > 1e-9 * t:
        raise InvalidOptionError(f"{expected}, found {episode_seconds!r} ({t / control_dt:.6g} periods)")
    return int(n)


def _mapping(options: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    v = options[key]
    if not isinstance(v, Mapping):
        raise InvalidOptionError(f"options[{key!r}]: expected a mapping, found {v!r}")
    bad = [k for k in v if not isinstance(k, str)]
    if bad:
        raise InvalidOptionError(
            f"options[{key!r}]: expected field names (str) as keys, found {bad!r}"
        )
    return v


class RotaryPendulumExtensibleEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    r"""Rotary (Furuta) inverted pendulum whose link extends and contracts while balanced.

    ## Description
    A DC motor turns a horizontal arm (angle θ1); at the arm's end a pendulum swings freely
    (angle θ2, 0 upright). A rack and pinion drives an extension out along the pendulum by
    d ∈ [0, stroke], which multiplies the pendulum's inertia J2 by up to 5.75 with the default
    geometry. The plant is the nonlinear model of Ratiroch-Anant, Anabuki and Hirata, eq. (1)-(3),
    in current units, plus the terms a moving extension adds (``rip_env.dynamics``). The
    extension follows a scenario's target profile through a speed- and acceleration-limited
    drive; the agent does not command it.

    ## Action space
    ``Box(-i_max, i_max, (1,), float32)``

    | index | name | unit | bounds |
    |---|---|---|---|
    | 0 | motor current command i | A | [-i_max, i_max] |

    with i_max = ``params.current_max`` (default 10 A). The action is the physical current, as
    on the real drive and for the LQR agents; wrap the env in ``gymnasium.wrappers.RescaleAction``
    where a learner wants [-1, 1] (gymnasium's and stable-baselines3's ``check_env`` recommend it,
    and that recommendation is their only warning). Commands outside the bounds are saturated by
    the amplifier (as on the real drive); NaN, infinite, non-numeric or wrongly shaped actions
    raise ``InvalidActionError``.

    ## Observation space
    Everything is what the sensors report (encoders quantized, current noisy), so the same
    observation comes from the hardware backend. ``obs_mode="state"`` (default),
    ``Box(float32, (6,))``:

    | index | name | unit | bounds |
    |---|---|---|---|
    | 0 | θ1 arm angle (encoder) | rad | ±(arm_travel + π) |
    | 1 | θ̇1 backward difference of θ1 over control_dt | rad/s | ±2·(arm_travel + π)/control_dt |
    | 2 | θ2 pendulum angle (encoder), wrapped, 0 upright | rad | [-π, π] |
    | 3 | θ̇2 backward difference of θ2 (wrapped) over control_dt | rad/s | ±π/control_dt |
    | 4 | d extension (position sensor) | m | [0, stroke + extension_resolution/2] |
    | 5 | i measured motor current | A | ±current_range |

    ``obs_mode="sensors"``, ``Box(float32, (4,))``: only the raw measurements

    | index | name | unit | bounds |
    |---|---|---|---|
    | 0 | θ1 arm angle (encoder) | rad | ±(arm_travel + π) |
    | 1 | θ2 pendulum angle (encoder), wrapped, 0 upright | rad | [-π, π] |
    | 2 | i measured motor current | A | ±current_range |
    | 3 | d extension (position sensor) | m | [0, stroke + extension_resolution/2] |

    Bounds use ``params`` (arm_travel default π rad, stroke 0.6 m) and the sensor model
    (current_range 12.5 A and extension_resolution 1e-4 m realistic; 1e9 A and 0 ideal). The
    episode ends once |θ1| > arm_travel, so θ1 overshoots by less than half a turn unless the
    arm turns faster than π/control_dt; the current sensor saturates at ±current_range; the
    extension sensor rounds to its resolution. Reset options that would widen these bounds
    raise ``InvalidOptionError``: the spaces are fixed at construction.

    ## Rewards
    Per step, scaled by ``control_dt`` so that returns are per second of simulated time and
    compare across control periods::

        cost   = w1·θ1² + w2·Δθ2² + wi·u²          (measured angles, applied command u [A])
        reward = control_dt · (2 − min(cost, 1))

    with (w1, w2, wi) = ``reward_weights`` = (0.01, 1.0, 0.01), the LQR weights Q = diag(1, ·,
    100, ·), r = 1 of Table 2 divided by 100, and Δθ2 = θ2 (balance, swingup: the measured θ2,
    wrapped to [-π, π), so upright is 0) or wrap(θ2 − π) (hanging).
    Every step alive earns at least ``control_dt``, and termination forfeits all later reward,
    so falling early never pays. In the swing-up task a hanging pendulum earns ``control_dt``
    per step (cost min(π², 1) = 1) and one upright at rest with the arm at 0 up to
    2·``control_dt``, the most any step can earn, so no motion (spinning through upright
    included: it spends most of each turn at |θ2| > 1 rad, where the cost is clipped at 1)
    earns more than balancing. The reward is flat for |θ2| ≳ 1 rad: a learner swinging up from
    hanging sees no gradient until the pendulum gets within about 1 rad of upright. Velocities are left out: their backward differences carry
    quantization noise that would make the reward depend on the sensor model. A 20 s episode
    kept perfectly upright returns 40.

    ## Starting state
    ``task="balance"``: θ1, θ2 ~ U(-0.05, 0.05) rad, θ̇1, θ̇2 ~ U(-0.05, 0.05) rad/s, at rest
    extension d*(0). ``task="hanging"``: at rest hanging down (θ2 = π). ``task="swingup"``:
    hanging, perturbed by the balance task's draws: θ1, θ̇1, θ̇2 ~ U(-0.05, 0.05) and
    θ2 = π + U(-0.05, 0.05) (``init_noise``; the same four draws of the env's generator, in the
    same order, with π added to θ2). ``options["state"]`` sets [θ1, θ̇1, θ2, θ̇2] exactly. On
    the hardware backend the initial state only says which position to wait for: hanging
    (hanging, swingup) means no operator, the reset waits until the pendulum hangs still.

    ## Episode end
    Termination: |θ2| > ``theta2_limit`` (balance task only, default 0.5 rad), or
    |θ1| > ``arm_travel`` (default π rad; every task, the only one of hanging and swingup).
    Truncation: after ``episode_seconds`` of simulated time
    (default 20 s), whatever the control period: ``round(episode_seconds / control_dt)``
    steps, which ``env.spec.max_episode_steps`` reports (1000 at ``control_dt=0.02``). The env
    truncates itself, so ``gym.make``, ``gym.make_vec`` (every mode) and the class used
    directly end at the same step, and ``gym.make`` adds no ``TimeLimit``. A
    ``max_episode_steps`` passed to ``gym.make`` adds gymnasium's ``TimeLimit``, which can
    only end an episode earlier; for longer episodes pass ``episode_seconds`` (``None``: never
    truncate).

    ## Arguments
    ``gym.make("RotaryPendulumExtensible-v0", **kwargs)`` with

    - ``task``: ``"balance"`` (default), ``"hanging"`` or ``"swingup"`` (start hanging, reward
      upright, no θ2 termination).
    - ``obs_mode``: ``"state"`` (default) or ``"sensors"``.
    - ``sensors``: ``"realistic"`` (default: 4096-count encoders, 0.02 A noise, 0.01 A offset),
      ``"ideal"``, a ``SensorParams`` or a mapping of ``SensorParams`` fields that change the
      realistic model (``{"current_noise_std": 0.05}``: the form YAML files and rl-zoo's
      ``--env-kwargs`` give).
    - ``params``: a ``PlantParams`` or a mapping of its fields that change the default
      (``{"torque_constant": 0.4}``); default Table 1 at d = 0 (``docs/geometry.md``). Unknown
      field names and impossible values raise ``InvalidOptionError`` naming the field.
    - ``episode_seconds`` [s]: episode length in simulated time, default 20; ``None`` never
      truncates (see Episode end).
    - ``control_dt`` [s], default 1e-3; ``physics_dt`` [s], default 1e-3 (the paper's T).
      ``control_dt`` must be an integer multiple of ``physics_dt`` (else ``ValueError``).
    - ``extension``: the default extension profile (``rip_env.extension``), default constant 0.
    - ``theta2_limit`` [rad], ``reward_weights`` (w1, w2, wi), ``init_noise`` [rad, rad/s].
    - ``render_mode``: ``"rgb_array"``, ``"rgb_array_list"`` or ``"human"`` (needs pygame:
      ``pip install rip-env[render]``). Frames are drawn at ``render_fps`` (50) frames per
      second of *simulated* time: ``"human"`` shows every k-th step (k = 1 / (50·control_dt),
      20 at 1 ms) and waits so that the window runs in real time; ``"rgb_array_list"`` collects
      those frames and ``render()`` returns the ones drawn since its last call, which is what
      ``gymnasium.wrappers.RecordVideo`` needs for a real-time video (50 frames per simulated
      second; the frames of a 20 s episode take 1000 × 1.2 MB); ``"rgb_array"`` draws the
      current state at every ``render()`` call. Each frame shows the simulated time, θ1, θ2,
      d, its target and the current (``rip_env.render``).
    - ``backend``: ``"sim"`` (default) or ``"hardware"`` with ``port=`` and the bridge's
      keyword arguments (``rip_env.hardware``).

    ``reset(seed=..., options=...)`` options: ``state`` (4 numbers), ``extension`` (a number [m]
    or a profile mapping), ``params`` (PlantParams field overrides for this episode),
    ``randomize`` (field → (low, high), drawn uniformly from the env's generator),
    ``sensors`` (SensorParams field overrides) and ``disturbances`` (below). Unknown keys,
    ill-typed or impossible values, an extension outside the stroke, |θ1| > arm_travel in
    ``state`` and overrides that would widen the observation bounds raise
    ``InvalidOptionError`` (a ``ValueError``). Options act in the episode they start: a reset
    without them gives the constructor's plant, sensors and profile, and no disturbances.

    ## Disturbances
    ``options["disturbances"]``: a list of mappings, times [s] of simulated time since the
    reset (simulated backend only; ``rip_env.disturbances`` and ``docs/disturbances.md`` give
    every rule):

    - ``{"kind": "tap", "time": t, "impulse": J}``: impulse J [N·m·s] on the pendulum joint,
      the exact velocity jump Δ[θ̇1, θ̇2] = M(θ2, d)⁻¹·[0, J] at the start of the first
      control period from t;
    - ``{"kind": "current_pulse", "time": t, "duration": τ, "current": A}``: A [A] added to
      the command, before the saturation, in the periods that start in [t, t + τ);
    - ``{"kind": "torque_noise", "std": s, "time": 0, "duration": None, "joint": "arm"}``:
      white torque N(0, s²) [N·m] per period on ``"arm"`` or ``"pendulum"``, drawn from the
      env's generator, applied as the impulse τ·control_dt at the period's start;
    - ``{"kind": "sensor_dropout", "time": t, "duration": τ}``: measurements taken in
      [t, t + τ) repeat the previous θ1, θ2 readings;
    - ``{"kind": "sensor_delay", "time": t, "duration": τ, "delay": δ}``: measurements taken
      in [t, t + τ) report the readings of δ earlier (a whole number of periods);
    - ``{"kind": "drift", "param": p, "rate": r, "time": 0}``: friction p (``arm_viscous``,
      ``pendulum_viscous``, ``arm_coulomb``) times max(0, 1 + r·(t' − t)) from each period
      start t' >= t.

    Keys shown with a value are optional with that default. Unknown kinds or keys, missing
    keys, non-numbers, NaN, negative times, non-positive durations and a delay that is not a
    whole number of periods raise ``InvalidOptionError`` naming the spec and the key. An
    episode without disturbances runs exactly as before (no ``disturbance`` info key).

    ## Info
    Every step: ``time`` [s], ``extension_target`` [m]. Simulated backend also: ``sigma`` (true
    σ at the true extension, shape (6,)), ``extension`` (true d [m]), ``extension_rate`` [m/s],
    ``state`` (true [θ1, θ̇1, θ2, θ̇2]) and ``current`` (true motor current [A]); ``sigma``
    includes drifting frictions. Hardware backend instead: ``flags`` (device status bits) and
    ``link`` (fault counters of the bridge, ``docs/hardware.md``). In an episode with
    disturbances, ``disturbance``: what the last control period applied (at the reset:
    nothing), a dict of ``active`` (bool per spec: the specs that acted), ``current`` [A]
    (pulses), ``torque`` [N·m] (noise, [arm, pendulum]), ``tap`` [N·m·s], ``velocity_jump``
    [rad/s] (Δ[θ̇1, θ̇2] of taps and noise), ``dropout`` (bool), ``delay`` [s] (of this
    measurement) and ``friction`` ([arm_viscous, pendulum_viscous, arm_coulomb] in effect).

    ## Version history
    - v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array", "rgb_array_list"], "render_fps": 50}

    def __init__(
        self,
        task: str = "balance",
        obs_mode: str = "state",
        sensors: str | SensorParams | Mapping[str, Any] = "realistic",
        params: PlantParams | Mapping[str, Any] | None = None,
        control_dt: float = 1e-3,
        physics_dt: float = 1e-3,
        extension: Mapping[str, Any] | float = 0.0,
        theta2_limit: float = 0.5,
        reward_weights: tuple[float, float, float] = (0.01, 1.0, 0.01),
        init_noise: float = 0.05,
        render_mode: str | None = None,
        episode_seconds: float | None = EPISODE_SECONDS,
        backend: str = "sim",
        **backend_kwargs: Any,
    ) -> None:
        if task not in TASKS:
            raise InvalidOptionError(f"task: expected one of {TASKS}, found {task!r}")
        if obs_mode not in OBS_MODES:
            raise InvalidOptionError(f"obs_mode: expected one of {OBS_MODES}, found {obs_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidOptionError(
                f"render_mode: expected None or one of {self.metadata['render_modes']}, found {render_mode!r}"
            )
        params = _plant_params(params)
        if isinstance(theta2_limit, bool) or not (
            isinstance(theta2_limit, (int, float)) and 0 < theta2_limit <= math.pi
        ):
            raise InvalidOptionError(f"theta2_limit: expected a number in (0, π] rad, found {theta2_limit!r}")
        w = np.asarray(reward_weights, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise InvalidOptionError(
                f"reward_weights: expected 3 finite non-negative numbers, found {reward_weights!r}"
            )
        if isinstance(init_noise, bool) or not (isinstance(init_noise, (int, float)) and 0 <= init_noise < 1):
            raise InvalidOptionError(f"init_noise: expected a number in [0, 1), found {init_noise!r}")
        self.task = task
        self.obs_mode = obs_mode
        self.params = params
        self.sensor_params = _sensor_params(sensors)
        self.theta2_limit = float(theta2_limit)
        self.reward_weights = (float(w[0]), float(w[1]), float(w[2]))
        self.init_noise = float(init_noise)
        self.render_mode = render_mode
        self.backend_name = backend
        self._backend: Backend = self._make_backend(backend, control_dt, physics_dt, backend_kwargs)
        self.control_dt = self._backend.control_dt
        self.params = self._with_backend_limits(self.params)
        self.episode_seconds = None if episode_seconds is None else float(episode_seconds)
        self.max_episode_steps: int | None = episode_steps(episode_seconds, self.control_dt)
        """Steps per episode (``episode_seconds / control_dt``); ``None``: no limit."""
        self._elapsed = 0
        fps = float(self.metadata["render_fps"])
        self._frame_every = max(1, round(1.0 / (fps * self.control_dt)))
        self._frames: list[NDArray[np.uint8]] = []
        self._default_extension = extension
        # Validate the default profile now, not at the first reset.
        parse_extension(extension, self.params.stroke, np.random.default_rng(0))

        i_max, stroke, travel = self.params.current_max, self.params.stroke, self.params.arm_travel
        self.action_space = spaces.Box(-i_max, i_max, shape=(1,), dtype=np.float32)
        low, high = self._obs_bounds(stroke, travel, self.sensor_params)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

        self._episode_params = self.params
        self._profile: ExtensionProfile = constant(0.0)
        self._last: Measurement | None = None
        self._obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        self._u = 0.0
        self._renderer: Any = None
        self._disturbances: Disturbances | None = None

    # ------------------------------------------------------------------ construction
    def _make_backend(
        self, backend: str, control_dt: float, physics_dt: float, kwargs: dict[str, Any]
    ) -> Backend:
        if backend == "sim":
            if kwargs:
                raise InvalidOptionError(
                    f"unknown argument(s) {sorted(kwargs)} for the simulated backend"
                )
            from rip_env.backends.sim import SimBackend

            return SimBackend(self.params, self.sensor_params, control_dt, physics_dt)
        if backend == "hardware":
            from rip_env.hardware.bridge import HardwareBackend

            return HardwareBackend(control_dt=control_dt, **kwargs)
        raise InvalidOptionError(f"backend: expected 'sim' or 'hardware', found {backend!r}")

    def _obs_bounds(
        self, stroke: float, arm_travel: float, sensors: SensorParams
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Bounds (low, high) of the observation for a plant of this stroke [m], arm travel
        [rad] and sensor model, in the order of ``obs_mode`` (class docstring)."""
        # The episode ends once |θ1| > arm_travel, so the last sample overshoots by less than
        # half a turn unless the arm turns faster than π/control_dt (3142 rad/s at 1 ms).
        th1 = arm_travel + math.pi
        w1 = 2.0 * th1 / self.control_dt
        # θ2 is wrapped to [-π, π) and its difference wrapped again: at most π per sample.
        w2 = math.pi / self.control_dt
        i = sensors.current_range
        d = stroke + 0.5 * sensors.extension_resolution
        if self.obs_mode == "state":
            low = [-th1, -w1, -math.pi, -w2, 0.0, -i]
            high = [th1, w1, math.pi, w2, d, i]
        else:
            low, high = [-th1, -math.pi, -i, 0.0], [th1, math.pi, i, d]
        return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)

    def _with_backend_limits(self, params: PlantParams) -> PlantParams:
        """``params`` with the backend's limits (a device announces its own: they drive the
        spaces, the clamp and the termination); ``params`` itself where they agree."""
        lim = self._backend.limits()
        if (params.current_max, params.stroke, params.arm_travel) == tuple(lim):
            return params
        try:
            return params.replace(current_max=float(lim.current_max), stroke=float(lim.stroke),
                                  arm_travel=float(lim.arm_travel))
        except InvalidParameterError as e:
            self._backend.close()
            raise InvalidOptionError(f"backend limits {lim}: {e}") from e

    # ------------------------------------------------------------------ reset
    def _episode_plant(self, options: Mapping[str, Any]) -> tuple[PlantParams, SensorParams]:
        params, sensors = self.params, self.sensor_params
        try:
            if "params" in options:
                params = params.replace(**dict(_mapping(options, "params")))
            if "randomize" in options:
                draws: dict[str, float] = {}
                for name, bounds in _mapping(options, "randomize").items():
                    expected = f"randomize[{name!r}]: expected finite (low, high) with low <= high"
                    try:
                        b = np.asarray(bounds, dtype=float)
                    except (TypeError, ValueError) as e:
                        raise InvalidOptionError(f"{expected}, found {bounds!r}") from e
                    if b.shape != (2,) or not np.all(np.isfinite(b)) or b[0] > b[1]:
                        raise InvalidOptionError(f"{expected}, found {bounds!r}")
                    draws[name] = float(self.np_random.uniform(b[0], b[1]))
                params = params.replace(**draws)
            if "sensors" in options:
                sensors = sensors.replace(**dict(_mapping(options, "sensors")))
        except InvalidParameterError as e:
            raise InvalidOptionError(f"reset options: {e}") from e
        except TypeError as e:
            raise InvalidOptionError(f"reset options: {e}") from e
        return params, sensors

    def _check_within_space(self, params: PlantParams, sensors: SensorParams) -> None:
        """Refuse episode overrides whose observations could leave the fixed observation space."""
        low, high = self._obs_bounds(params.stroke, params.arm_travel, sensors)
        if np.any(low < self.observation_space.low) or np.any(high > self.observation_space.high):
            raise InvalidOptionError(
                "reset options: expected stroke, arm_travel, current_range and "
                "extension_resolution no larger than at construction (the observation space is "
                f"fixed then: bounds {self.observation_space.high.tolist()}), found "
                f"stroke={params.stroke!r}, arm_travel={params.arm_travel!r}, "
                f"current_range={sensors.current_range!r}, "
                f"extension_resolution={sensors.extension_resolution!r}; pass larger values to "
                "the constructor instead"
            )

    def _initial_state(self, options: Mapping[str, Any]) -> NDArray[np.float64]:
        if "state" in options:
            try:
                s = np.asarray(options["state"], dtype=float)
            except (TypeError, ValueError) as e:
                raise InvalidOptionError(f"options['state']: expected 4 numbers, found {options['state']!r}") from e
            if s.shape != (4,) or not np.all(np.isfinite(s)):
                raise InvalidOptionError(
                    f"options['state']: expected 4 finite numbers [θ1, θ̇1, θ2, θ̇2], found {options['state']!r}"
                )
            travel = self._episode_params.arm_travel
            if abs(s[0]) > travel:
                raise InvalidOptionError(
                    f"options['state']: expected |θ1| <= arm_travel = {travel!r} rad, found θ1 = {float(s[0])!r}"
                )
            return s.copy()
        if self.task == "hanging":
            return np.array([0.0, 0.0, math.pi, 0.0])
        x = self.np_random.uniform(-self.init_noise, self.init_noise, size=4)
        if self.task == "swingup":
            # Hanging: the vector env's reset kernel adds the same offset (rip_env.core).
            x = x + np.array([0.0, 0.0, math.pi, 0.0])
        return x

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = {} if options is None else options
        if not isinstance(options, Mapping):
            raise InvalidOptionError(f"options: expected a mapping, found {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise InvalidOptionError(
                f"unknown reset option(s) {unknown}; expected some of {list(RESET_OPTIONS)}"
            )
        sim_only = [
            k for k in ("params", "randomize", "sensors", "state", "disturbances") if k in options
        ]
        overrides = self._backend.plant_overrides
        if sim_only and not overrides:
            raise InvalidOptionError(
                f"reset option(s) {sim_only} only exist on the simulated backend"
            )
        params, sensors = self._episode_plant(options)
        self._check_within_space(params, sensors)
        # Validated before the episode's profile, state and plant are set.
        specs = parse_disturbances(options.get("disturbances"))
        self._disturbances = Disturbances(specs, self.control_dt, params) if specs else None
        self._episode_params = params
        self._profile = parse_extension(
            options.get("extension", self._default_extension), params.stroke, self.np_random
        )
        x0 = self._initial_state(options)
        m = self._backend.reset(
            self.np_random, x0, self._profile.target(0.0),
            params if overrides else None, sensors if overrides else None,
        )
        self._last = m
        self._u = 0.0
        self._elapsed = 0
        if self._disturbances is not None:
            self._disturbances.start((m.theta1, m.theta2, m.current, m.extension))
        self._fill_obs(m, 0.0, 0.0)
        if not self._step_kernel_ready:
            # compile (or load) step's task kernel at the first reset, on a scratch observation:
            # with the hardware backend a first compilation inside step would hold the next
            # command past the device's watchdog (tests/test_no_midrun_compile.py)
            evaluate(self._task(), m.theta1, m.theta2, m.theta1, m.theta2, m.current, m.extension, 0.0,
                     np.empty_like(self._obs))
            self._step_kernel_ready = True
        self._frames = []
        if self.render_mode in ("human", "rgb_array_list"):
            self._render_frame()
        return self._obs.copy(), self._info(m, self._profile.target(0.0))

    # ------------------------------------------------------------------ step
    _step_kernel_ready = False
    """Whether this env's reset has compiled (or loaded) step's task kernel (see reset)."""
    # Cached per episode: the task configuration (it holds the episode's arm travel) and σ at
    # the last true extension, which stays constant between extension moves.
    _task_cfg_for: PlantParams | None = None
    _task_cfg: NDArray[np.float64] = np.zeros(0)
    _sigma_for: PlantParams | None = None
    _sigma_d: float = math.nan
    _sigma: NDArray[np.float64] = np.zeros(0)

    def _task(self) -> NDArray[np.float64]:
        """The ``rip_env.task`` configuration vector of this episode."""
        if self._task_cfg_for is not self._episode_params:
            self._task_cfg = task_config(
                self.control_dt, self.reward_weights, self.theta2_limit,
                self._episode_params.arm_travel, self.task, self.obs_mode == "state",
            )
            self._task_cfg_for = self._episode_params
        return self._task_cfg

    def _fill_obs(self, m: Measurement, w1: float, w2: float) -> None:
        write_observation(
            self._task(), m.theta1, w1, m.theta2, w2, m.current, m.extension, self._obs
        )

    def _info(self, m: Measurement, target: float) -> dict[str, Any]:
        info: dict[str, Any] = {"time": m.time, "extension_target": target}
        truth = self._backend.truth()
        if truth is not None:
            d = truth.extension
            if d != self._sigma_d or self._sigma_for is not self._episode_params:
                self._sigma = sigma(self._episode_params, d)
                self._sigma_d, self._sigma_for = d, self._episode_params
            info["sigma"] = self._sigma.copy()
            if self._disturbances is not None and self._disturbances.drifts:
                # σ4, σ5, σ6 of the drifting frictions: the coefficients the plant runs with.
                info["sigma"][3:6] = self._backend.state().c[K_S4:K_S6 + 1]  # type: ignore[attr-defined]
            info["extension"] = d
            info["extension_rate"] = truth.extension_rate
            info["state"] = truth.state
            info["current"] = truth.current
        else:
            info["flags"] = m.flags
            # A hardware backend adds its link counters (docs/hardware.md).
            info.update(self._backend.extra_info())
        if self._disturbances is not None:
            info["disturbance"] = self._disturbances.info()
        return info

    @staticmethod
    def _command(action: Any) -> float:
        # Fast path for what agents send (a float array of shape (1,)); everything else takes
        # the general checks below, which give the same value or the same error.
        if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":
            u = float(action[0])
            if math.isfinite(u):
                return u
        try:
            a = np.asarray(action)
        except (TypeError, ValueError) as e:
            raise InvalidActionError(f"action: expected a numeric array of shape (1,), found {action!r}") from e
        # Strings, None, objects, complex numbers and booleans are not currents.
        if a.dtype.kind not in "iuf":
            raise InvalidActionError(
                f"action: expected a real numeric array of shape (1,), found {action!r} (dtype {a.dtype})"
            )
        if a.shape != (1,) and a.shape != ():
            raise InvalidActionError(f"action: expected shape (1,), found shape {a.shape}")
        u = float(a.reshape(-1)[0])
        if not math.isfinite(u):
            raise InvalidActionError(f"action: expected a finite current [A], found {u!r}")
        return u

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        prev = self._last
        if prev is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        u_cmd = self._command(action)
        dist = self._disturbances
        if dist is not None:
            # Drift, impulses and the pulse current of this period (rip_env.disturbances).
            st = self._backend.state()  # type: ignore[attr-defined]  (simulated: reset checked)
            offset = dist.before_step(self._elapsed, self.np_random, st.c, st.x, st.ext)
            if offset:
                u_cmd += offset
        i_max = self._episode_params.current_max
        u = min(max(u_cmd, -i_max), i_max)
        target = self._profile.target(prev.time)
        m = self._backend.step(u, target)
        if dist is not None and dist.sensors:
            th1, th2, i, d = dist.measure(
                self._elapsed + 1, (m.theta1, m.theta2, m.current, m.extension)
            )
            m = Measurement(m.time, th1, th2, i, d, m.flags)
        # Observation (backward differences), reward and termination: rip_env.task, shared
        # with the vector env and every backend.
        reward, terminated = evaluate(
            self._task(), prev.theta1, prev.theta2, m.theta1, m.theta2, m.current,
            m.extension, u, self._obs,
        )
        self._last = m
        self._u = u
        self._elapsed += 1
        truncated = self.max_episode_steps is not None and self._elapsed >= self.max_episode_steps
        if self.render_mode in ("human", "rgb_array_list") and self._elapsed % self._frame_every == 0:
            self._render_frame()
        return self._obs.copy(), reward, terminated, truncated, self._info(m, target)

    # ------------------------------------------------------------------ render / close
    def render(self) -> NDArray[np.uint8] | list[NDArray[np.uint8]] | None:
        """The frame (``"rgb_array"``), the frames since the last call (``"rgb_array_list"``)
        or ``None`` (``"human"``: the window is drawn by ``step`` at ``render_fps`` of
        simulated time)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self.render_mode == "rgb_array_list":
            if self._last is None:
                raise gym.error.ResetNeeded("call reset() before render()")
            frames, self._frames = self._frames, []
            return frames
        return self._render_frame()

    def _render_frame(self) -> NDArray[np.uint8] | None:
        """Draw the current state; keep the frame in ``"rgb_array_list"`` mode."""
        if self._renderer is None:
            from rip_env.render import Renderer

            mode = "rgb_array" if self.render_mode == "rgb_array_list" else str(self.render_mode)
            self._renderer = Renderer(mode, self.metadata["render_fps"])
        m = self._last
        if m is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        truth = self._backend.truth()
        th1, th2, d = (
            (float(truth.state[0]), float(truth.state[2]), truth.extension)
            if truth is not None
            else (m.theta1, m.theta2, m.extension)
        )
        frame = self._renderer.draw(
            th1, th2, d, self._episode_params, self._u,
            time=m.time, extension_target=self._profile.target(m.time),
        )
        if self.render_mode == "rgb_array_list" and frame is not None:
            self._frames.append(frame)
        return frame

    def close(self) -> None:
        self._backend.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def spec(self) -> EnvSpec | None:
        """The ``EnvSpec`` that ``gym.make`` set, with ``max_episode_steps`` filled in from
        ``episode_seconds`` and ``control_dt`` (gymnasium registers one number for every
        control period; this env's horizon is in seconds)."""
        return self._spec

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        steps = getattr(self, "max_episode_steps", None)
        if value is not None and value.max_episode_steps is None and steps is not None:
            value = dataclasses.replace(value, max_episode_steps=steps)
        self._spec = value

    _spec: EnvSpec | None = None

    @property
    def episode_params(self) -> PlantParams:
        """The plant parameters of the current episode (after overrides and randomization)."""
        return self._episode_params

    @property
    def backend(self) -> Backend:
        """The backend behind this env (``SimBackend`` or ``HardwareBackend``)."""
        return self._backend

    def __getstate__(self) -> dict[str, Any]:
        # Renderers and hardware ports do not pickle; a copied env starts without them.
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

