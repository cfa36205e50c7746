"""Simulator speed: the single env against ``Pendulum-v1``, the vector env against ``CartPoleVectorEnv``.

Every figure is a median over ``repeats`` timed runs, each ours then the baseline's in the
same process, so the ratios do not depend on the machine's speed (only on its load). Rows:

- single env steps/s: ``gym.make("RotaryPendulumExtensible-v0")`` (default wrappers, realistic
  sensors, 1 ms control period) against ``gym.make("Pendulum-v1")``, a fixed action, reset
  whenever an episode ends (both envs), the ratio ours / Pendulum's.
- vector env env-steps/s at 1024 envs (``gym.make_vec(..., vectorization_mode=
  "vector_entry_point")``, one thread, and with ``parallel=True`` on numba's threads) against
  Gymnasium's ``CartPoleVectorEnv(num_envs=1024)``; both autoreset internally.
- physics floor: ``rip_env.dynamics.advance_columns`` alone (the plant's RK4 for 1024 envs: no
  sensors, task, info, autoreset or Python) against the same ``CartPoleVectorEnv``: the
  ratio the vector env could reach on one thread if everything but the physics were free.
- full step / physics: the vector env's step against that physics floor, both timed
  alternately in this process (target >= 0.5).
- cost growth: µs per vector step and env-steps/s for N = 1, 16, 256, 1024, 4096, 16384, with
  ``CartPoleVectorEnv`` at the same N (target ratio >= 1.0 at each N). Both autoreset, so each
  step's cost includes its share of resets: under the constant push of the baseline about 9.5 %
  of CartPole's envs end an episode per step (ours, zero current from upright, about 0.1 %).
  ``ratio_alternating`` is the ratio against a second CartPole pushed right and left in turn
  (about 2.5 % per step, ``_vector_rate``), whose steps are 10-20 % cheaper at
  large N.
- threads: ``parallel=True`` and ``parallel="auto"`` (the default: the faster of the two
  kernels, timed while stepping, ``rip_env.faster_of``) against one thread at N = 4096 and
  16384, timed alternately; for the auto env also the share of its steps run on the threads.
- contention: two processes, each stepping its own vector env of 4096 envs at the same time,
  with ``parallel=False``, ``True`` and ``"auto"`` taking turns in time slots (both processes in
  the same mode in each slot); their summed env-steps/s against the one-thread pair (what the
  threads cost when the cores are not the process's own).
- cold start (``benchmarks/cold_start.py``): fresh interpreters with an empty numba cache
  (``NUMBA_CACHE_DIR`` a new temporary folder): first single-env step, first vector step,
  first ``SelfTuningLQR.predict``, each also with that cache filled.
- anchors (optional, ``pip install -e ".[anchors]"``): the vector env against
  ``CartPoleVectorEnv``, gymnax's ``CartPole-v1`` on JAX-CPU (``jax.jit`` of ``jax.vmap`` of
  its step in a ``jax.lax.scan`` over the timed block, compile excluded) and EnvPool's
  ``CartPole-v1`` (``num_threads=1``, synchronous: ``batch_size = num_envs``) at each N of the
  growth table, all timed in turn in the same process; ``cpu_per_wall`` says how many cores
  each really used. An anchor that is not installed gives a row that says so (nothing timed).

Every row carries the 1-minute load average when it was measured (``load_avg``): on a shared
machine the absolute figures, and the thread speedups most of all, depend on it.

Run ``python benchmarks/perf_env.py [--quick] [--repeats R] [--sections single,vector,growth,threads,contention,cold,anchors]``; ``benchmarks/perf.py`` imports
``run``.
"""

from __future__ import annotations

import os

# Before numpy loads: one BLAS thread, as in the measurement protocol.
os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ENV_ID = "RotaryPendulumExtensible-v0"
GROWTH_N = (1, 16, 256, 1024, 4096, 16384)
THREAD_N = (4096, 16384)
VECTOR_N = 1024
MIN_TIMED_STEPS = 20
"""Fewest vector steps in one timed repeat of the growth and thread rows. With 5 (before
2026-12-24, 13:30 UTC) a ``--quick`` repeat at 4096 or 16384 envs lasted 1-4 ms and the
ratios against CartPole came out 10-20 % lower than those of the full run of the same hour
(0.97 / 0.81 against 1.19 / 1.03)."""
ANCHOR_N_QUICK = (16, 1024, 4096, 16384)
"""The anchors' N with ``quick`` (``GROWTH_N`` otherwise): the issue's 1024 and 4096, the ends."""
ENVPOOL_THREADS = 1
ANCHORS_HINT = 'pip install -e ".[anchors]"'


def _medians(rates: Sequence[Callable[[], float]], repeats: int) -> list[float]:
    """Medians of ``repeats`` timings of each callable, taken in turn (one of each per round);
    each callable returns units per second."""
    runs: list[list[float]] = [[] for _ in rates]
    for _ in range(repeats):
        for timed, out in zip(rates, runs):
            out.append(timed())
    return [float(np.median(r)) for r in runs]


def _median_rates(
    ours: Callable[[], float], base: Callable[[], float], repeats: int
) -> tuple[float, float]:
    """Medians of ``repeats`` alternating timings; each callable returns units per second."""
    a, b = _medians((ours, base), repeats)
    return a, b


def _single_rate(env: Any, steps: int) -> Callable[[], float]:
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    env.reset(seed=0)
    for _ in range(200):  # warm-up: compiled kernels loaded, caches hot
        if any(env.step(action)[2:4]):
            env.reset()

    def timed() -> float:
        env.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return steps / (time.perf_counter() - t0)

    return timed


def _vector_rate(env: Any, steps: int, *actions: np.ndarray) -> Callable[[], float]:
    """A timer of ``steps`` vector steps (env-steps/s), the actions taken in turn, one per step
    (one action: always that one; for CartPole ``a, 0 * a``: pushed right and left in turn,
    which keeps the pole up longer, so its envs reset about 4 × less often)."""
    env.reset(seed=0)
    for k in range(3):
        env.step(actions[k % len(actions)])

    def timed() -> float:
        t0 = time.perf_counter()
        for k in range(steps):
            env.step(actions[k % len(actions)])
        return steps * env.num_envs / (time.perf_counter() - t0)

    return timed


def _cartpole(n: int) -> tuple[Any, np.ndarray]:
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    return CartPoleVectorEnv(num_envs=n), np.ones(n, dtype=np.int64)


def _ours(n: int, parallel: bool | str = False) -> tuple[Any, np.ndarray]:
    """Our vector env of ``n`` envs and a zero action; one thread unless ``parallel`` says
    otherwise (the env's own default is ``"auto"``)."""
    import gymnasium as gym

    import rip_env  # noqa: F401  (registers the env)

    env = gym.make_vec(
        ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", parallel=parallel
    )
    return env, np.zeros((n, 1), dtype=np.float32)


def _row(name: str, value: float | None, unit: str, **extra: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"name": name, "value": value, "unit": unit}
    row.update(extra)
    if hasattr(os, "getloadavg"):
        row["load_avg"] = round(os.getloadavg()[0], 1)
    return row


SECTIONS = ("single", "vector", "growth", "threads", "contention", "cold", "anchors")
"""Groups of rows ``run`` can be limited to: the single env, the vector env at 1024 with the
physics floor, the cost growth, the threads, two processes side by side, the cold start, the
outside anchors."""

CONTENTION_N = 4096
"""Envs per process in the contention rows."""


def run(
    repeats: int = 5, quick: bool = False, sections: tuple[str, ...] = SECTIONS
) -> list[dict[str, Any]]:
    """Measure and return the rows described in the module docstring (those of ``sections``).

    ``quick`` shortens every timed run (figures noisier, same rows).
    """
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        raise ValueError(f"sections: expected names from {SECTIONS}, found {unknown}")
    import gymnasium as gym
    import numba

    import rip_env  # noqa: F401

    rows: list[dict[str, Any]] = []
    single_steps = 4000 if quick else 20000

    if "single" in sections:
        ours_env = gym.make(ENV_ID)
        pend_env = gym.make("Pendulum-v1")
        ours, pend = _median_rates(
            _single_rate(ours_env, single_steps), _single_rate(pend_env, single_steps), repeats
        )
        rows.append(_row(
            f"single env {ENV_ID} (gym.make, realistic sensors, 1 ms)", ours, "steps/s",
            baseline="Pendulum-v1 (gym.make)", baseline_value=pend, ratio=ours / pend,
            target=">= 1.0",
        ))
    if "vector" in sections:
        rows.extend(_vector_rows(repeats, quick))
    if "growth" in sections:
        rows.extend(_growth_rows(repeats, quick))
    if "threads" in sections:
        rows.extend(_thread_rows(repeats, quick))
    if "contention" in sections:
        rows.extend(_contention_rows(quick))
    if "cold" in sections:
        from benchmarks import cold_start

        rows.extend(cold_start.run(repeats=1))
    if "anchors" in sections:
        rows.extend(_anchor_rows(repeats, quick))
    return rows


def _vector_rows(repeats: int, quick: bool) -> list[dict[str, Any]]:
    """The vector env at ``VECTOR_N`` (one thread, ``parallel=True``), the physics floor and
    the full step against it."""
    import numba

    rows: list[dict[str, Any]] = []
    vec_steps = 30 if quick else 200
    cp_env, cp_act = _cartpole(VECTOR_N)
    cp_rate = _vector_rate(cp_env, vec_steps, cp_act)
    serial_env, serial_act = _ours(VECTOR_N)
    serial_rate = _vector_rate(serial_env, vec_steps, serial_act)
    for parallel in (False, True):
        env, act = (serial_env, serial_act) if not parallel else _ours(VECTOR_N, parallel)
        rate = serial_rate if not parallel else _vector_rate(env, vec_steps, act)
        ours_v, cp = _median_rates(rate, cp_rate, repeats)
        threads = numba.get_num_threads() if parallel else 1
        rows.append(_row(
            f"vector env, {VECTOR_N} envs, {threads} thread(s)", ours_v, "env-steps/s",
            baseline=f"CartPoleVectorEnv({VECTOR_N}), 1 thread", baseline_value=cp,
            ratio=ours_v / cp, target=">= 1.0" if not parallel else "",
        ))
        if parallel:
            env.close()

    import numba

    from rip_env.dynamics import advance_columns, current_decay
    from rip_env.params import PlantParams, kernel_coefficients
    from rip_env.simd import NoAliasCompiler, compile_wide

    @numba.njit(nogil=True, error_model="numpy", pipeline_class=NoAliasCompiler)
    def plants(c, x, ext, cur, cmd, target, decay, h, n_sub):  # type: ignore[no-untyped-def]
        # The plant pass of the vector env's batch step, compiled as it is there.
        advance_columns(c, x, ext, cur, cmd, target, decay, h, n_sub, 0, cur.shape[0])

    p = PlantParams()
    c = np.tile(kernel_coefficients(p)[:, None], (1, VECTOR_N))
    decay = np.tile(np.array(current_decay(p.current_time_constant, 1e-3))[:, None], (1, VECTOR_N))
    x = np.zeros((4, VECTOR_N))
    x[2] = 0.01
    ext = np.zeros((3, VECTOR_N))
    cur, cmd, target = np.zeros(VECTOR_N), np.zeros(VECTOR_N), np.zeros(VECTOR_N)
    args = (c, x, ext, cur, cmd, target, decay, 1e-3, 1)
    compile_wide(plants, args)

    def physics() -> float:
        plants(*args)
        t0 = time.perf_counter()
        for _ in range(vec_steps):
            plants(*args)
        return vec_steps * VECTOR_N / (time.perf_counter() - t0)

    floor, cp = _median_rates(physics, cp_rate, repeats)
    rows.append(_row(
        f"physics floor: dynamics.advance_columns alone, {VECTOR_N} envs, 1 thread", floor,
        "env-steps/s", baseline=f"CartPoleVectorEnv({VECTOR_N}), 1 thread", baseline_value=cp,
        ratio=floor / cp,
    ))
    full, floor = _median_rates(serial_rate, physics, repeats)
    rows.append(_row(
        f"full vector step / physics floor, {VECTOR_N} envs, 1 thread", full, "env-steps/s",
        baseline="dynamics.advance_columns alone", baseline_value=floor, ratio=full / floor,
        target=">= 0.5",
    ))
    rows.extend(_breakdown_rows(serial_env.unwrapped, vec_steps, repeats, floor))
    serial_env.close()
    return rows


def _kernel_rate(vec: Any, steps: int) -> Callable[[], float]:
    """env-steps/s of the vector env's batch kernel called on its own, with the arguments its
    ``step`` passes (no action checks, output allocation or info dict): what a step costs
    without the Python around the kernel."""
    from rip_env.core import N_INFO

    n = vec.num_envs
    args = vec._kernel_args(
        np.empty((n, vec._obs_dim), dtype=np.float32), np.empty(n), np.empty(n, dtype=np.bool_),
        np.empty(n, dtype=np.bool_), np.empty((N_INFO, n)),
    )
    if vec._call is None:
        vec._compile(args)
    kernel = vec._call

    def timed() -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            kernel(*args)
        return steps * n / (time.perf_counter() - t0)

    return timed


def _breakdown_rows(
    vec: Any, steps: int, repeats: int, floor: float
) -> list[dict[str, Any]]:
    """Where a full step at ``VECTOR_N`` goes: its kernel alone, against the full step and the
    physics floor, and the fixed cost of a step (one env: the kernel call, its 42 arguments
    unboxed, and the Python of ``step``)."""
    one, one_act = _ours(1)
    full, kernel_only, one_step, one_kernel = _medians(
        (_vector_rate(vec, steps, np.zeros((vec.num_envs, 1), dtype=np.float32)),
         _kernel_rate(vec, steps), _vector_rate(one.unwrapped, 20 * steps, one_act),
         _kernel_rate(one.unwrapped, 20 * steps)), repeats,
    )
    one.close()
    n = vec.num_envs
    return [
        _row(f"breakdown: batch kernel alone, {n} envs (no Python around it)", kernel_only,
             "env-steps/s", baseline="the full step", baseline_value=full,
             ratio=kernel_only / full, us_per_step=round(1e6 * n / kernel_only, 2),
             full_us_per_step=round(1e6 * n / full, 2),
             physics_us_per_step=round(1e6 * n / floor, 2)),
        _row("breakdown: fixed cost of a step (1 env)", 1e6 / one_step, "us/step",
             kernel_call_us=round(1e6 / one_kernel, 2),
             python_us=round(1e6 / one_step - 1e6 / one_kernel, 2)),
    ]


def _growth_rows(repeats: int, quick: bool) -> list[dict[str, Any]]:
    """µs per vector step against CartPoleVectorEnv for N in ``GROWTH_N``."""
    rows: list[dict[str, Any]] = []
    for n in GROWTH_N:
        steps = max(MIN_TIMED_STEPS, (20_000 if quick else 200_000) // n)
        env, act = _ours(n)
        cp_env, cp_act = _cartpole(n)
        cp_alt_env, _ = _cartpole(n)
        ours_n, cp_n, cp_alt_n = _medians(
            (_vector_rate(env, steps, act), _vector_rate(cp_env, steps, cp_act),
             _vector_rate(cp_alt_env, steps, cp_act, 0 * cp_act)), repeats
        )
        rows.append(_row(
            f"growth: vector env N={n}", 1e6 * n / ours_n, "us/step",
            env_steps_per_s=round(ours_n), cartpole_us_per_step=round(1e6 * n / cp_n, 1),
            baseline=f"CartPoleVectorEnv({n})", baseline_value=cp_n, ratio=ours_n / cp_n,
            target=">= 1.0",
            cartpole_alternating_us_per_step=round(1e6 * n / cp_alt_n, 1),
            ratio_alternating=round(ours_n / cp_alt_n, 3),
        ))
        env.close()
    return rows


def _thread_rows(repeats: int, quick: bool) -> list[dict[str, Any]]:
    """``parallel=True`` and ``"auto"`` against one thread for N in ``THREAD_N``."""
    import numba

    rows: list[dict[str, Any]] = []
    for n in THREAD_N:
        steps = max(MIN_TIMED_STEPS, (20_000 if quick else 100_000) // n)
        env, act = _ours(n)
        par_env, _ = _ours(n, parallel=True)
        auto_env, _ = _ours(n, parallel="auto")
        threaded = [0, 0]

        def auto_rate(rate: Callable[[], float] = _vector_rate(auto_env, steps, act)) -> float:
            # which kernel ran outside the probes, counted per timed run
            r = rate()
            threaded[0] += bool(auto_env.unwrapped.threads_in_use)
            threaded[1] += 1
            return r

        par_n, auto_n, one_n = _medians(
            (_vector_rate(par_env, steps, act), auto_rate, _vector_rate(env, steps, act)), repeats
        )
        threads = numba.get_num_threads()
        rows.append(_row(
            f"threads: vector env N={n}, parallel=True ({threads} threads)",
            par_n, "env-steps/s", baseline="the same env, one thread", baseline_value=one_n,
            ratio=par_n / one_n, target=">= 1.6",
        ))
        rows.append(_row(
            f"threads: vector env N={n}, parallel='auto' (default)",
            auto_n, "env-steps/s", baseline="the same env, one thread", baseline_value=one_n,
            ratio=auto_n / one_n, threads_chosen=f"{threaded[0]}/{threaded[1]} timed runs",
        ))
        for e in (env, par_env, auto_env):
            e.close()
    return rows


_CONTENTION_WORKER = """
import json, sys, time
from benchmarks.perf_env import _ours
n, slot, rounds = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
modes = (False, "auto", True)
envs = [_ours(n, parallel=m) for m in modes]
for env, act in envs:
    env.reset(seed=0)
    for _ in range(20):
        env.step(act)
print("ready", flush=True)
start = float(sys.stdin.readline())
steps = [0, 0, 0]
seconds = [0.0, 0.0, 0.0]
for r in range(rounds):
    for i, (env, act) in enumerate(envs):
        # after the threaded slot a pause, so that no thread of it still spins into the next
        begin = start + (3 * r + i) * slot + r * slot / 4
        while time.time() < begin:
            time.sleep(0.0005)
        t0 = time.perf_counter()
        while time.time() < begin + slot:
            env.step(act)
            steps[i] += 1
        seconds[i] += time.perf_counter() - t0
print(json.dumps({"rates": [s * n / t for s, t in zip(steps, seconds)],
                  "threads": bool(envs[1][0].unwrapped.threads_in_use)}))
"""


def _contention_rows(quick: bool) -> list[dict[str, Any]]:
    """Two processes stepping vector envs of ``CONTENTION_N`` at once (module docstring).

    Each process holds one env per ``parallel`` mode (False, "auto", True) and both step the
    same mode in the same time slots, the modes taking turns slot by slot over several rounds
    (a quarter slot's pause after the threaded one), so that a drift of the machine's speed
    falls on every mode alike."""
    import json
    import subprocess

    slot, rounds = (1.0, 2) if quick else (1.2, 5)
    root = str(Path(__file__).resolve().parent.parent)
    env_vars = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CONTENTION_WORKER, str(CONTENTION_N), str(slot), str(rounds)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env_vars, cwd=root,
        )
        for _ in range(2)
    ]
    for p in procs:  # each has built and warmed up its envs
        if p.stdout is None or p.stdout.readline().strip() != "ready":
            raise RuntimeError("contention: a worker process did not start")
    start = f"{time.time() + 0.5}\n"
    for p in procs:  # both get the same start time before either begins
        assert p.stdin is not None
        p.stdin.write(start)
        p.stdin.flush()
    outs = [json.loads(p.communicate(timeout=600)[0].strip().splitlines()[-1]) for p in procs]
    totals = [sum(o["rates"][i] for o in outs) for i in range(3)]
    rows = []
    for i, label in ((2, "parallel=True"), (1, "parallel='auto' (default)")):
        rows.append(_row(
            f"contention: 2 processes x {CONTENTION_N} envs, {label}", totals[i],
            "env-steps/s (sum)", baseline="the same pair, one thread each",
            baseline_value=totals[0], ratio=totals[i] / totals[0],
            **({"threads_at_end": ", ".join(str(o["threads"]) for o in outs)} if i == 1 else {}),
        ))
    return rows


def _cpu_per_wall(rate: Callable[[], float], shares: list[float]) -> Callable[[], float]:
    """``rate``, also appending to ``shares`` the process CPU time over the wall time of each
    call (about 1 on one thread, up to the core count on all of them)."""

    def timed() -> float:
        c0, t0 = time.process_time(), time.perf_counter()
        r = rate()
        shares.append((time.process_time() - c0) / (time.perf_counter() - t0))
        return r

    return timed


def _gymnax_rate(n: int, steps: int) -> Callable[[], float]:
    """env-steps/s of gymnax's ``CartPole-v1`` for ``n`` envs, action 1 (as ``_cartpole``).

    ``jax.vmap`` of gymnax's ``step`` (which returns obs, state, reward, terminated, truncated,
    info and autoresets a done env, as gymnax does it) inside a ``jax.lax.scan`` of ``steps``
    steps under ``jax.jit``: one compiled call per timed run, no Python per step. Each step
    splits one key per env, as gymnax's ``step`` takes; the rewards are summed in the carry so
    that nothing is dead code. The compile happens in a warm-up call before the first timed
    run; each timed run ends with ``block_until_ready``. The state carries on from one timed
    run to the next.
    """
    import gymnax
    import jax
    import jax.numpy as jnp

    env, params = gymnax.make("CartPole-v1")
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))
    action = jnp.ones(n, dtype=jnp.int32)

    @jax.jit
    def block(key: Any, state: Any, ret: Any) -> tuple[Any, Any, Any]:
        def one(carry: tuple[Any, Any, Any], _: None) -> tuple[tuple[Any, Any, Any], None]:
            key, state, ret = carry
            key, sub = jax.random.split(key)
            _, state, reward, *_ = step(jax.random.split(sub, n), state, action, params)
            return (key, state, ret + reward), None

        carry, _ = jax.lax.scan(one, (key, state, ret), None, length=steps)
        return carry

    key, sub = jax.random.split(jax.random.key(0))
    _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(sub, n), params)
    carry = jax.block_until_ready(block(key, state, jnp.zeros(n)))  # compiles

    def timed() -> float:
        nonlocal carry
        t0 = time.perf_counter()
        carry = jax.block_until_ready(block(*carry))
        return steps * n / (time.perf_counter() - t0)

    return timed


def _envpool_rate(n: int, steps: int) -> tuple[Any, Callable[[], float]]:
    """EnvPool's ``CartPole-v1`` for ``n`` envs (synchronous, ``ENVPOOL_THREADS`` worker
    threads, its own autoreset), action 1, and its ``_vector_rate``."""
    import warnings

    import envpool

    with warnings.catch_warnings():
        # EnvPool's float64 Box bounds and its notice that reset(seed=) is ignored (the seed
        # is make's): neither changes what is timed.
        warnings.simplefilter("ignore", UserWarning)
        env = envpool.make(
            "CartPole-v1", env_type="gymnasium", num_envs=n, batch_size=n,
            num_threads=ENVPOOL_THREADS, seed=0,
        )
        return env, _vector_rate(env, steps, np.ones(n, dtype=np.int32))


def _installed(package: str) -> bool:
    """Whether ``package`` can be imported, without importing it (JAX takes seconds)."""
    import importlib.util

    return importlib.util.find_spec(package) is not None


def _anchor_rows(repeats: int, quick: bool) -> list[dict[str, Any]]:
    """Our vector env against CartPoleVectorEnv, gymnax's CartPole (JAX on the CPU) and
    EnvPool's CartPole for N in ``GROWTH_N`` (``ANCHOR_N_QUICK`` with ``quick``), all timed in
    turn in this process; one skip row (with the install hint) per anchor not installed."""
    have = {name: _installed(name) for name in ("gymnax", "envpool")}
    rows = [
        _row(f"anchors: {name} CartPole-v1", None, "env-steps/s",
             skipped=f"{name} is not installed: {ANCHORS_HINT}")
        for name, found in have.items() if not found
    ]
    if not any(have.values()):
        return rows  # ours against CartPoleVectorEnv alone is the growth section
    for n in ANCHOR_N_QUICK if quick else GROWTH_N:
        steps = max(5, (20_000 if quick else 200_000) // n)
        (ours_env, ours_act), (cp_env, cp_act) = _ours(n), _cartpole(n)
        envs = [ours_env, cp_env]
        rates = [_vector_rate(ours_env, steps, ours_act), _vector_rate(cp_env, steps, cp_act)]
        labels = [f"CartPoleVectorEnv({n}), 1 thread"]
        if have["gymnax"]:
            rates.append(_gymnax_rate(n, steps))
            labels.append(f"gymnax CartPole-v1 x{n}, JAX CPU, jit+vmap+lax.scan of {steps} steps")
        if have["envpool"]:
            pool, pool_rate = _envpool_rate(n, steps)
            envs.append(pool)
            rates.append(pool_rate)
            labels.append(f"envpool CartPole-v1 x{n}, num_threads={ENVPOOL_THREADS}")
        shares: list[list[float]] = [[] for _ in rates]
        ours_n, *anchors = _medians(
            [_cpu_per_wall(r, s) for r, s in zip(rates, shares)], repeats
        )
        for label, value, share in zip(labels, anchors, shares[1:]):
            rows.append(_row(
                f"anchors: vector env N={n}", ours_n, "env-steps/s", baseline=label,
                baseline_value=value, ratio=ours_n / value,
                cpu_per_wall=round(float(np.median(share)), 2),
                ours_cpu_per_wall=round(float(np.median(shares[0])), 2),
            ))
        for env in envs:
            env.close()
    return rows


def main() -> None:
    """Print the rows of ``run`` as a markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short timed runs (< 1 min)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure (median)")
    parser.add_argument("--sections", default=",".join(SECTIONS),
                        help=f"comma-separated, from {SECTIONS} (default: all)")
    args = parser.parse_args()
    sections = tuple(x for x in args.sections.split(",") if x)
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        parser.error(f"--sections: expected names from {SECTIONS}, found {unknown}")
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from benchmarks.perf import markdown_table

    print(markdown_table({"perf_env": run(repeats=args.repeats, quick=args.quick, sections=sections)}))


if __name__ == "__main__":
    main()
