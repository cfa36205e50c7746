"""Policy inference speed: ``PolicyAgent.predict`` (numpy export) against SB3's ``model.predict``.

Both run in this process on the same observations, recorded from a nominal episode of the
shipped policy itself, so the ratio does not depend on the machine's speed. Rows:

- ``<algo> PolicyAgent.predict @10ms state``: the agent at its own period (env observation
  passed straight to the exported network).
- ``<algo> PolicyAgent.predict @1ms sensors``: the agent on a 1 kHz env (forms its own
  observation every 10th call, holds the command in between), per call, with the median and
  p99 of the deciding calls alone (``decision_*``).
- ``<algo> SB3 model.predict``: the baseline, one observation per call, deterministic.

Run ``python benchmarks/perf_policy.py [--quick]``; ``benchmarks/perf.py`` imports ``run``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

import numpy as np

if __package__ in (None, ""):
    # Run as a script: make the checkout importable (``benchmarks`` is not installed).
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from benchmarks.timing import call_times_us, latency_fields


def _row(name: str, t_us: np.ndarray, baseline_median: float | None, **extra: Any) -> dict[str, Any]:
    med = float(np.median(t_us))
    row: dict[str, Any] = {"name": name, **latency_fields(t_us, 2)}
    if baseline_median is not None:
        row["speedup_vs_sb3"] = round(baseline_median / med, 1)
    row.update(extra)
    return row


def _observations(algo: str, n: int) -> list[np.ndarray]:
    """n observations of a nominal 10 ms episode run by the shipped agent (raw 'state' layout)."""
    import gymnasium as gym

    import rip_env
    from agents.policy import MODELS_DIR, load_agent

    agent = load_agent(MODELS_DIR / algo, obs_mode="state", control_dt=0.01)
    env = gym.make(rip_env.ENV_ID, control_dt=0.01, max_episode_steps=n)
    obs, _ = env.reset(seed=0)
    out = []
    for _ in range(n):
        out.append(obs.copy())
        obs, _, terminated, truncated, _ = env.step(agent.predict(obs)[0])
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    return out


def run(repeats: int = 5, quick: bool = False) -> list[dict[str, Any]]:
    """Median and p99 per-call latency [µs] of each path, with the speed-up over SB3's predict.

    ``repeats`` passes over the recorded observations (1000 of them, 200 with ``quick``; SB3's
    predict gets a tenth of the passes' calls, at least 200, as it is ~100× slower). Each
    ``PolicyAgent`` row also reports ``max_abs_diff_A``, the largest difference from SB3's
    action over the recorded observations.
    """
    import torch
    from stable_baselines3 import PPO, SAC

    from agents.policy import MODELS_DIR, load_agent, load_metadata

    torch.set_num_threads(1)
    n = 200 if quick else 1000
    rows: list[dict[str, Any]] = []
    for algo, cls in (("ppo", PPO), ("sac", SAC)):
        zip_path = MODELS_DIR / f"{algo}.zip"
        if not zip_path.exists():
            continue
        model = cls.load(zip_path, device="cpu")
        scale = np.asarray(load_metadata(MODELS_DIR / algo)["obs_scale"], dtype=np.float32)
        obs = _observations(algo, n)
        scaled = [o * scale for o in obs]

        def sb3(x: np.ndarray, model: Any = model) -> Any:
            return model.predict(x, deterministic=True)

        sb3_inputs = scaled[: max(200, n // 10)]
        t_sb3 = call_times_us(sb3, sb3_inputs, max(1, repeats // 2))
        base = float(np.median(t_sb3))

        agent = load_agent(MODELS_DIR / algo, obs_mode="state", control_dt=0.01)
        ref = np.array([sb3(x)[0][0] for x in scaled])
        got = np.array([agent.predict(o)[0][0] for o in obs])
        diff = float(np.max(np.abs(got - ref)))
        t_fast = call_times_us(agent.predict, obs, repeats)

        agent_1ms = load_agent(MODELS_DIR / algo, obs_mode="sensors", control_dt=0.001)
        sensors = [np.array([o[0], o[2], o[5], o[4]], dtype=np.float32) for o in obs]
        t_1ms = call_times_us(agent_1ms.predict, sensors, repeats)

        rows.append(_row(f"{algo} PolicyAgent.predict @10ms state", t_fast, base, max_abs_diff_A=diff))
        # Calls 0, 10, 20, ... of every pass evaluate the network (passes and the warm-up are
        # whole multiples of 10 calls); the others return the held command.
        decisions = t_1ms[:: agent_1ms.k]
        rows.append(_row(
            f"{algo} PolicyAgent.predict @1ms sensors (per call)", t_1ms, base,
            decision_median_us=round(float(np.median(decisions)), 2),
            decision_p99_us=round(float(np.percentile(decisions, 99)), 2),
        ))
        rows.append(_row(f"{algo} SB3 model.predict", t_sb3, None))
    return rows


def main() -> None:
    """Print the rows of ``run`` as a markdown table and as JSON lines."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    p = argparse.ArgumentParser(description="PolicyAgent.predict vs SB3 model.predict")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    rows = run(repeats=args.repeats, quick=args.quick)
    print("| path | median µs | p99 µs | deciding calls median / p99 µs | ×faster than SB3 | max abs Δa A |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        decide = f"{r['decision_median_us']} / {r['decision_p99_us']}" if "decision_median_us" in r else ""
        diff = f"{r['max_abs_diff_A']:.1e}" if "max_abs_diff_A" in r else ""
        print(
            f"| {r['name']} | {r['median_us']} | {r['p99_us']} | {decide} "
            f"| {r.get('speedup_vs_sb3', '')} | {diff} |"
        )
    for r in rows:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
