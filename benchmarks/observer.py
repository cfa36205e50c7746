#!/usr/bin/env python
"""Current chatter of the LQR agents with the G1 velocity filters against the Kalman observer.

``python benchmarks/observer.py [--seeds 0,1,2] [--duration 40] [--window 30 40]``

Protocol (issue 17): the default plant balanced from near upright; the extension ramps
0 → 0.55 m from t = 2 s over 11 s (0.05 m/s) and is then held (``ramp``), or stays at 0
(``d=0``). Over the window 30-40 s (the length held, the gains settled) the script reports,
for each agent (self-tuning, oracle-lqr, fixed-lqr, pipeline), sensors (``realistic``:
4096-count encoders, 0.02 A current noise; ``ideal``: exact) and estimator (``filter``: G1
velocity filters, the estimator before the observer; ``kalman``: ``agents.observer``):

- RMS current: RMS of the agent's command [A];
- RMS Δ: RMS of the command's change per 1 ms step [A];
- peak: max |command| [A]; peak Δ: max |change per step| [A];
- fell: episodes of the seeds that ended before the horizon (|θ2| > 0.5 rad or the arm limit).

``pipeline`` is the commissioning pipeline (``make_agent("self-tuning", task="swingup")``):
it starts hanging, identifies, swings up and catches, so its whole protocol (the extension
profile and the window) is shifted by ``PIPELINE_DELAY`` = 20 s (the catch comes well before,
``benchmarks/commissioning.py``); after the catch it is the self-tuning agent.

Figures are means over the seeds (episodes that fell are left out of the means). Column
realistic / ideal: the ratio of the RMS currents of the same agent and estimator with the two
sensor sets (the issue's target: ≤ 1.5 for self-tuning and oracle-lqr with the observer);
column kalman / filter: the ratio of the RMS currents of the observer and the filters with the
same agent and sensors.
"""

from __future__ import annotations

import argparse
import os
import sys

if __package__ in (None, ""):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rip_env  # noqa: E402,F401  (registers the env)
from agents.registry import make_agent  # noqa: E402
from rip_env.params import PlantParams  # noqa: E402

PROFILES: dict[str, dict[str, Any]] = {
    "ramp": {"profile": "ramp", "start": 0.0, "end": 0.55, "t0": 2.0, "duration": 11.0},
    "d=0": {"profile": "constant", "value": 0.0},
}
AGENTS = ("self-tuning", "oracle-lqr", "fixed-lqr", "pipeline")
PIPELINE_DELAY = 20.0
"""Shift [s] of the pipeline's protocol: its swing-up and catch come first (module docstring)."""
SENSORS = ("realistic", "ideal")
ESTIMATORS = ("filter", "kalman")


def episode(
    agent_name: str, estimator: str, sensors: str, profile: str, seed: int, duration: float,
    window: tuple[float, float],
) -> dict[str, float]:
    """One episode; the command statistics over ``window`` [s] (NaN if it fell before)."""
    dt = 1e-3
    prof = dict(PROFILES[profile])
    kw: dict[str, Any] = {}
    name = agent_name
    if agent_name == "pipeline":
        name, kw = "self-tuning", {"task": "swingup"}
        duration += PIPELINE_DELAY
        window = (window[0] + PIPELINE_DELAY, window[1] + PIPELINE_DELAY)
        if "t0" in prof:
            prof["t0"] += PIPELINE_DELAY
    # the env's own horizon (``episode_seconds``, 20 s by default) would truncate the episode
    env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", sensors=sensors,
                   episode_seconds=duration + 1.0, **kw)
    agent = make_agent(name, obs_mode="sensors", control_dt=dt, params=PlantParams(),
                       estimator=estimator, **kw)
    obs, _ = env.reset(seed=seed, options={"extension": prof})
    agent.reset()
    n = int(round(duration / dt))
    u = np.full(n, np.nan)
    fell = False
    for k in range(n):
        a, _ = agent.predict(obs)
        u[k] = float(a[0])
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            fell = bool(term)
            break
    env.close()
    lo, hi = int(round(window[0] / dt)), int(round(window[1] / dt))
    seg = u[lo:hi]
    if fell or not np.all(np.isfinite(seg)):
        return {"fell": 1.0, "rms": np.nan, "rms_du": np.nan, "peak": np.nan, "peak_du": np.nan}
    du = np.diff(u[lo - 1:hi])
    return {"fell": 0.0, "rms": float(np.sqrt(np.mean(seg**2))), "rms_du": float(np.sqrt(np.mean(du**2))),
            "peak": float(np.max(np.abs(seg))), "peak_du": float(np.max(np.abs(du)))}


def run(seeds: tuple[int, ...], duration: float, window: tuple[float, float],
        agents: tuple[str, ...] = AGENTS, profiles: tuple[str, ...] = tuple(PROFILES)) -> list[dict[str, Any]]:
    """One row per profile, agent, estimator and sensors: means over ``seeds``."""
    rows = []
    for profile in profiles:
        for name in agents:
            for est in ESTIMATORS:
                for sensors in SENSORS:
                    res = [episode(name, est, sensors, profile, s, duration, window) for s in seeds]
                    row: dict[str, Any] = {"profile": profile, "agent": name, "estimator": est, "sensors": sensors,
                                           "fell": int(sum(r["fell"] for r in res)), "n": len(res)}
                    for key in ("rms", "rms_du", "peak", "peak_du"):
                        vals = [r[key] for r in res if np.isfinite(r[key])]
                        row[key] = float(np.mean(vals)) if vals else np.nan
                    rows.append(row)
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of ``run``'s rows with the realistic / ideal ratio."""
    ideal = {(r["profile"], r["agent"], r["estimator"]): r["rms"] for r in rows if r["sensors"] == "ideal"}
    filt = {(r["profile"], r["agent"], r["sensors"]): r["rms"] for r in rows if r["estimator"] == "filter"}

    def ratio(num: float, den: float) -> str:
        return f"{num / den:.2f}" if np.isfinite(num) and np.isfinite(den) and den > 0 else "n/a"

    out = ["| d | agent | estimator | sensors | RMS current [A] | RMS Δ per step [A] | peak [A] | "
           "peak Δ [A] | fell | realistic / ideal | kalman / filter |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        vs_ideal = ""
        if r["sensors"] == "realistic":
            vs_ideal = ratio(r["rms"], ideal.get((r["profile"], r["agent"], r["estimator"]), np.nan))
        vs_filter = ""
        if r["estimator"] == "kalman":
            vs_filter = ratio(r["rms"], filt.get((r["profile"], r["agent"], r["sensors"]), np.nan))
        d = "0 → 0.55 m" if r["profile"] == "ramp" else "0"
        out.append(f"| {d} | {r['agent']} | {r['estimator']} | {r['sensors']} | {r['rms']:.3f} | "
                   f"{r['rms_du']:.3f} | {r['peak']:.2f} | {r['peak_du']:.3f} | {r['fell']}/{r['n']} | "
                   f"{vs_ideal} | {vs_filter} |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="0", help="comma-separated seeds (default 0)")
    ap.add_argument("--duration", type=float, default=40.0, help="episode length [s]")
    ap.add_argument("--window", type=float, nargs=2, default=(30.0, 40.0), metavar=("T0", "T1"),
                    help="measurement window [s]")
    ap.add_argument("--agents", nargs="+", default=list(AGENTS), choices=list(AGENTS))
    ap.add_argument("--profiles", nargs="+", default=list(PROFILES), choices=list(PROFILES))
    args = ap.parse_args()
    seeds = tuple(int(s) for s in args.seeds.split(",") if s.strip())
    if not 0 < args.window[0] < args.window[1] <= args.duration:
        ap.error(f"--window: expected 0 < T0 < T1 <= duration, found {args.window}")
    print(table(run(seeds, args.duration, tuple(args.window), tuple(args.agents), tuple(args.profiles))))


if __name__ == "__main__":
    main()
