"""Reproduction of the paper's tables and figures: ``python benchmarks/paper.py [--quick] [--out DIR]``.

Writes ``report.md`` and PNG figures into ``results/paper/`` (default):

- Table 2: the LQR gain from Table 1 (l1 = 0.435 m) against the paper's.
- Table 3: estimation errors after k = 10000 samples at T = 1 ms for τf = 0.01, 0.02, 0.03,
  with noise-free angles (``sensors="ideal"``, section 5) and with the realistic sensors
  (4096-count encoders, current noise), next to the paper's values. All six parameters are
  estimated from a prior at half of Table 1, with the full excitation (20) (a = 2 A, bounds
  widened so that the supervisor does not cut it at d = 0) on top of the Table 2 gain.
- Fig. 5: parameter transitions (τf = 0.02, noise-free).
- Figs. 9/10: eigenvalue transitions with the realistic sensors, all parameters free against
  σ1 and σ6 fixed; the gate's convergence time against the paper's 2 s.
- Figs. 11-13: self-tuning runs in which the pendulum is extended while balanced beyond the
  nominal gain's linear stability limit d ≈ 0.53 m (``SCENARIOS``: 0 → 0.55 m on the default
  plant, 0 → 0.6 m slowly and at the drive's full speed on a frictionless arm): actuating
  value, arm and pendulum angles with the estimation windows marked; the final gain against
  the LQR designed on the true σ at the final length (the oracle), and the fixed-gain LQR on
  the same scenario.
- Section 6 / Table 4: the downward identification (task "hanging") and its first gain.

The true σ (``info["sigma"]``) is used here only for scoring. ``--quick`` runs a shortened
version (< 1 min) for the test suite; ``--seeds N`` adds every extension scenario for seeds
0..N-1 (``ROBUSTNESS``).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import rip_env  # noqa: F401  (registers the env)
from agents.base import PerEnvAgent
from agents.excitation import ExcitationConfig
from agents.fixed_lqr import FixedLQR, design_gain
from agents.lqr import lqr
from agents.oracle import OracleLQR
from agents.self_tuning import PHASES, SelfTuningLQR
from rip_env.linear import linear_matrices
from rip_env.params import TABLE1_SIGMA, PlantParams, sigma

T1 = np.array(TABLE1_SIGMA)
PAPER_F = np.array([-0.98, -1.5, 35.9, 6.61])
NOTES_F = np.array([-1.000, -1.569, 35.92, 6.646])
PAPER_TABLE3 = {
    0.01: [0.0, 0.16, 0.13, 3.30, 0.0, 0.0],
    0.02: [0.08, 0.82, 0.77, 3.30, 0.0, 0.0],
    0.03: [0.08, 2.00, 1.90, 3.30, 0.0, 0.0],
}
TABLE3_TARGET = {0.01: 1.0, 0.02: 3.0, 0.03: 6.0}
FULL_EXCITATION = ExcitationConfig(theta2_soft=0.35, theta2_hard=0.45, theta1_soft=2.5, theta1_hard=3.0)
"""The paper's excitation with the supervisor's bounds widened (Table 3 runs at d = 0)."""


def _env(sensors: str, **kw: Any) -> gym.Env:
    return gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", sensors=sensors,
                    max_episode_steps=10**8, **kw)


SCENARIOS: dict[str, dict[str, Any]] = {
    "default plant, 0 → 0.55 m": {"d_end": 0.55, "t0": 2.0, "duration": 11.0, "steps": 40000,
                                  "plant": {}, "agent": {}},
    "frictionless arm (σ6 = 0), 0 → 0.6 m": {"d_end": 0.6, "t0": 2.0, "duration": 12.0, "steps": 40000,
                                             "plant": {"arm_coulomb": 0.0}, "agent": {"fixed": (0,)}},
    "frictionless arm, fast ramp 0 → 0.6 m in 3 s (drive speed limit)": {
        "d_end": 0.6, "t0": 2.0, "duration": 3.0, "steps": 20000,
        "plant": {"arm_coulomb": 0.0}, "agent": {"fixed": (0,)}},
}
SCENARIOS_NOTE = (
    "The arm's Coulomb friction (σ6 = 0.1 A) damps the small oscillation that the nominal gain "
    "leaves unstable beyond d ≈ 0.53 m, so on the default plant the fixed gain survives the ramp; "
    "on a frictionless arm it does not. There the self-tuning agent estimates σ6 too (only σ1 "
    "fixed), since its nominal σ6 is wrong for that plant."
)
"""Extension scenarios of Figs. 11-13. The arm's Coulomb friction (σ6 = 0.1 A) damps the small
oscillation that the nominal gain leaves unstable beyond d ≈ 0.53 m, so on the default plant the
fixed gain survives; without it, it does not. The self-tuning agent there estimates σ6 too
(only σ1 fixed), since its nominal σ6 is wrong for that plant."""


def rollout(env: gym.Env, agent: PerEnvAgent, steps: int, *, seed: int = 0,
            options: dict[str, Any] | None = None, watch_gate: bool = False) -> dict[str, Any]:
    """Run ``agent`` on ``env`` for ``steps`` control periods; returns a record of the run."""
    obs, info = env.reset(seed=seed, options=options)
    agent.reset()
    n = steps
    rec = {k: np.full(n, np.nan) for k in ("t", "u", "theta1", "theta2", "d")}
    gate_time = math.nan
    fell_at = math.nan
    k = 0
    for k in range(n):
        a, _ = agent.predict(obs)
        obs, _, terminated, _, info = env.step(a)
        st = info["state"]
        rec["t"][k], rec["u"][k], rec["theta1"][k], rec["theta2"][k], rec["d"][k] = (
            info["time"], float(a[0]), st[0], st[2], info["extension"],
        )
        if watch_gate and math.isnan(gate_time) and isinstance(agent, SelfTuningLQR) and agent.gate.converged:
            gate_time = info["time"]
        if terminated:
            fell_at = info["time"]
            break
    for key in rec:
        rec[key] = rec[key][: k + 1]
    rec.update(info=info, fell_at=fell_at, gate_time=gate_time, up=math.isnan(fell_at))
    return rec


# ---------------------------------------------------------------------------- pieces
def table2() -> dict[str, Any]:
    a, b = linear_matrices(T1, 0.435, 9.81)
    q, r = np.diag([1.0, 1.0, 100.0, 1.0]), np.eye(1)
    f = {m: lqr(a, b, q, r, method=m)[0].reshape(-1) for m in ("eigen", "schur")}
    return {"F": f["eigen"], "F_schur": f["schur"], "err_pct": 100 * (f["eigen"] - PAPER_F) / np.abs(PAPER_F)}


def table3(sensors: str, taus: tuple[float, ...], steps: int, fixed: tuple[int, ...] = ()) -> dict[float, Any]:
    out = {}
    for tau in taus:
        # the paper's filters: one τf for both rows of Φ (not the agent's slower pendulum row)
        agent = SelfTuningLQR(obs_mode="sensors", tau_f=tau, pendulum_tau_f=None, fixed=fixed, hold="model",
                              prior=0.5 * T1, start_estimation=True, auto_redesign=False,
                              excitation=FULL_EXCITATION)
        rec = rollout(_env(sensors), agent, steps, options={"state": [0.0, 0.0, 0.0, 0.0]})
        true = rec["info"]["sigma"]
        out[tau] = {"err_pct": 100 * (agent.sigma_hat - true) / true, "up": rec["up"],
                    "history": agent.history, "true": true}
    return out


def eigen_runs(steps: int, tau: float) -> dict[str, Any]:
    out = {}
    for label, fixed in (("all parameters", ()), ("σ1, σ6 fixed", (0, 5))):
        agent = SelfTuningLQR(obs_mode="sensors", tau_f=tau, pendulum_tau_f=None, fixed=fixed, hold="model",
                              prior=0.5 * T1, start_estimation=True, auto_redesign=False)
        rec = rollout(_env("realistic"), agent, steps, seed=1, watch_gate=True)
        a, _ = linear_matrices(rec["info"]["sigma"], 0.435, 9.81)
        true_eig = np.linalg.eigvals(a)
        out[label] = {"history": agent.history, "gate_time": rec["gate_time"], "up": rec["up"],
                      "true_eig": true_eig[np.abs(true_eig) > 1e-9], "sigma_hat": agent.sigma_hat,
                      "err_pct": 100 * (agent.sigma_hat - rec["info"]["sigma"]) / rec["info"]["sigma"]}
    return out


def extension_run(d_end: float, t0: float, duration: float, steps: int,
                  plant: dict[str, float] | None = None, agent: dict[str, Any] | None = None) -> dict[str, Any]:
    """The self-tuning, fixed and oracle LQR on one extension ramp (the agents get the nominal
    params; ``plant`` overrides the true plant's fields)."""
    profile = {"profile": "ramp", "start": 0.0, "end": d_end, "t0": t0, "duration": duration}
    true_params = PlantParams().replace(**(plant or {}))
    runs: dict[str, Any] = {}
    st = SelfTuningLQR(obs_mode="sensors", **(agent or {}))
    runs["self-tuning"] = rollout(_env("realistic", extension=profile, params=true_params), st, steps, seed=1)
    runs["self-tuning"]["agent"] = st
    for name, ag in (("fixed LQR", FixedLQR(obs_mode="sensors")), ("oracle LQR", OracleLQR(obs_mode="sensors"))):
        runs[name] = rollout(_env("realistic", extension=profile, params=true_params), ag, steps, seed=1)
    info = runs["self-tuning"]["info"]
    f_true = design_gain(sigma(true_params, info["extension"]), true_params.arm_length, true_params.gravity)
    runs["oracle_gain"] = f_true
    runs["gain_err_pct"] = 100 * (st.gain - f_true) / np.abs(f_true)
    return runs


ROBUSTNESS = {
    **SCENARIOS,
    "default plant, fast ramp 0 → 0.6 m in 3 s": {
        "d_end": 0.6, "t0": 2.0, "duration": 3.0, "steps": 20000, "plant": {}, "agent": {}},
}
"""The extension scenarios of ``--seeds``: those of the report and a fast ramp on the default plant."""


def robustness(seeds: int) -> dict[str, list[tuple[bool, float]]]:
    """The self-tuning agent on every ``ROBUSTNESS`` scenario for seeds 0 .. seeds-1: per run
    (stayed up, largest |gain error| [%] against the LQR on the true σ at the final length)."""
    out: dict[str, list[tuple[bool, float]]] = {}
    for name, sc in ROBUSTNESS.items():
        profile = {"profile": "ramp", "start": 0.0, "end": sc["d_end"], "t0": sc["t0"],
                   "duration": sc["duration"]}
        true_params = PlantParams().replace(**sc["plant"])
        out[name] = []
        for seed in range(seeds):
            st = SelfTuningLQR(obs_mode="sensors", **sc["agent"])
            rec = rollout(_env("realistic", extension=profile, params=true_params), st, sc["steps"], seed=seed)
            f_true = design_gain(sigma(true_params, rec["info"]["extension"]),
                                 true_params.arm_length, true_params.gravity)
            out[name].append((bool(rec["up"]), float(np.max(np.abs(100 * (st.gain - f_true) / np.abs(f_true))))))
    return out


def hanging_run(steps: int, sensors: str = "realistic") -> dict[str, Any]:
    agent = SelfTuningLQR(obs_mode="sensors", task="hanging", prior=0.5 * T1)
    rec = rollout(_env(sensors, task="hanging"), agent, steps)
    true = rec["info"]["sigma"]
    f_true = design_gain(true, 0.435, 9.81)
    first = agent.first_gain
    return {"agent": agent, "err_pct": 100 * (agent.sigma_hat - true) / true, "first_gain": first,
            "f_true": f_true, "gain_err_pct": None if first is None else 100 * (first - f_true) / np.abs(f_true)}


# ---------------------------------------------------------------------------- figures
def _plots(out: Path, t3: dict[float, Any], eig: dict[str, Any] | None, exts: dict[str, Any]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    # Fig. 5
    tau = 0.02 if 0.02 in t3 else next(iter(t3))
    h = t3[tau]["history"]
    fig, ax = plt.subplots(figsize=(7, 4))
    for j in range(6):
        ax.plot(h["t"], h["sigma_hat"][:, j] / t3[tau]["true"][j], label=f"σ̂{j + 1}/σ{j + 1}")
    ax.set_ylim(0, 2)
    ax.axhline(1.0, color="k", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("estimate / true")
    ax.set_title(f"Fig. 5: parameter transitions (τf = {tau}, noise-free angles)")
    ax.legend(ncol=3, fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig05_parameters.png", dpi=110)
    plt.close(fig)
    names.append("fig05_parameters.png")
    # Figs. 9/10
    if eig is not None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
        for ax, (label, r) in zip(axes, eig.items()):
            e = r["history"]["eigenvalues"]
            t = r["history"]["t"]
            for j in range(3):
                ax.plot(t, e[:, j].real, label=f"Re λ{j + 1}")
            for z in r["true_eig"]:
                ax.axhline(z.real, color="k", lw=0.5, ls="--")
            if not math.isnan(r["gate_time"]):
                ax.axvline(r["gate_time"], color="r", lw=1, label=f"gate converged {r['gate_time']:.2f} s")
            ax.set_ylim(-15, 15)
            ax.set_xlabel("t [s]")
            ax.set_title(f"{'Fig. 9' if label.startswith('all') else 'Fig. 10'}: {label}")
            ax.legend(fontsize=8)
        axes[0].set_ylabel("eigenvalues of A(σ̂) [1/s]")
        fig.tight_layout()
        fig.savefig(out / "fig09_10_eigenvalues.png", dpi=110)
        plt.close(fig)
        names.append("fig09_10_eigenvalues.png")
    # Figs. 11-13
    for n_s, (title_s, ext) in enumerate(exts.items()):
        r = ext["self-tuning"]
        agent: SelfTuningLQR = r["agent"]
        hist = agent.history
        est = np.isin(hist["phase"], [PHASES.index("estimate"), PHASES.index("identify")])
        fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
        series = (("u", "Fig. 11: actuating value u [A]"), ("theta1", "Fig. 12: arm angle θ1 [rad]"),
                  ("theta2", "Fig. 13: pendulum angle θ2 [rad]"), ("d", "extension d [m]"))
        for ax, (key, title) in zip(axes, series):
            ax.plot(r["t"], r[key], lw=0.6, label="self-tuning")
            if key != "u":
                o = ext["fixed LQR"]
                ax.plot(o["t"], o[key], lw=0.6, alpha=0.7,
                        label="fixed LQR" + ("" if o["up"] else f" (fell at {o['fell_at']:.1f} s)"))
            ax.set_ylabel(title, fontsize=8)
            ymin, ymax = ax.get_ylim()
            ax.fill_between(hist["t"], ymin, ymax, where=est, color="orange", alpha=0.2, step="mid",
                            label="estimation window" if key == "u" else None)
            ax.set_ylim(ymin, ymax)
            ax.legend(fontsize=7, loc="upper right")
        axes[0].set_title(title_s)
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        name = f"fig11_13_extension_{n_s + 1}.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        names.append(name)
    return names


# ---------------------------------------------------------------------------- report
def _fmt(v: np.ndarray, nd: int = 2) -> str:
    return " | ".join(f"{x:.{nd}f}" for x in v)


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description="Reproduce the paper's tables and figures.")
    ap.add_argument("--quick", action="store_true", help="short version (< 1 min)")
    ap.add_argument("--out", default=os.path.join("results", "paper"))
    ap.add_argument("--seeds", type=int, default=0,
                    help="also run every extension scenario (and a fast ramp on the default plant) "
                         "for seeds 0..N-1 with the self-tuning agent")
    args = ap.parse_args(argv)
    if args.seeds < 0:
        ap.error(f"--seeds: expected a number of seeds >= 0, found {args.seeds}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    quick = args.quick
    steps3 = 3000 if quick else 10000
    taus = (0.01,) if quick else (0.01, 0.02, 0.03)

    t2 = table2()
    t3_ideal = table3("ideal", taus, steps3)
    t3_real = table3("realistic", taus, steps3)
    t3_real_fixed = {} if quick else table3("realistic", taus, steps3, fixed=(0, 5))
    eig = None if quick else eigen_runs(10000, 0.03)
    if quick:
        exts = {"default plant, 0 → 0.3 m (quick)": extension_run(0.3, 1.0, 2.0, 12000)}
    else:
        exts = {k: extension_run(**v) for k, v in SCENARIOS.items()}
    hang = None if quick else hanging_run(8000)
    robust = robustness(args.seeds) if args.seeds > 0 else {}
    figs = _plots(out, t3_ideal, eig, exts)

    L: list[str] = []
    L.append("# Reproduction of Ratiroch-Anant, Anabuki & Hirata: self-tuning LQR\n")
    L.append(f"Generated by `python benchmarks/paper.py{' --quick' if quick else ''}` "
             f"in {time.perf_counter() - t_start:.0f} s. Default plant: Table 1 at d = 0, l1 = 0.435 m, "
             "T = 1 ms. The true σ is used only for scoring.\n")
    L.append("## Table 2: optimal feedback gain\n")
    L.append("| | F1 | F2 | F3 | F4 |\n|---|---|---|---|---|")
    L.append(f"| paper | {_fmt(PAPER_F)} |")
    L.append(f"| NOTES.md (exact) | {_fmt(NOTES_F, 3)} |")
    L.append(f"| this code, eigenvector method | {_fmt(t2['F'], 4)} |")
    L.append(f"| this code, ordered Schur | {_fmt(t2['F_schur'], 4)} |")
    L.append(f"| error vs paper [%] | {_fmt(t2['err_pct'])} |\n")
    ok2 = bool(np.all(np.abs(t2["err_pct"]) <= 5))
    L.append(f"Within 5 % of the paper per entry: **{'yes' if ok2 else 'no'}**.\n")

    def t3_table(title: str, res: dict[float, Any], with_target: bool) -> None:
        if not res:
            return
        L.append(f"### {title}\n")
        L.append("| τf [s] | | σ̂1 | σ̂2 | σ̂3 | σ̂4 | σ̂5 | σ̂6 | max abs | target |\n|---|---|---|---|---|---|---|---|---|---|")
        for tau, r in res.items():
            e = r["err_pct"]
            tgt = TABLE3_TARGET[tau]
            verdict = ("met" if np.abs(e).max() <= tgt else "**missed**") if with_target else "–"
            L.append(f"| {tau} | this code | {_fmt(e)} | {np.abs(e).max():.2f} | ≤ {tgt} %: {verdict} |")
            L.append(f"| {tau} | paper | {_fmt(np.array(PAPER_TABLE3[tau]))} | | |")
            if not r["up"]:
                L.append(f"| {tau} | (the pendulum fell during this run) | | | | | | | | |")
        L.append("")

    L.append(f"## Table 3: estimation errors after k = {steps3} samples [%] (estimate − true)/true\n")
    L.append("All six parameters free, prior σ̂(0) = 0.5·Table 1, P(0) = 100·I, λ(0) = 0.98, μ = 0.002, "
             "full excitation (20) with a = 2 A on top of the Table 2 gain, from rest upright.\n")
    t3_table("Noise-free angles (sensors='ideal', section 5)", t3_ideal, True)
    t3_table("Realistic sensors (4096-count encoders, 0.02 A current noise), all free", t3_real, False)
    t3_table("Realistic sensors, σ1 and σ6 fixed at their nominal values (section 7)", t3_real_fixed, False)

    if eig is not None:
        L.append("## Figs. 9/10: eigenvalue convergence (realistic sensors, τf = 0.03)\n")
        L.append("Gate: eigenvalues of A(σ̂) every 10 samples; converged when all stored values over the "
                 "last 1 s lie within 2 % (relative, vector norm) of the current ones.\n")
        L.append("| case | gate converged at [s] | paper | final σ̂ errors [%] |\n|---|---|---|---|")
        for label, r in eig.items():
            gt = "never" if math.isnan(r["gate_time"]) else f"{r['gate_time']:.2f}"
            L.append(f"| {label} | {gt} | ≈ 2 s (Fig. 9; faster in Fig. 10) | "
                     f"{', '.join(f'{x:.1f}' for x in r['err_pct'])} |")
        L.append("")

    L.append("## Figs. 11-13: extension while balanced (realistic sensors)\n")
    L.append(SCENARIOS_NOTE + "\n")
    ok_ext_all = True
    for title_s, ext in exts.items():
        st = ext["self-tuning"]
        agent: SelfTuningLQR = st["agent"]
        d_end = st["info"]["extension"]
        L.append(f"### {title_s}\n")
        L.append(f"Extension ramp 0 → {d_end:.3f} m (true, at the end). Outcome per controller:\n")
        L.append("| controller | stayed up | fell at [s] | max abs θ2 [rad] |\n|---|---|---|---|")
        for name in ("self-tuning", "fixed LQR", "oracle LQR"):
            r = ext[name]
            fell = "–" if r["up"] else f"{r['fell_at']:.2f}"
            L.append(f"| {name} | {'yes' if r['up'] else 'no'} | {fell} | {np.nanmax(np.abs(r['theta2'])):.3f} |")
        L.append("\nSelf-tuning events:\n")
        for e in agent.events:
            extra = f" — gain {np.round(e['gain'], 3).tolist()}" if "gain" in e else ""
            L.append(f"- t = {e['t']:.2f} s: {e['event']} ({e['reason']}){extra}")
        L.append("\nFinal gain against the LQR on the true σ at the final length (oracle):\n")
        L.append("| | F1 | F2 | F3 | F4 |\n|---|---|---|---|---|")
        L.append(f"| self-tuning | {_fmt(agent.gain, 3)} |")
        L.append(f"| oracle | {_fmt(ext['oracle_gain'], 3)} |")
        L.append(f"| error [%] | {_fmt(ext['gain_err_pct'])} |")
        ok_ext = st["up"] and bool(np.all(np.abs(ext["gain_err_pct"]) <= 5))
        ok_ext_all = ok_ext_all and ok_ext
        L.append(f"\nStayed up and every gain entry within 5 % of the oracle: **{'yes' if ok_ext else 'no'}**.\n")

    if hang is not None:
        L.append("## Section 6 / Table 4: downward identification (task='hanging', realistic sensors)\n")
        a: SelfTuningLQR = hang["agent"]
        L.append("Arm PD (10 A/rad, 1.5 A s/rad) plus the excitation; regressor (21); all six free "
                 "(the first window of the episode: σ1, σ6 are held at its estimate afterwards).\n")
        L.append(f"| | σ1 | σ2 | σ3 | σ4 | σ5 | σ6 |\n|---|---|---|---|---|---|---|")
        L.append(f"| paper Table 4 | {_fmt(np.array([0.15, 0.028, 0.18, 0.064, 0.01, 0.004]), 3)} |")
        L.append(f"| this code | {_fmt(a.sigma_hat, 4)} |")
        L.append(f"| error vs true [%] | {_fmt(hang['err_pct'], 1)} |")
        if hang["first_gain"] is not None:
            L.append(f"\nFirst gain {np.round(hang['first_gain'], 3).tolist()} against the true-σ design "
                     f"{np.round(hang['f_true'], 3).tolist()} (errors {', '.join(f'{x:.2f}' for x in hang['gain_err_pct'])} %); "
                     "the paper's first gain was [-0.98, -1.47, 30.3, 3.33].\n")
        else:
            L.append("\nNo first gain was designed (the gate did not converge).\n")
        for e in a.events:
            L.append(f"- t = {e['t']:.2f} s: {e['event']} ({e['reason']})")
        L.append("")
    if robust:
        L.append(f"## Robustness: the self-tuning agent on the extension scenarios, seeds 0-{args.seeds - 1}\n")
        L.append("| scenario | stayed up | largest gain error vs the true-σ LQR [%] |\n|---|---|---|")
        for name, runs in robust.items():
            up = sum(r[0] for r in runs)
            worst = max(r[1] for r in runs if r[0]) if up else math.nan
            L.append(f"| {name} | {up}/{len(runs)} | {worst:.2f} |")
        L.append("")
    L.append("## Figures\n")
    for f in figs:
        L.append(f"![{f}]({f})")
    path = out / "report.md"
    path.write_text("\n".join(L) + "\n", encoding="utf-8")
    print(f"wrote {path} and {len(figs)} figures in {time.perf_counter() - t_start:.1f} s")
    return path


if __name__ == "__main__":
    main()
