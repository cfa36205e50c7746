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
- cost growth: µs per vector step and env-steps/s for N = 1, 16, 256, 1024, 4096, with
  ``CartPoleVectorEnv`` at the same N.
- first call: a fresh interpreter that imports the package, builds the single env and the
  vector env and takes one step with each, with an empty numba cache (``NUMBA_CACHE_DIR`` in a
  temporary folder: every kernel compiles) and again with that cache filled.

Run ``python benchmarks/perf_env.py [--quick] [--repeats R]``; ``benchmarks/perf.py`` imports
``run``.
"""

from __future__ import annotations

import os

# Before numpy loads: one BLAS thread, as in the measurement protocol.
os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ENV_ID = "RotaryPendulumExtensible-v0"
GROWTH_N = (1, 16, 256, 1024, 4096)
VECTOR_N = 1024


def _median_rates(
    ours: Callable[[], float], base: Callable[[], float], repeats: int
) -> tuple[float, float]:
    """Medians of ``repeats`` alternating timings; each callable returns units per second."""
    a, b = [], []
    for _ in range(repeats):
        a.append(ours())
        b.append(base())
    return float(np.median(a)), float(np.median(b))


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


def _vector_rate(env: Any, steps: int, action: np.ndarray) -> Callable[[], float]:
    env.reset(seed=0)
    for _ in range(3):
        env.step(action)

    def timed() -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(action)
        return steps * env.num_envs / (time.perf_counter() - t0)

    return timed


def _cartpole(n: int) -> tuple[Any, np.ndarray]:
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    return CartPoleVectorEnv(num_envs=n), np.ones(n, dtype=np.int64)


def _ours(n: int, parallel: bool = False) -> tuple[Any, np.ndarray]:
    import gymnasium as gym

    import rip_env  # noqa: F401  (registers the env)

    env = gym.make_vec(
        ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", parallel=parallel
    )
    return env, np.zeros((n, 1), dtype=np.float32)


_FIRST_CALL = """
import os, time, json
t0 = time.perf_counter()
import numpy as np, gymnasium as gym, rip_env
t1 = time.perf_counter()
env = gym.make("RotaryPendulumExtensible-v0")
env.reset(seed=0)
env.step(np.zeros(1, dtype=np.float32))
t2 = time.perf_counter()
vec = gym.make_vec("RotaryPendulumExtensible-v0", num_envs=4, vectorization_mode="vector_entry_point")
vec.reset(seed=0)
vec.step(np.zeros((4, 1), dtype=np.float32))
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "single_s": t2 - t1, "vector_s": t3 - t2}))
"""


def _first_call(cache_dir: str) -> dict[str, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, OPENBLAS_NUM_THREADS="1")
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL], env=env, check=True, capture_output=True,
        text=True, timeout=600,
    )
    total = time.perf_counter() - t0
    figures = json.loads(out.stdout.strip().splitlines()[-1])
    figures["process_s"] = total
    return figures


def _row(name: str, value: float, unit: str, **extra: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"name": name, "value": value, "unit": unit}
    row.update(extra)
    return row


def run(repeats: int = 5, quick: bool = False) -> list[dict[str, Any]]:
    """Measure and return the rows described in the module docstring.

    ``quick`` shortens every timed run (figures noisier, same rows).
    """
    import gymnasium as gym
    import numba

    import rip_env  # noqa: F401

    rows: list[dict[str, Any]] = []
    single_steps = 4000 if quick else 20000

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

    vec_steps = 30 if quick else 200
    cp_env, cp_act = _cartpole(VECTOR_N)
    cp_rate = _vector_rate(cp_env, vec_steps, cp_act)
    for parallel in (False, True):
        env, act = _ours(VECTOR_N, parallel)
        ours_v, cp = _median_rates(_vector_rate(env, vec_steps, act), cp_rate, repeats)
        threads = numba.get_num_threads() if parallel else 1
        rows.append(_row(
            f"vector env, {VECTOR_N} envs, {threads} thread(s)", ours_v, "env-steps/s",
            baseline=f"CartPoleVectorEnv({VECTOR_N}), 1 thread", baseline_value=cp,
            ratio=ours_v / cp, target=">= 1.0" if not parallel else "",
        ))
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

    for n in GROWTH_N:
        steps = max(5, (20_000 if quick else 200_000) // n)
        env, act = _ours(n)
        cp_env, cp_act = _cartpole(n)
        ours_n, cp_n = _median_rates(
            _vector_rate(env, steps, act), _vector_rate(cp_env, steps, cp_act), repeats
        )
        rows.append(_row(
            f"growth: vector env N={n}", 1e6 * n / ours_n, "us/step",
            env_steps_per_s=round(ours_n), cartpole_us_per_step=round(1e6 * n / cp_n, 1),
            baseline=f"CartPoleVectorEnv({n})", baseline_value=cp_n, ratio=ours_n / cp_n,
        ))
        env.close()

    with tempfile.TemporaryDirectory() as cache:
        cold = _first_call(cache)
        warm = _first_call(cache)
    for label, fig in (("cold cache (compile)", cold), ("warm cache (load)", warm)):
        rows.append(_row(
            f"first call, {label}: import + first single-env step + first vector step",
            fig["import_s"] + fig["single_s"] + fig["vector_s"], "s",
            import_s=round(fig["import_s"], 2), single_env_s=round(fig["single_s"], 2),
            vector_env_s=round(fig["vector_s"], 2), process_s=round(fig["process_s"], 2),
        ))
    return rows


def main() -> None:
    """Print the rows of ``run`` as a markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short timed runs (< 1 min)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure (median)")
    args = parser.parse_args()
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from benchmarks.perf import markdown_table

    print(markdown_table({"perf_env": run(repeats=args.repeats, quick=args.quick)}))


if __name__ == "__main__":
    main()
