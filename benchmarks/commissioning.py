"""Commissioning on plants nobody tuned on: hanging → identified → swung up → caught → re-tuned.

    python benchmarks/commissioning.py [--family tuning|held-out] [--n 100] [--workers 2]

Every member of a ``benchmarks.families`` family (masses ×[0.6, 1.4], kτ ×[0.75, 1.25], arm
friction ×[0.5, 2], arm inertia ×[0.8, 1.2]) runs one ``task="swingup"`` episode per agent
(realistic sensors, the same seed for both agents, ``--duration`` s, default 60): it starts
hanging, and the extension steps from 0 to the member's length in [0.3, 0.6] m at ``--at`` s
(default 30, after every pipeline has reached ``balance`` in the runs reported). The agents are
told only ``PlantParams()``:

- ``self-tuning`` (task ``"swingup"``): the pipeline of ``agents.pipeline``;
- ``swingup-fixed-lqr``: the same swing-up on the nominal model and a fixed LQR from the
  nominal parameters.

Figures:

- **up at the end**: caught, never missed afterwards, |θ2| < 0.2 rad over the last second;
- **gain within 5 %**: every entry of the final gain within 5 % of the LQR designed on the true
  σ at the final length (target ≥ 95 % of the episodes, together with up at the end);
- **paired losses**: episodes where the pipeline falls (misses after a catch, or is not up at
  the end) while ``swingup-fixed-lqr`` stays up (target 0);
- swing-up time (from the start of the swing-up to the first catch: median, p95);
- hanging identification error per parameter (median and worst |σ̂ − σ|/σ at d = 0);
- σ̂2, σ̂3 error at the end.

The truth (``info``) is read by this script only, never by an agent.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

AGENTS = ("self-tuning", "swingup-fixed-lqr")
UP_THETA2 = 0.2
"""|θ2| [rad] from upright allowed over the last second for "up at the end"."""
TOL = 0.05


@dataclass(frozen=True)
class Job:
    """One episode: a family member and an agent."""

    index: int
    agent: str
    seed: int
    params: tuple[tuple[str, float], ...]
    length: float
    duration: float
    at: float


def run_job(job: Job) -> dict[str, Any]:
    """Roll out one episode and return its figures (module docstring)."""
    import gymnasium as gym

    import rip_env
    from agents.fixed_lqr import design_gain
    from agents.registry import make_agent
    from rip_env.params import PlantParams, sigma

    dt = 1e-3
    n = int(round(job.duration / dt))
    env = gym.make(rip_env.ENV_ID, obs_mode="sensors", task="swingup", control_dt=dt, episode_seconds=job.duration)
    kw: dict[str, Any] = {"task": "swingup"} if job.agent == "self-tuning" else {}
    agent: Any = make_agent(job.agent, obs_mode="sensors", control_dt=dt, params=PlantParams(), **kw)
    ext = {"profile": "step", "start": 0.0, "end": job.length, "at": job.at}
    obs, info = env.reset(seed=job.seed, options={"params": dict(job.params), "extension": ext})
    agent.reset()
    plant = env.unwrapped.episode_params
    last = int(round(1.0 / dt))
    th2_tail = np.zeros(last)
    phases: list[tuple[float, str]] = []
    ph = None
    terminated = False
    k = 0
    for k in range(n):
        a, _ = agent.predict(obs)
        obs, _, terminated, truncated, info = env.step(a)
        p = agent.phase
        if p != ph:
            ph = p
            phases.append((round(float(info["time"]), 3), str(p)))
        th2 = float(info["state"][2])
        th2_tail[k % last] = abs(math.remainder(th2, 2 * math.pi))
        if terminated or truncated:
            break
    env.close()
    names = [p for _, p in phases]
    t_swing = next((t for t, p in phases if p == "swing_up"), None)
    t_catch = next((t for t, p in phases if p not in ("identify", "swing_up")), None)
    misses = sum(1 for a, b in zip(names, names[1:]) if b == "swing_up" and a != "identify")
    caught = t_catch is not None
    up_end = caught and not terminated and k == n - 1 and float(th2_tail.max()) < UP_THETA2
    stays_up = up_end and misses == 0
    out: dict[str, Any] = {
        "index": job.index, "agent": job.agent, "seed": job.seed, "length": job.length,
        "terminated": bool(terminated), "caught": caught, "misses": misses, "up_end": up_end,
        "stays_up": stays_up, "t_catch": t_catch,
        "swing_time": None if t_catch is None else t_catch - (t_swing if t_swing is not None else 0.0),
        "phases": phases[:40],
    }
    s_true = np.asarray(info["sigma"])
    f_true = design_gain(s_true, plant.arm_length, plant.gravity)
    f = np.asarray(agent.gain, dtype=float)
    out["gain_err"] = float(np.max(np.abs(f - f_true) / np.abs(f_true)))
    if job.agent == "self-tuning":
        sh = np.asarray(agent.sigma_hat)
        out["sigma_err"] = (np.abs(sh[1:3] - s_true[1:3]) / s_true[1:3]).tolist()
        if agent.identified is not None:
            s0 = sigma(plant, 0.0)
            out["ident_err"] = (np.abs(agent.identified - s0) / s0).tolist()
    return out


def _pct(x: np.ndarray) -> str:
    return f"{100 * np.mean(x):.0f} %"


def summarize(rows: dict[str, list[dict[str, Any]]]) -> str:
    """Markdown summary of the figures of the module docstring."""
    st, fx = rows["self-tuning"], rows["swingup-fixed-lqr"]
    n = len(st)
    st_up = np.array([r["stays_up"] for r in st])
    fx_up = np.array([r["stays_up"] for r in fx])
    st_gain = np.array([r["gain_err"] <= TOL for r in st])
    lines = [
        f"{n} plants, {n} paired episodes per agent.",
        "",
        "| agent | caught | stays up to the end | up with every gain entry within 5 % | swing-up time median / p95 [s] | misses (episodes) |",
        "|---|---|---|---|---|---|",
    ]
    for name, rs, up in (("self-tuning (pipeline)", st, st_up), ("swingup-fixed-lqr", fx, fx_up)):
        sw = np.array([r["swing_time"] for r in rs if r["swing_time"] is not None], dtype=float)
        both = up & np.array([r["gain_err"] <= TOL for r in rs])
        med = f"{np.median(sw):.2f} / {np.percentile(sw, 95):.2f}" if sw.size else "–"
        lines.append(
            f"| {name} | {_pct(np.array([r['caught'] for r in rs]))} | {_pct(up)} | {_pct(both)} | {med} "
            f"| {sum(1 for r in rs if r['misses'])} |"
        )
    losses = int(np.sum(fx_up & ~st_up))
    lines += ["", f"Paired losses (pipeline falls, swingup-fixed-lqr stays up): **{losses}**; "
              f"the reverse: {int(np.sum(st_up & ~fx_up))}.",
              f"Pipeline up with every gain entry within 5 %: {_pct(st_up & st_gain)} (target ≥ 95 %)."]
    ident = np.array([r["ident_err"] for r in st if "ident_err" in r])
    if ident.size:
        lines += ["", "Hanging identification |σ̂ − σ|/σ at d = 0 [%] (median / worst):", "",
                  "| σ1 | σ2 | σ3 | σ4 | σ5 | σ6 |", "|---|---|---|---|---|---|",
                  "| " + " | ".join(f"{100 * np.median(ident[:, j]):.1f} / {100 * ident[:, j].max():.1f}"
                                    for j in range(6)) + " |"]
    se = np.array([max(r["sigma_err"]) for r in st if "sigma_err" in r])
    if se.size:
        lines += ["", f"σ̂2, σ̂3 within 5 % at the end: {_pct(se <= TOL)} "
                      f"(median {100 * np.median(se):.1f} %, worst {100 * se.max():.1f} %)."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    """Entry point; returns the printed summary."""
    from benchmarks.executors import run_local
    from benchmarks.families import HELD_OUT_SEED, TUNING_SEED, family

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", choices=("tuning", "held-out"), default="held-out")
    ap.add_argument("--n", type=int, default=100, help="plants (default 100)")
    ap.add_argument("--first", type=int, default=0, help="skip the first plants of the family")
    ap.add_argument("--duration", type=float, default=60.0, help="episode length [s] (default 60)")
    ap.add_argument("--at", type=float, default=30.0, help="time of the extension step [s] (default 30)")
    ap.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    ap.add_argument("--json", default=None, help="write every episode's figures to this file")
    a = ap.parse_args(argv)
    if a.n < 1 or a.first < 0:
        ap.error(f"--n: expected >= 1 and --first >= 0, found {a.n}, {a.first}")
    if not (a.duration > a.at > 0):
        ap.error(f"expected 0 < --at < --duration, found --at {a.at}, --duration {a.duration}")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    seed = TUNING_SEED if a.family == "tuning" else HELD_OUT_SEED
    members = family(seed, a.first + a.n)[a.first:]
    jobs = [Job(len(AGENTS) * j + i, name, m.seed, tuple(sorted(m.params.items())), m.length, a.duration, a.at)
            for j, m in enumerate(members) for i, name in enumerate(AGENTS)]
    t0 = time.perf_counter()
    results = run_local(jobs, workers=a.workers, fn=run_job)  # type: ignore[arg-type]
    rows = {name: [r for r in results if r["agent"] == name] for name in AGENTS}
    text = (f"# benchmarks/commissioning.py --family {a.family} --n {a.n}"
            f"{f' --first {a.first}' if a.first else ''} --duration {a.duration:g} --at {a.at:g} "
            f"({time.perf_counter() - t0:.0f} s)\n\n" + summarize(rows))
    print(text)
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1), encoding="utf-8")
    return text


if __name__ == "__main__":
    main()
