"""Swing-up success and time of the energy swing-up + catch + LQR (``python benchmarks/swingup.py``).

Each episode: ``task="swingup"`` (hanging, seeded perturbation), realistic sensors, a constant
extension d ∈ {0, 0.3, 0.6} m, at most ``--horizon`` s. Success: the agent is in ``balance``
and the pendulum stays upright (|θ2| < 0.2 rad, no termination) for ``--hold`` s; the
swing-up time is the time of the catch that led to it (misses and re-tries included).

Plants: the nominal ``PlantParams()`` over ``--seeds`` seeds, and a seeded mismatched family of
``--plants`` plants (seed ``--family-seed``), each factor drawn uniformly: base-link and
extension mass ×[0.6, 1.4] (each link's inertia scaled with its mass), torque constant
×[0.75, 1.25], arm viscous, arm Coulomb and pendulum viscous friction ×[0.5, 2] (each its own
factor), arm inertia ×[0.8, 1.2].

Controllers (``agents.swingup_agent.SwingUpFixedLQR``):

- ``nominal``: told only the nominal parameters: the swing-up model
  ``model_coefficients(PlantParams())`` and the LQR of the nominal σ at the episode's d;
- ``registry``: ``make_agent("swingup-fixed-lqr")`` as registered (LQR of the nominal σ at
  d = 0, as ``fixed-lqr``);
- ``oracle``: the model and the LQR from the true plant (σ at d) — an upper bound, labelled so.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import gymnasium as gym
import numpy as np

import rip_env  # noqa: F401  (registers the env)
from agents.fixed_lqr import design_gain
from agents.registry import make_agent
from agents.swingup import model_coefficients
from agents.swingup_agent import SwingUpFixedLQR
from rip_env.params import PlantParams, sigma

EXTENSIONS = (0.0, 0.3, 0.6)


def family(n: int, seed: int) -> list[PlantParams]:
    """The mismatched plants (module docstring), seeded."""
    rng = np.random.default_rng(seed)
    p0 = PlantParams()
    out = []
    for _ in range(n):
        mb, me = rng.uniform(0.6, 1.4, size=2)
        kt = rng.uniform(0.75, 1.25)
        fv, fc, fp = rng.uniform(0.5, 2.0, size=3)
        ja = rng.uniform(0.8, 1.2)
        out.append(p0.replace(
            base_mass=p0.base_mass * mb, base_inertia=p0.base_inertia * mb,
            extension_mass=p0.extension_mass * me, extension_inertia=p0.extension_inertia * me,
            torque_constant=p0.torque_constant * kt, arm_viscous=p0.arm_viscous * fv,
            arm_coulomb=p0.arm_coulomb * fc, pendulum_viscous=p0.pendulum_viscous * fp,
            arm_inertia=p0.arm_inertia * ja,
        ))
    return out


def agent_for(kind: str, truth: PlantParams, d: float) -> SwingUpFixedLQR:
    """The controller ``kind`` (module docstring) for a plant ``truth`` at extension d [m]."""
    nominal = PlantParams()
    if kind == "registry":
        a = make_agent("swingup-fixed-lqr", obs_mode="sensors")
        assert isinstance(a, SwingUpFixedLQR)
        return a
    if kind == "nominal":
        return SwingUpFixedLQR(obs_mode="sensors", params=nominal, design_extension=d)
    if kind == "oracle":
        gain = design_gain(sigma(truth, d), truth.arm_length, truth.gravity)
        return SwingUpFixedLQR(obs_mode="sensors", params=nominal, model=model_coefficients(truth), gain=gain)
    raise ValueError(f"kind: expected 'nominal', 'registry' or 'oracle', found {kind!r}")


def episode(kind: str, truth: PlantParams, d: float, seed: int, horizon: float, hold: float) -> dict[str, Any]:
    """One episode; returns success, swing-up time [s], misses, max |θ1| while swinging [rad]."""
    env = gym.make("RotaryPendulumExtensible-v0", task="swingup", obs_mode="sensors",
                   extension=d, max_episode_steps=None)
    agent = agent_for(kind, truth, d)
    obs, _ = env.reset(seed=seed, options={"params": {
        f: getattr(truth, f) for f in ("base_mass", "base_inertia", "extension_mass", "extension_inertia",
                                       "torque_constant", "arm_viscous", "arm_coulomb",
                                       "pendulum_viscous", "arm_inertia")}})
    dt = env.unwrapped.control_dt
    n_hold = int(round(hold / dt))
    upright = 0
    caught_at = math.nan
    max_arm = 0.0
    ok = False
    term = False
    for k in range(int(round(horizon / dt))):
        action, _ = agent.predict(obs)
        obs, _, term, _, info = env.step(action)
        if term:
            break
        x = info["state"]
        if agent.phase == "balance":
            if upright == 0:
                caught_at = agent.events[-1][0] * dt if agent.events else 0.0
            upright = upright + 1 if abs(math.remainder(x[2], 2 * math.pi)) < 0.2 else 0
            if upright >= n_hold:
                ok = True
                break
        else:
            upright = 0
            max_arm = max(max_arm, abs(float(x[0])))
    env.close()
    misses = sum(1 for _, e, _ in agent.events if e == "missed")
    return {"ok": ok, "time": caught_at if ok else math.nan, "misses": misses,
            "max_arm": max_arm, "terminated": bool(term)}


def summary(rows: list[dict[str, Any]]) -> str:
    ok = [r for r in rows if r["ok"]]
    times = np.array([r["time"] for r in ok])
    med = f"{np.median(times):5.2f}" if ok else "  n/a"
    p95 = f"{np.percentile(times, 95):5.2f}" if ok else "  n/a"
    return (f"{len(ok):3d}/{len(rows):<3d} up, time median {med} s p95 {p95} s, "
            f"misses {sum(r['misses'] for r in rows):3d}, terminated {sum(r['terminated'] for r in rows):2d}, "
            f"max|θ1| swinging {max(r['max_arm'] for r in rows):.2f} rad")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="episodes per extension on the nominal plant")
    ap.add_argument("--plants", type=int, default=20, help="plants of the mismatched family")
    ap.add_argument("--family-seed", type=int, default=2026)
    ap.add_argument("--horizon", type=float, default=40.0, help="longest episode [s]")
    ap.add_argument("--hold", type=float, default=3.0, help="upright time that counts as success [s]")
    args = ap.parse_args()
    t0 = time.perf_counter()
    plants = family(args.plants, args.family_seed)
    print(f"swing-up benchmark: horizon {args.horizon} s, success = balance + |θ2| < 0.2 rad for {args.hold} s")
    for d in EXTENSIONS:
        print(f"d = {d:.1f} m")
        for kind in ("registry", "nominal", "oracle"):
            rows = [episode(kind, PlantParams(), d, s, args.horizon, args.hold) for s in range(args.seeds)]
            print(f"  nominal plant, {kind:8s}{' (true σ)' if kind == 'oracle' else '         '}: {summary(rows)}")
        for kind in ("nominal", "oracle"):
            rows = [episode(kind, p, d, 100 + j, args.horizon, args.hold) for j, p in enumerate(plants)]
            print(f"  family,        {kind:8s}{' (true σ)' if kind == 'oracle' else '         '}: {summary(rows)}")
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
