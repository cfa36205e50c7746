"""Self-tuning against fixed-lqr on plants that are not the nominal one (issue 11, upright start).

    python benchmarks/mismatch.py [--family tuning|held-out] [--n N] [--variants a,b] [--workers 2]

Every member of a ``benchmarks.families`` family runs one ``task="balance"`` episode (upright
start, realistic sensors or ``--sensor-grade`` G's of ``benchmarks.severity``, the ``nominal``
scenario's reset options with the member's plant and an extension step 0 → its length at
``--at`` s) per agent, with the same seed for every
agent. The agents are told only ``PlantParams()``. Figures per self-tuning variant:

- fall rate, next to ``fixed-lqr``'s on the same episodes;
- **paired losses**: episodes where the variant falls and fixed-lqr stays up (target 0);
- σ̂2, σ̂3 error at the end: the share of episodes with both within 5 % (target ≥ 95 %) and the
  median / worst error;
- the final gain against the LQR designed on the true σ at the final length: share with every
  entry within 5 %, median / worst of the largest entry error.

Variants (``VARIANTS``) are agent configurations (keyword arguments of ``SelfTuningLQR``) so
that the options of holding σ1, σ6 can be compared on the same plants. Rollouts go through
``benchmarks.episode.run_episode`` and ``benchmarks.executors.run_local``. ``--json PATH``
writes every episode's figures; ``--events`` prints the agent's events of each plant instead
(``event_log``: why windows opened, closed, were refused or held, with each σ̂'s error).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.fixed_lqr import design_gain  # noqa: E402
from benchmarks.episode import AgentSpec, EpisodeResult, EpisodeSpec  # noqa: E402
from benchmarks.executors import run_local  # noqa: E402
from benchmarks.families import HELD_OUT_SEED, TUNING_SEED, FamilyMember, family  # noqa: E402
from benchmarks.severity import SENSOR_GRADES, sensor_options  # noqa: E402
from rip_env.params import PlantParams  # noqa: E402

_BEFORE = {"hold": "first-window", "emergency_backoff": False}
"""The hold and the emergency rule of every variant measured before ``best-window-backoff``
became the default (the defaults then)."""
_FAST = {**_BEFORE, "coulomb_sign": "fast"}
_WINDOW_LS = {**_FAST, "candidate": "window-ls"}
_TWO_STAGE = {"coulomb_sign": "centred", "candidate": "two-stage"}

VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "window-ls": _WINDOW_LS,
    "nominal-fixed": {**_WINDOW_LS, "hold": "model"},
    "all-free": {**_WINDOW_LS, "fixed": ()},
    "first-window": {**_WINDOW_LS, "hold": "first-window"},
    "tau45": {**_WINDOW_LS, "tau_f": 0.045},
    "tau60": {**_WINDOW_LS, "tau_f": 0.06},
    "pendulum-row-tau-f": {**_FAST, "pendulum_tau_f": None, "candidate": "rls"},
    "rls-candidate": {**_FAST, "candidate": "rls"},
    "centred-sign": {**_BEFORE, "coulomb_sign": "centred", "candidate": "window-ls"},
    "centred-sign-5ms": {**_BEFORE, "coulomb_sign": "centred", "candidate": "window-ls", "coulomb_half_width": 0.005},
    "centred-sign-20ms": {**_BEFORE, "coulomb_sign": "centred", "candidate": "window-ls", "coulomb_half_width": 0.02},
    "two-stage": {**_BEFORE, **_TWO_STAGE},
    "two-stage-fast-sign": {**_FAST, "candidate": "two-stage"},
    "two-stage-4s": {**_BEFORE, **_TWO_STAGE, "min_estimate_time": 4.0, "recent_time": 4.0},
    "best-window": {**_TWO_STAGE, "hold": "best-window", "emergency_backoff": False},
    "backoff": {**_TWO_STAGE, "hold": "first-window", "emergency_backoff": True},
    "best-window-backoff": {**_TWO_STAGE, "hold": "best-window", "emergency_backoff": True},
    "bcls": {"bias_compensation": True},
    "no-guard": {"coulomb_guard": 0.0},
    "guard30": {"coulomb_guard": 0.03},
    "guard60": {"coulomb_guard": 0.06},
    "guard120": {"coulomb_guard": 0.12},
    "guard150": {"coulomb_guard": 0.15},
    "guard200": {"coulomb_guard": 0.2},
    "no-rescale": {"filter_reference_counts": None},
    "filters-x1.5": {"filter_reference_counts": None, "tau_f": 0.045, "pendulum_tau_f": 0.09, "coulomb_guard": 0.135},
    "filters-x2": {"filter_reference_counts": None, "tau_f": 0.06, "pendulum_tau_f": 0.12, "coulomb_guard": 0.18},
}
"""Self-tuning configurations compared (``SelfTuningLQR`` keyword arguments). ``default`` is
what ``make_agent("self-tuning")`` builds: today ``best-window-backoff`` (below). The others
spell out every setting they differ in from it, so that they keep meaning what the docs' tables
measured: ``window-ls`` is the default before the two-stage fit (the fast Coulomb sign, the
window's least-squares fit as the candidate);
``nominal-fixed`` is ``window-ls`` with σ1, σ6 held at the nominal values all along (the agent
before issue 11); ``all-free`` estimates all six in every window; ``first-window`` (the
hold of all these variants, spelled out) estimates all six in the first window and holds σ1, σ6 at that
window's values afterwards; ``tau45`` and ``tau60`` have a slower regressor filter (τf = 0.045
s, the paper's section 6 value, and 0.06 s); ``pendulum-row-tau-f`` is the agent before the
identification changes of issue 11's upright target: the pendulum row filtered with τf like the
arm row (no ``pendulum_tau_f``) and the RLS σ̂ as the window's candidate; ``rls-candidate`` has
the RLS σ̂ as the candidate; ``centred-sign`` is ``window-ls`` with the Coulomb column's sgn θ̇1
from the centred difference θ1(t + h) − θ1(t − h), h = 10 ms (``coulomb_sign="centred"``),
``-5ms`` and ``-20ms`` with h = 5 and 20 ms; ``two-stage`` is ``centred-sign`` with the
two-stage candidate (``candidate="two-stage"``: σ3/σ2, σ5/σ2 from the pendulum's equation with
θ̈2 as the output, then the scale from the arm's equation with θ̈2 eliminated), the default
before ``best-window-backoff``; ``two-stage-fast-sign`` the same candidate with the fast sign;
``two-stage-4s`` ``two-stage`` with windows of at least 4 s and the candidate and checks on
their last 4 s (2 s by default); ``best-window`` is ``two-stage`` with ``hold="best-window"``
(σ1, σ6 re-held at a later window's all-free fit when it determines σ1 better); ``backoff`` is
``two-stage`` with ``emergency_backoff=True`` (a confirmation window that ends in another
emergency makes the next one excite at half the amplitude); ``best-window-backoff`` both, the
default."""

TOL = 0.05
"""Relative tolerance of the σ̂ and gain figures."""


def specs_for(members: list[FamilyMember], variants: list[str], duration: float, at: float,
              sensor_grade: int = 0) -> list[EpisodeSpec]:
    """One ``fixed-lqr`` episode and one per variant for every member."""
    agents = [AgentSpec("fixed-lqr", "sensors", 1e-3)] + [
        AgentSpec("self-tuning", "sensors", 1e-3, tuple(sorted(VARIANTS[v].items()))) for v in variants
    ]
    out = []
    for m in members:
        options = (("params", m.params), ("extension", m.extension(at)),
                   *sensor_options(sensor_grade).items())
        for a in agents:
            out.append(EpisodeSpec(len(out), a, "nominal", m.seed, duration, options=options))
    return out


def _figures(r: EpisodeResult, plant: PlantParams) -> dict[str, Any]:
    up = not r.terminated
    out: dict[str, Any] = {"up": up, "steps": r.n_steps, "error": r.error}
    fin = r.final
    if "sigma_hat" in fin:
        s, sh = np.array(fin["sigma"]), np.array(fin["sigma_hat"])
        out["sigma_err"] = (np.abs(sh[1:3] - s[1:3]) / np.abs(s[1:3])).tolist()
    if "gain" in fin:
        f_true = design_gain(np.array(fin["sigma"]), plant.arm_length, plant.gravity)
        out["gain_err"] = float(np.max(np.abs(np.array(fin["gain"]) - f_true) / np.abs(f_true)))
    return out


def summarize(rows: list[dict[str, Any]], variants: list[str]) -> str:
    """Markdown table of the figures of the module docstring."""
    n = len(rows)
    fixed_up = np.array([r["fixed-lqr"]["up"] for r in rows])
    lines = [
        f"{n} plants; fixed-lqr falls in {int(np.sum(~fixed_up))} ({100 * np.mean(~fixed_up):.0f} %).",
        "",
        "| variant | falls | falls where fixed-lqr stays up | σ̂2,3 within 5 % | σ̂2,3 err median / worst [%] "
        "| gain within 5 % | gain err median / worst [%] |",
        "|---|---|---|---|---|---|---|",
    ]
    for v in variants:
        up = np.array([r[v]["up"] for r in rows])
        losses = int(np.sum(fixed_up & ~up))
        se = np.array([max(r[v].get("sigma_err", [math.nan])) for r in rows])
        ge = np.array([r[v].get("gain_err", math.nan) for r in rows])
        ok_s = np.mean(se <= TOL)
        ok_g = np.mean(ge <= TOL)
        lines.append(
            f"| {v} | {int(np.sum(~up))} ({100 * np.mean(~up):.0f} %) | {losses} | {100 * ok_s:.0f} % "
            f"| {100 * np.nanmedian(se):.1f} / {100 * np.nanmax(se):.1f} | {100 * ok_g:.0f} % "
            f"| {100 * np.nanmedian(ge):.1f} / {100 * np.nanmax(ge):.1f} |"
        )
    return "\n".join(lines)


def event_log(member: FamilyMember, variant: str, duration: float, at: float, sensor_grade: int = 0) -> str:
    """The agent's events (``SelfTuningLQR.events``) in ``member``'s episode of ``variant``, run in
    this process as ``specs_for`` specifies it, each σ̂ with its error against the true σ at the
    end of the episode (meaningful once the extension has reached its final length)."""
    import gymnasium as gym

    from agents.registry import make_agent
    from benchmarks.scenarios import get_scenario
    from rip_env import ENV_ID

    n = int(round(duration / 1e-3))
    env = gym.make(ENV_ID, obs_mode="sensors", control_dt=1e-3, max_episode_steps=n, episode_seconds=None)
    options = get_scenario("nominal").reset_options()
    options.update({"params": member.params, "extension": member.extension(at), **sensor_options(sensor_grade)})
    obs, info = env.reset(seed=member.seed, options=options)
    agent = make_agent("self-tuning", **VARIANTS[variant])
    agent.reset()
    up = True
    for _ in range(n):
        obs, _, terminated, truncated, info = env.step(agent.predict(obs)[0])
        if terminated or truncated:
            up = not terminated
            break
    truth = np.asarray(info["sigma"], dtype=np.float64)  # the harness's, never the agent's
    lines = [f"plant {member.index} ({variant}): {'up' if up else 'fell'} at {info['time']:.2f} s; "
             f"factors {', '.join(f'{k} {v:.2f}' for k, v in member.factors.items())}; length {member.length:.3f} m"]
    for e in agent.events:
        err = ""
        if "sigma_hat" in e:
            err = "  σ̂ err [%]: " + " ".join(f"{v:+.1f}" for v in 100 * (np.array(e["sigma_hat"]) - truth) / truth)
        lines.append(f"{e['t']:7.2f} s  {e['event']}: {e.get('reason', '')}{err}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", choices=("tuning", "held-out"), default="tuning")
    ap.add_argument("--n", type=int, default=20, help="plants in the family (default 20)")
    ap.add_argument("--first", type=int, default=0, help="skip the first plants of the family")
    ap.add_argument("--variants", default="default",
                    help=f"comma-separated, from {list(VARIANTS)} (default: default)")
    ap.add_argument("--duration", type=float, default=30.0, help="episode length [s]")
    ap.add_argument("--at", type=float, default=3.0, help="time of the extension step [s]")
    ap.add_argument("--workers", type=int, default=2, help="local processes (at most 2 here)")
    ap.add_argument("--json", default=None, help="write every episode's figures to this file")
    ap.add_argument("--sensor-grade", type=int, default=0, choices=(0, *SENSOR_GRADES),
                    help="degraded sensors of benchmarks/severity.py's grade (0: the realistic default)")
    ap.add_argument("--events", action="store_true",
                    help="print each plant's self-tuning events instead (in this process, no fixed-lqr, no table)")
    args = ap.parse_args(argv)
    variants = [v for v in args.variants.split(",") if v]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        ap.error(f"--variants: expected names from {list(VARIANTS)}, found {unknown}")
    if args.n < 1 or args.first < 0:
        ap.error(f"--n: expected >= 1 and --first >= 0, found {args.n}, {args.first}")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    seed = TUNING_SEED if args.family == "tuning" else HELD_OUT_SEED
    members = family(seed, args.first + args.n)[args.first:]
    if args.events:
        text = "\n\n".join(event_log(m, v, args.duration, args.at, args.sensor_grade)
                             for m in members for v in variants)
        print(text)
        return text
    specs = specs_for(members, variants, args.duration, args.at, args.sensor_grade)
    t0 = time.perf_counter()
    results = run_local(specs, workers=args.workers)
    per = 1 + len(variants)
    rows = []
    for j, m in enumerate(members):
        block = results[j * per:(j + 1) * per]
        plant = m.plant()
        row: dict[str, Any] = {"index": m.index, "seed": m.seed, "length": m.length, "factors": m.factors,
                               "fixed-lqr": _figures(block[0], plant)}
        for v, r in zip(variants, block[1:]):
            row[v] = _figures(r, plant)
        rows.append(row)
    text = (f"# benchmarks/mismatch.py --family {args.family} --n {args.n}"
            f"{f' --first {args.first}' if args.first else ''}"
            f"{f' --sensor-grade {args.sensor_grade}' if args.sensor_grade else ''} --variants {','.join(variants)} "
            f"({time.perf_counter() - t0:.0f} s)\n\n" + summarize(rows, variants))
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return text


if __name__ == "__main__":
    main()
