"""What disturbances cost per step: each kind against the same env without any, in one process.

Rows: the single env (``gym.make``, 1 ms, realistic sensors) with each disturbance kind active
over the whole run, and a vector env of ``N`` envs with every kind in every env, each as
steps/s and as the ratio to the undisturbed env timed alternately with it (median of
``repeats``), so the ratios do not depend on the machine's speed (only on its load, printed).

Run ``python benchmarks/perf_disturbances.py [--repeats R] [--steps S] [--num-envs N]``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402

import rip_env  # noqa: E402

LONG = 1e9
KINDS: dict[str, list[dict[str, Any]]] = {
    "tap every period": [{"kind": "tap", "time": 0.001 * k, "impulse": 1e-6} for k in range(200)],
    "current_pulse": [{"kind": "current_pulse", "time": 0.0, "duration": LONG, "current": 0.01}],
    "torque_noise": [{"kind": "torque_noise", "std": 0.001}],
    "sensor_dropout": [{"kind": "sensor_dropout", "time": 0.0, "duration": LONG}],
    "sensor_delay": [{"kind": "sensor_delay", "time": 0.0, "duration": LONG, "delay": 0.002}],
    "drift": [{"kind": "drift", "param": "arm_viscous", "rate": 0.01}],
}
ALL = [d for kind, ds in KINDS.items() if kind != "tap every period" for d in ds]


def _single_rate(disturbances: list[dict[str, Any]] | None, steps: int) -> float:
    env = gym.make(rip_env.ENV_ID, episode_seconds=None)
    options = {"disturbances": disturbances} if disturbances else None
    env.reset(seed=0, options=options)
    a = np.zeros(1, dtype=np.float32)
    env.step(a)
    t = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    return steps / (time.perf_counter() - t)


def _vector_rate(disturbances: list[dict[str, Any]] | None, n: int, steps: int) -> float:
    # one thread, so that the overhead of disturbances is not mixed with parallel="auto"'s choice
    vec = gym.make_vec(rip_env.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                       episode_seconds=None, parallel=False)
    vec.reset(seed=0, options={"disturbances": disturbances} if disturbances else None)
    a = np.zeros((n, 1))
    vec.step(a)
    t = time.perf_counter()
    for _ in range(steps):
        vec.step(a)
    return n * steps / (time.perf_counter() - t)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=5000, help="single-env steps per timing")
    ap.add_argument("--num-envs", type=int, default=64)
    args = ap.parse_args(argv)
    _single_rate(None, 200)  # compile or load the kernels
    print(f"load average {os.getloadavg()[0]:.2f}; single env, {args.steps} steps per timing")
    print("| env | disturbances | steps/s | ratio to none |\n|---|---|---|---|")
    for name, spec in KINDS.items():
        steps = min(args.steps, 199) if name == "tap every period" else args.steps
        ours, base = [], []
        for _ in range(args.repeats):
            ours.append(_single_rate(spec, steps))
            base.append(_single_rate(None, steps))
        print(f"| single | {name} | {np.median(ours):.0f} | {np.median(np.array(ours) / np.array(base)):.2f} |")
    n, vsteps = args.num_envs, max(50, args.steps // args.num_envs * 4)
    ours, base = [], []
    for _ in range(args.repeats):
        ours.append(_vector_rate(ALL, n, vsteps))
        base.append(_vector_rate(None, n, vsteps))
    print(f"| vector N={n} | all kinds but taps, every env | {np.median(ours):.0f} | "
          f"{np.median(np.array(ours) / np.array(base)):.2f} |")
    print(f"| vector N={n} | none | {np.median(base):.0f} | 1.00 |")


if __name__ == "__main__":
    main()
