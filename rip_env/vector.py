"""``RotaryPendulumExtensible-v0`` as a vector env: N simulated plants stepped by one kernel.

``gym.make_vec("RotaryPendulumExtensible-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds ``RotaryPendulumExtensibleVectorEnv``. Env k of a vector env behaves exactly like a
single env (``gym.make("RotaryPendulumExtensible-v0")``, same arguments) reset with seed s + k
and driven by the same actions, including its autoresets: same observations, rewards,
terminations, truncations and info values (``sigma`` to rounding, see below).

How: a reset called by the user goes through a private single env per slot
(``RotaryPendulumExtensibleEnv``), so options, randomization, seeding and the generator's
draws are the single env's own code; the slot's simulator state is then copied into batch
arrays (layout in ``rip_env.core``). Every step is one call of ``rip_env.core.batch_step``.
Each env's own generator draws, from within the kernel, what the single env would draw, in
the same order (its PCG64 state is a column of one array that the kernel steps itself, handed
back to the Generator around every draw from Python: ``rip_env.bitgen``): one uniform per step
for the sensor noise, and at an autoreset (no options) of an env done at the previous step the
initial state's four uniforms and the first measurement's noise; the default episodes (plant,
sensor, task and profile rows cached at construction) give the first measurements,
observations and info rows. Only
envs whose default profile draws from the generator (``random_steps``) autoreset through
their single env, after the kernel call. Per env, the step runs the extension profile, the
plant (``rip_env.dynamics.advance_columns``: each plant through ``rip_env.dynamics.substep``,
as the single env's ``advance``), the sensor kernel and the task kernels that the single env
runs through its backend. Physics and task logic exist once. The
batch arrays hold one env per column and the loops over envs compile to SIMD code
(``rip_env.simd``), each lane computing what the scalar code computes for one env, so the
results stay bit-identical.

Autoreset follows Gymnasium's ``AutoresetMode.NEXT_STEP`` (as ``CartPoleVectorEnv``): the step
after an env terminates or truncates resets it, ignores its action and returns its reset
observation with reward 0, ``terminated = truncated = False`` and its reset info.

With ``parallel=True`` the env loop runs on numba's threads (``NUMBA_NUM_THREADS``, default
all cores); with ``parallel=False`` on the calling thread alone. The envs are independent, so
the results do not depend on the thread count. Which is faster depends on the machine's load:
on a 2-core VM with the machine to itself the threads made a step at 4096 and 16384 envs
1.1-1.9× faster, while two processes stepping a vector env each on them at once made 0.02-0.37
of the steps of two on one thread (``benchmarks/perf_env.py``, threads and contention rows).
The default, ``parallel="auto"``, therefore times both kernels in turn and runs the faster
(``rip_env.faster_of.FasterOf``: 8 steps of each, again after 1000 steps and ever more rarely
while the choice holds, at once when the threaded steps slow down), from ``AUTO_MIN_ENVS``
envs up and where numba has two or more threads and the process two or more CPUs; below that
it is one thread (the blocks of ``rip_env.core.BLOCK`` envs are too few to share). Its first
step then compiles (or loads from numba's cache) both kernels. ``threads_in_use`` says which
kernel the steps between probes run. Without JIT (``NUMBA_DISABLE_JIT=1``) the results are the
same, much slower, on one thread.

Memory: each env's batch state is under 1 KiB, plus its private single env.

The first step compiles the batch kernel unless numba's on-disk cache holds it from an
earlier run (then it loads in a fraction of a second); ``benchmarks/cold_start.py`` measures
both.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from rip_env import EPISODE_SECONDS
from rip_env.backends.base import Measurement
from rip_env.backends.sim import SimBackend
from rip_env.bitgen import pcg64_load, pcg64_store
from rip_env.core import N_INFO, batch_step, batch_step_parallel, first_nonfinite
from rip_env.disturbances import INFO_KEYS, Disturbances
from rip_env.env import RotaryPendulumExtensibleEnv, episode_steps
from rip_env.errors import InvalidActionError, InvalidOptionError
from rip_env.extension import parse_extension
from rip_env.faster_of import FasterOf
from rip_env.dynamics import current_decay
from rip_env.params import K_IMAX, K_TAU_I, PlantParams, SensorParams, kernel_coefficients
from rip_env.sensors import sensor_coefficients
from rip_env.simd import compile_wide, compiled_entry
from rip_env.task import evaluate

_PER_ENV_OPTIONS = ("extension", "params", "randomize", "sensors")

AUTO_MIN_ENVS = 1024
"""Fewest envs for which ``parallel="auto"`` times the threaded kernel at all (4 blocks of
``rip_env.core.BLOCK``); below, one thread."""


def _threads_available() -> bool:
    """Whether threads can pay: JIT on, numba set to two or more threads and the process
    allowed on two or more CPUs."""
    import numba

    if numba.config.DISABLE_JIT or numba.get_num_threads() < 2:
        return False
    affinity = getattr(os, "sched_getaffinity", None)
    return affinity is None or len(affinity(0)) >= 2

# Rows of the per-step info array (rip_env.core.write_info) and the info key of each.
_INFO_ROWS: tuple[tuple[str, slice | int], ...] = (
    ("time", 0),
    ("extension_target", 1),
    ("sigma", slice(2, 8)),
    ("extension", 8),
    ("extension_rate", 9),
    ("state", slice(10, 14)),
    ("current", 14),
)


def _per_env_disturbances(value: Any) -> bool:
    """Whether a ``disturbances`` option is per env: a list of lists (or ``None``s) rather
    than one list of disturbance mappings."""
    return (
        isinstance(value, (list, tuple))
        and len(value) > 0
        and all(v is None or isinstance(v, (list, tuple)) for v in value)
    )


class RotaryPendulumExtensibleVectorEnv(VectorEnv):
    """N independent simulated rotary pendulums with extensible links, stepped together.

    Parameters
    ----------
    num_envs
        N, the number of envs (>= 1).
    task, obs_mode, sensors, params, control_dt, physics_dt, theta2_limit, reward_weights, init_noise, episode_seconds
        As for ``RotaryPendulumExtensibleEnv`` (its class docstring is the manual), shared by
        all envs: ``params`` and ``sensors`` also as mappings of fields, episodes of
        ``episode_seconds`` (default 20 s) of simulated time.
    extension
        The default extension profile: one spec (a number [m] or a profile mapping,
        ``rip_env.extension``) for all envs, or a list of N specs, one per env.
    max_episode_steps
        An extra step limit (as a ``TimeLimit`` on the single env, it can only end an episode
        earlier); ``None`` (default): the episode ends after ``episode_seconds`` alone. The
        effective limit is ``self.max_episode_steps``: 20 s / control_dt by default, the step
        at which the single env truncates.
    render_mode
        ``None`` or ``"rgb_array"``: ``render()`` returns a list of N frames, one per env, of
        the single env's drawing (as ``CartPoleVectorEnv``); needs pygame.
    parallel
        ``True``: run the env loop on numba's threads; ``False``: on the calling thread;
        ``"auto"`` (default): whichever of the two is faster, timed while stepping (module
        docstring).

    Spaces: ``single_action_space`` ``Box(-i_max, i_max, (1,))`` and ``action_space`` its batch
    (N, 1); observations (N, 6) or (N, 4) float32 in the single env's layout. Rewards are
    float64 (N,), terminations and truncations bool (N,).

    ``reset(seed=..., options=...)``: ``seed`` an int s (env k gets s + k), a list of N ints or
    None; ``options`` the single env's options, each either for all envs or per env:
    ``extension``, ``params``, ``randomize``, ``sensors`` as a list of N values, ``state`` as an
    (N, 4) array, ``disturbances`` (``rip_env.disturbances``) as a list of N lists (each a list
    of disturbance mappings, or ``None``; a list of mappings is for every env). Info is a dict of arrays with the single env's keys (``time`` (N,),
    ``extension_target`` (N,), ``sigma`` (N, 6), ``extension`` (N,), ``extension_rate`` (N,),
    ``state`` (N, 4), ``current`` (N,)), each with its ``_key`` mask (all True), as
    ``SyncVectorEnv`` builds them. ``sigma`` comes from the kernels' σ(d) polynomials and equals
    the single env's ``rip_env.params.sigma`` to a few ulp.

    Disturbances act on the batch columns through each env's ``rip_env.disturbances.Disturbances``
    (the single env's own object and code, before and after the kernel call), so env k stays
    bit-identical to its single env; an autoreset starts a default episode, without them.
    While an episode of some env has disturbances, info has ``disturbance``, a dict of the
    single env's keys with arrays of N rows (``active`` padded with False to the longest spec
    list), each with its ``_key`` mask, and ``_disturbance``, True for the envs whose episode
    has disturbances (zeros elsewhere), as ``SyncVectorEnv`` builds a nested info. Those envs
    cost some Python per step (about 10 µs each); the others none.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "balance",
        obs_mode: str = "state",
        sensors: str | SensorParams = "realistic",
        params: PlantParams | None = None,
        control_dt: float = 1e-3,
        physics_dt: float = 1e-3,
        extension: Mapping[str, Any] | float | Sequence[Mapping[str, Any] | float] = 0.0,
        theta2_limit: float = 0.5,
        reward_weights: tuple[float, float, float] = (0.01, 1.0, 0.01),
        init_noise: float = 0.05,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        parallel: bool | str = "auto",
        episode_seconds: float | None = EPISODE_SECONDS,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise InvalidOptionError(f"num_envs: expected an integer >= 1, found {num_envs!r}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise InvalidOptionError(
                f"max_episode_steps: expected None or an integer >= 1, found {max_episode_steps!r}"
            )
        if render_mode not in (None, "rgb_array"):
            raise InvalidOptionError(
                f"render_mode: expected None or 'rgb_array', found {render_mode!r}"
            )
        if not (isinstance(parallel, bool) or parallel == "auto"):
            raise InvalidOptionError(
                f"parallel: expected True, False or 'auto', found {parallel!r}"
            )
        n = int(num_envs)
        self.num_envs = n
        self.render_mode = render_mode
        self._renderer: Any = None
        extensions = self._per_env("extension", extension)
        self._envs = [
            RotaryPendulumExtensibleEnv(
                task=task, obs_mode=obs_mode, sensors=sensors, params=params,
                control_dt=control_dt, physics_dt=physics_dt, extension=extensions[k],
                theta2_limit=theta2_limit, reward_weights=reward_weights, init_noise=init_noise,
                episode_seconds=episode_seconds,
            )
            for k in range(n)
        ]
        first = self._envs[0]
        backend = first._backend
        if not isinstance(backend, SimBackend):  # pragma: no cover - the sim backend is built above
            raise InvalidOptionError("the vector env simulates; found a non-simulated backend")
        self.control_dt = first.control_dt
        self._h = backend.physics_dt
        self._n_sub = backend.n_sub
        # The single env's horizon (episode_seconds), shortened by an explicit step limit as a
        # TimeLimit would shorten the single env's.
        limits = [m for m in (first.max_episode_steps, max_episode_steps) if m is not None]
        self.max_episode_steps: int | None = int(min(limits)) if limits else None
        self.episode_seconds = first.episode_seconds
        self._max_steps = 0 if self.max_episode_steps is None else self.max_episode_steps

        self.single_action_space = first.action_space
        self.action_space = batch_space(self.single_action_space, n)
        self.single_observation_space = first.observation_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self._obs_dim = int(self.single_observation_space.shape[0])

        # Batch arrays, one env per column (layout in rip_env.core).
        st = backend.state()
        self._c = np.zeros((st.c.shape[0], n))
        self._decay = np.zeros((2, n))
        self._sc = np.zeros((st.sc.shape[0], n))
        self._x = np.zeros((4, n))
        self._ext = np.zeros((3, n))
        self._current = np.zeros(n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._out = np.zeros((4, n))
        self._held = np.zeros((4, n))
        self._delay = np.zeros(n, dtype=np.bool_)
        self._times = np.zeros((n, 1))
        self._values = np.zeros((n, 1))
        self._n_points = np.ones(n, dtype=np.int64)
        self._wave = np.zeros((n, 3))
        self._wave[:, 1] = 1.0
        self._last = np.zeros((4, n))
        # Each env's generator, taken from its single env at every reset, and its PCG64
        # state, which the kernel draws from (rip_env.bitgen). The array holds the current
        # state: a generator is brought up to date (``_to_generator``) before Python draws from
        # it, and the array takes its state back after (``_from_generator``).
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._pcg = np.zeros((4, n), dtype=np.uint64)
        self._prev_done = np.zeros(n, dtype=np.bool_)
        self._needs_reset = True
        # Per-step kernel inputs: [command A, extension target m, noise draw] per env.
        self._inputs = np.zeros((3, n))
        # The kernel's list of the envs it reset.
        self._resets = np.zeros(n, dtype=np.int64)
        # Each env's disturbances of the current episode (None: none), and the envs with some.
        self._plans: list[Disturbances | None] = [None] * n
        self._disturbed: list[int] = []
        self._mask = np.ones(n, dtype=np.bool_)
        self._mask.flags.writeable = False
        self._info_masks = {"_" + key: self._mask for key, _ in _INFO_ROWS}
        self.parallel = parallel
        # The batch kernels the steps may run (two: parallel="auto"), compiled (or loaded) at
        # the first step with rip_env.simd.compile_wide; then _call runs them: their compiled
        # code (rip_env.simd.compiled_entry), through a FasterOf for two.
        if parallel == "auto" and n >= AUTO_MIN_ENVS and _threads_available():
            self._kernels: tuple[Any, ...] = (batch_step, batch_step_parallel)
        else:
            self._kernels = (batch_step_parallel if parallel is True else batch_step,)
        self._call: Any = None
        self._default_episodes()

    _faster_of_options: Mapping[str, Any] = MappingProxyType({})
    """Keyword arguments of the ``FasterOf`` of ``parallel="auto"`` (tests set them)."""

    @property
    def threads_in_use(self) -> bool:
        """Whether the steps run on numba's threads: ``parallel=True``, or ``"auto"`` where its
        last timing found the threads faster (module docstring; False before the first step)."""
        if isinstance(self._call, FasterOf):
            return self._call.chosen == 1
        return self._kernels == (batch_step_parallel,)

    def __getstate__(self) -> dict[str, Any]:
        # compiled code does not pickle: a copy compiles (loads) its kernels at its first step
        state = self.__dict__.copy()
        state["_call"] = None
        return state

    def _default_episodes(self) -> None:
        """Cache what a reset without options gives each env, for the batched autoreset.

        A single env reset without options takes its constructor's plant, sensors, task and
        default extension profile and draws, from its generator, the initial state
        (``uniform(-init_noise, init_noise, 4)``, balance and swingup tasks; swingup adds π to
        θ2) and one noise draw. Env
        k's rows of that default episode are kept here; at an autoreset the batch kernel draws
        those numbers from env k's generator in the same order and writes the episode
        (``rip_env.core.reset_columns``), without the private single env. Envs whose default
        profile draws from the generator itself (``random_steps``) keep resetting through
        their single env.
        """
        n = self.num_envs
        first = self._envs[0]
        self._c0 = np.stack([kernel_coefficients(env.params) for env in self._envs], axis=1)
        self._decay0 = np.array(
            [current_decay(env.params.current_time_constant, self._h) for env in self._envs]
        ).T.copy()
        self._sc0 = np.stack([sensor_coefficients(env.sensor_params) for env in self._envs], axis=1)
        self._delay0 = np.array([bool(env.sensor_params.delay_samples) for env in self._envs])
        # One task configuration for all envs: they share the constructor's task arguments.
        self._cfg = self._envs[0]._task().copy()
        profiles = []
        fast = np.zeros(n, dtype=np.bool_)
        for k, env in enumerate(self._envs):
            # A profile that leaves a probe generator untouched draws nothing at a reset.
            probe = np.random.default_rng(0)
            before = probe.bit_generator.state
            profile = parse_extension(env._default_extension, env.params.stroke, probe)
            target = profile.target(0.0)
            fast[k] = probe.bit_generator.state == before and 0.0 <= target <= env.params.stroke
            profiles.append(profile)
        width = max(max(p.times.shape[0] for p in profiles), self._times.shape[1])
        self._times0 = np.zeros((n, width))
        self._values0 = np.zeros((n, width))
        self._n_points0 = np.ones(n, dtype=np.int64)
        self._wave0 = np.zeros((n, 3))
        self._target0 = np.zeros(n)
        for k, p in enumerate(profiles):
            m = p.times.shape[0]
            self._times0[k, :m] = p.times
            self._values0[k, :m] = p.values
            self._n_points0[k] = m
            self._wave0[k] = (p.amplitude, p.period, p.phase)
            self._target0[k] = p.target(0.0) if fast[k] else 0.0
        if width > self._times.shape[1]:
            self._times = np.zeros((n, width))
            self._values = np.zeros((n, width))
        self._fast_reset = fast
        # uniform(low, high) is low + (high - low)·u for the generator's standard uniforms u;
        # the swing-up task adds its hanging offset to the draws, the hanging task draws none.
        draw_state = first.task in ("balance", "swingup")
        self._x_low = -first.init_noise
        self._x_width = first.init_noise - (-first.init_noise) if draw_state else -1.0
        self._x_fixed = (
            np.zeros(4) if first.task == "balance" else np.array([0.0, 0.0, np.pi, 0.0])
        )
        self._all_fast = bool(fast.all())

    def _to_generator(self, k: int) -> None:
        """Set env k's generator to the state the kernel left in ``_pcg`` (before Python
        draws from it)."""
        rng = self._rngs[k]
        if rng is not None:
            pcg64_store(self._pcg, k, rng)

    def _from_generator(self, k: int) -> None:
        """Take env k's generator state into ``_pcg`` (after Python drew from it)."""
        pcg64_load(cast(np.random.Generator, self._rngs[k]), self._pcg, k)

    def _autoreset_slow(
        self, n_reset: int, obs: NDArray[np.float32], info: NDArray[np.float64]
    ) -> None:
        """Reset, through their single envs, the envs the kernel listed but did not reset
        (``_default_episodes``); write their reset observations and info rows."""
        ks = self._resets[:n_reset]
        for k in ks[~self._fast_reset[ks]].tolist():
            obs[k], sub_info = self._reset_one(k, None, None)
            self._info_row(info[:, k], sub_info)

    # ------------------------------------------------------------------ options
    def _per_env(self, key: str, value: Any) -> list[Any]:
        """``value`` for each env: a list or tuple (or 1-D array) of N values is per env."""
        per_env = isinstance(value, (list, tuple)) or (
            isinstance(value, np.ndarray) and value.ndim == 1
        )
        if not per_env:
            return [value] * self.num_envs
        if len(value) != self.num_envs:
            raise InvalidOptionError(
                f"{key}: expected one value for all envs or a list of {self.num_envs}, "
                f"found a list of {len(value)}"
            )
        return list(value)

    def _split_options(self, options: Mapping[str, Any] | None) -> list[dict[str, Any] | None]:
        n = self.num_envs
        if options is None:
            return [None] * n
        if not isinstance(options, Mapping):
            raise InvalidOptionError(f"options: expected a mapping, found {options!r}")
        per: list[dict[str, Any]] = [{} for _ in range(n)]
        for key, value in options.items():
            if key in _PER_ENV_OPTIONS:
                values = self._per_env(f"options[{key!r}]", value)
            elif key == "disturbances" and _per_env_disturbances(value):
                values = self._per_env(f"options[{key!r}]", value)
            elif key == "state" and np.ndim(value) == 2:
                rows = np.asarray(value)
                if rows.shape[0] != n:
                    raise InvalidOptionError(
                        f"options['state']: expected shape (4,) or ({n}, 4), found {rows.shape}"
                    )
                values = list(rows)
            else:
                # Everything else (including unknown keys) goes to every env, whose own
                # checks then accept or refuse it with the single env's message.
                values = [value] * n
            for k in range(n):
                per[k][key] = values[k]
        return list(per)

    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + k for k in range(n)]
        if isinstance(seed, (list, tuple)) and len(seed) == n:
            return list(seed)
        raise InvalidOptionError(
            f"seed: expected None, an int or a list of {n} seeds, found {seed!r}"
        )

    # ------------------------------------------------------------------ reset
    def _reset_one(
        self, k: int, seed: int | None, options: dict[str, Any] | None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset env k through its single env and copy the simulator state into the batch."""
        env = self._envs[k]
        if seed is None:
            self._to_generator(k)  # the reset continues the generator's stream
        obs, info = env.reset(seed=seed, options=options)
        backend = cast(SimBackend, env._backend)
        st = backend.state()
        self._c[:, k] = st.c
        self._decay[:, k] = current_decay(float(st.c[K_TAU_I]), self._h)
        self._sc[:, k] = st.sc
        self._x[:, k] = st.x
        self._ext[:, k] = st.ext
        self._current[k] = st.current
        self._steps[k] = st.steps
        self._out[:, k] = st.out
        self._held[:, k] = st.held
        self._delay[k] = st.delay
        self._rngs[k] = st.rng
        self._from_generator(k)
        profile = env._profile
        m = profile.times.shape[0]
        if m > self._times.shape[1]:
            grow = m - self._times.shape[1]
            self._times = np.pad(self._times, ((0, 0), (0, grow)))
            self._values = np.pad(self._values, ((0, 0), (0, grow)))
        self._times[k, :m] = profile.times
        self._values[k, :m] = profile.values
        self._n_points[k] = m
        self._wave[k] = (profile.amplitude, profile.period, profile.phase)
        last = cast(Measurement, env._last)
        self._last[:, k] = (last.theta1, last.theta2, last.current, last.extension)
        return obs, info

    def _info_dict(self, info: NDArray[np.float64]) -> dict[str, Any]:
        """The info dict of the batch ``info`` array (``N_INFO`` rows, one env per column)."""
        out = dict(self._info_masks)
        for key, row in _INFO_ROWS:
            out[key] = info[row] if isinstance(row, int) else info[row].T
        return out

    @staticmethod
    def _info_row(column: NDArray[np.float64], info: Mapping[str, Any]) -> None:
        for key, row in _INFO_ROWS:
            column[row] = info[key]

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every env (see the class docstring for ``seed`` and ``options``)."""
        seeds = self._seeds(seed)
        per_env = self._split_options(options)
        super().reset(seed=seed if isinstance(seed, int) else None)
        obs = np.empty((self.num_envs, self._obs_dim), dtype=np.float32)
        info = np.empty((N_INFO, self.num_envs))
        for k in range(self.num_envs):
            obs[k], sub_info = self._reset_one(k, seeds[k], per_env[k])
            self._info_row(info[:, k], sub_info)
        self._prev_done[:] = False
        self._needs_reset = False
        self._plans = [env._disturbances for env in self._envs]
        self._disturbed = [k for k, plan in enumerate(self._plans) if plan is not None]
        out = self._info_dict(info)
        if self._disturbed:
            self._disturbance_info(out)
        return obs, out

    # ------------------------------------------------------------------ step
    def _actions(self, actions: Any) -> None:
        """Check the shape and type of ``actions`` and copy them into the kernel's command row
        (their finiteness is checked by the kernel, before it changes anything)."""
        n = self.num_envs
        if type(actions) is np.ndarray and actions.dtype.kind == "f":
            a = actions
        else:
            try:
                a = np.asarray(actions)
            except (TypeError, ValueError) as e:
                raise InvalidActionError(
                    f"actions: expected a numeric array of shape ({n}, 1), found {actions!r}"
                ) from e
            if a.dtype.kind not in "iuf":
                raise InvalidActionError(
                    f"actions: expected a real numeric array of shape ({n}, 1), found dtype {a.dtype}"
                )
        if a.shape != (n, 1):
            raise InvalidActionError(f"actions: expected shape ({n}, 1), found shape {a.shape}")
        np.copyto(self._inputs[0], a[:, 0])

    def _check_finite(self) -> None:
        """Raise ``InvalidActionError`` for the first non-finite command of this step."""
        bad = first_nonfinite(self._inputs[0:1])
        if bad >= 0:
            raise InvalidActionError(
                f"actions[{bad}]: expected a finite current [A], found {self._inputs[0, bad]!r}"
            )

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
    ]:
        """Step every env by one control period (autoreset: class docstring).

        ``actions`` has shape (N, 1): the current command [A] of each env.
        """
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step()")
        self._actions(actions)
        n = self.num_envs
        obs = np.empty((n, self._obs_dim), dtype=np.float32)
        rew = np.empty(n)
        term = np.empty(n, dtype=np.bool_)
        trunc = np.empty(n, dtype=np.bool_)
        info = np.empty((N_INFO, n))
        args = self._kernel_args(obs, rew, term, trunc, info)
        if self._call is None:
            self._compile(args)
        if self._disturbed:
            return self._step_disturbed(args, obs, rew, term, trunc, info)
        n_reset = self._call(*args)
        if n_reset < 0:
            self._check_finite()
        if n_reset and not self._all_fast:
            self._autoreset_slow(n_reset, obs, info)
        return obs, rew, term, trunc, self._info_dict(info)

    def _compile(self, args: tuple[Any, ...]) -> None:
        """Compile (or load) the batch kernels for the types of ``args`` and set ``_call``."""
        entries = []
        for kernel in self._kernels:
            compile_wide(kernel, args)
            entries.append(compiled_entry(kernel, args))
        self._call = FasterOf(*entries, **self._faster_of_options) if len(entries) == 2 else entries[0]

    def _kernel_args(
        self,
        obs: NDArray[np.float32],
        rew: NDArray[np.float64],
        term: NDArray[np.bool_],
        trunc: NDArray[np.bool_],
        info: NDArray[np.float64],
    ) -> tuple[Any, ...]:
        """The arguments of a batch step (``rip_env.core.batch_step``) writing into these
        output arrays. Envs done at the previous step (``_prev_done``, which the kernel then
        overwrites with this step's terminations and truncations) reset in that call."""
        return (
            self._prev_done, self._inputs, self._c, self._decay, self._sc, self._x, self._ext,
            self._current, self._steps, self._pcg, self._out, self._held, self._delay,
            self._times, self._values, self._n_points, self._wave, self._h, self._n_sub,
            self.control_dt, self._max_steps, self._cfg, self._last, obs, rew, term, trunc, info,
            self._resets, self._fast_reset, self._x_low, self._x_width,
            self._x_fixed, self._c0, self._decay0, self._sc0, self._delay0, self._times0,
            self._values0, self._n_points0, self._wave0, self._target0,
        )

    def _step_disturbed(
        self,
        args: tuple[Any, ...],
        obs: NDArray[np.float32],
        rew: NDArray[np.float64],
        term: NDArray[np.bool_],
        trunc: NDArray[np.bool_],
        info: NDArray[np.float64],
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
    ]:
        """``step`` with disturbances in some envs: what the single env's ``step`` does around
        its backend, on the batch columns of those envs (``rip_env.disturbances``).

        Before the kernel: each disturbed env not resetting now gets its period's drift,
        impulses and pulse current (``Disturbances.before_step``). After it: the sensors'
        reading of each env with dropouts or delays goes through ``Disturbances.measure``;
        where that changes it, the observation, reward and termination are computed again
        from it with the single env's task kernel (``rip_env.task.evaluate``). Envs reset by
        this step start a default episode, without disturbances.
        """
        # A bad action must change nothing (the kernel checks before it draws): check first.
        self._check_finite()
        disturbed = self._disturbed
        resetting = self._prev_done[disturbed].copy()
        sensed: list[tuple[int, Disturbances, tuple[float, float]]] = []
        for k, was_done in zip(disturbed, resetting.tolist()):
            plan = cast(Disturbances, self._plans[k])
            if was_done:
                continue
            self._to_generator(k)
            offset = plan.before_step(
                int(self._steps[k]), cast(np.random.Generator, self._rngs[k]),
                self._c[:, k], self._x[:, k], self._ext[:, k],
            )
            self._from_generator(k)
            if offset:
                self._inputs[0, k] += offset
            if plan.sensors:
                sensed.append((k, plan, (float(self._last[0, k]), float(self._last[1, k]))))
        n_reset = self._call(*args)
        for k, plan, (prev1, prev2) in sensed:
            src = self._held if self._delay[k] else self._out
            reading = (float(src[0, k]), float(src[1, k]), float(src[2, k]), float(src[3, k]))
            got = plan.measure(int(self._steps[k]), reading)
            if got == reading:
                continue
            imax = float(self._c[K_IMAX, k])
            u = min(max(float(self._inputs[0, k]), -imax), imax)
            r, done = evaluate(self._cfg, prev1, prev2, got[0], got[1], got[2], got[3], u, obs[k])
            rew[k] = r
            term[k] = done
            self._prev_done[k] = done or trunc[k]
            self._last[:, k] = got
        for k, was_done in zip(disturbed, resetting.tolist()):
            if was_done:
                self._plans[k] = None
        self._disturbed = [k for k in disturbed if self._plans[k] is not None]
        if n_reset and not self._all_fast:
            self._autoreset_slow(n_reset, obs, info)
        out = self._info_dict(info)
        if self._disturbed:
            self._disturbance_info(out)
        return obs, rew, term, trunc, out

    def _disturbance_info(self, out: dict[str, Any]) -> None:
        """Add ``disturbance`` and its mask to the info dict ``out`` (class docstring)."""
        n = self.num_envs
        width = max(len(cast(Disturbances, self._plans[k]).specs) for k in self._disturbed)
        mask = np.zeros(n, dtype=np.bool_)
        mask[self._disturbed] = True
        sub: dict[str, Any] = {}
        for key, (shape, dtype) in INFO_KEYS.items():
            sub[key] = np.zeros((n, width) if key == "active" else (n, *shape), dtype=dtype)
            sub["_" + key] = mask
        for k in self._disturbed:
            for key, value in cast(Disturbances, self._plans[k]).info().items():
                if key == "active":
                    sub[key][k, : value.shape[0]] = value
                else:
                    sub[key][k] = value
        out["disturbance"] = sub
        out["_disturbance"] = mask

    # ------------------------------------------------------------------ render / spec
    def render(self) -> list[NDArray[np.uint8]] | None:
        """One frame per env (``render_mode="rgb_array"``), drawn from the batch state as the
        single env draws its own (``rip_env.render``); ``None`` with a warning without a
        render mode."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            from rip_env.render import Renderer

            self._renderer = Renderer("rgb_array", self.metadata["render_fps"])
        frames = []
        for k, env in enumerate(self._envs):
            p = env.episode_params
            # The applied command of the last step (saturated as the single env's), 0 after a reset.
            u = min(max(float(self._inputs[0, k]), -p.current_max), p.current_max) if self._steps[k] else 0.0
            frame = self._renderer.draw(
                float(self._x[0, k]), float(self._x[2, k]), float(self._ext[0, k]), p, u,
                time=float(self._steps[k]) * self.control_dt,
            )
            frames.append(frame)
        return frames

    @property
    def spec(self) -> Any:
        """The spec ``gym.make_vec`` set, with ``max_episode_steps`` from ``episode_seconds``."""
        return self._spec

    @spec.setter
    def spec(self, value: Any) -> None:
        import dataclasses

        steps = getattr(self, "max_episode_steps", None)
        if value is not None and getattr(value, "max_episode_steps", 0) is None and steps is not None:
            value = dataclasses.replace(value, max_episode_steps=steps)
        self._spec = value

    _spec: Any = None

    def close_extras(self, **kwargs: Any) -> None:
        for env in self._envs:
            env.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
