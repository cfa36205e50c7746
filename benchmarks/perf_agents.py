"""Per-step cost of the LQR agents and of a redesign (``python benchmarks/perf_agents.py``).

Observations are recorded first from a closed-loop run of the env (realistic sensors, with an
estimation window open so that the RLS and the gate run), then replayed into a fresh agent
while each ``predict`` call is timed with ``time.perf_counter_ns``; the env's own cost is not
included. The redesign is the compiled eigenvector-method LQR with its verification
(``agents.lqr._lqr_kernel``), timed in the same process as ``scipy.linalg.solve_continuous_are``
(the Riccati solution only, no gain and no checks) on the same matrices.

``run(repeats, quick)`` returns rows ``{"name", "value" (median µs), "unit", "median_us",
"p99_us", "n", ...}`` (the redesign row also ``baseline``, ``baseline_value`` [µs] and
``ratio`` = scipy / ours; the Kalman-observer rows of the agents also ``ratio_to_filter``, their
median over that of the same agent with ``estimator="filter"``, timed in the same process);
``benchmarks/perf.py`` imports it.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.linalg

import rip_env  # noqa: F401  (registers the env)
from agents.fixed_lqr import Q_PAPER, R_PAPER, FixedLQR
from agents.lqr import _lqr_kernel
from agents.observer import N_OD, ObserverConfig, _kalman_kernel
from agents.oracle import OracleLQR
from agents.self_tuning import SelfTuningLQR
from agents.swingup_agent import SwingUpFixedLQR
from rip_env.linear import linear_matrices
from rip_env.params import TABLE1_SIGMA

def _record(n: int, make: Any = None, task: str = "balance") -> np.ndarray:
    """Observations of ``n`` steps of the agent ``make()`` (default: the self-tuning agent with
    its window open) on ``task`` from seed 0, for timing predict on real inputs."""
    env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors", task=task, max_episode_steps=10**7)
    agent = make() if make is not None else SelfTuningLQR(obs_mode="sensors", start_estimation=True,
                                                          auto_redesign=False)
    obs, _ = env.reset(seed=0)
    out = np.empty((n, 4), dtype=np.float32)
    for k in range(n):
        out[k] = obs
        a, _ = agent.predict(obs)
        obs, _, term, _, _ = env.step(a)
        if term:
            obs, _ = env.reset()
            agent.reset()
    env.close()
    return out


def _time_predict(make: Any, obs: np.ndarray, repeats: int) -> np.ndarray:
    samples = []
    for _ in range(repeats):
        agent = make()
        agent.predict(obs[0])  # warm: the first call may compile or fill caches
        agent.reset()
        t = np.empty(obs.shape[0], dtype=np.int64)
        clock = time.perf_counter_ns
        for k in range(obs.shape[0]):
            o = obs[k]
            t0 = clock()
            agent.predict(o)
            t[k] = clock() - t0
        samples.append(t)
    return np.concatenate(samples) / 1e3


def _row(name: str, us: np.ndarray, unit: str = "µs/step (median)", **extra: Any) -> dict[str, Any]:
    med = float(np.median(us))
    return {"name": name, "value": med, "unit": unit, "median_us": med,
            "p99_us": float(np.percentile(us, 99)), "n": int(us.size), **extra}


def run(repeats: int = 5, quick: bool = False) -> list[dict[str, Any]]:
    """Timing rows (see module docstring); ``quick`` shortens every measurement."""
    n = 2000 if quick else 10000
    obs = _record(n)
    rows = [
        _row("SelfTuningLQR.predict", _time_predict(
            lambda: SelfTuningLQR(obs_mode="sensors", start_estimation=True, auto_redesign=False), obs, repeats),
            target="median ≤ 10 µs, p99 ≤ 50 µs", note="filters + RLS + gate + feedback, estimation window open"),
        _row("SelfTuningLQR.predict (balance)", _time_predict(
            lambda: SelfTuningLQR(obs_mode="sensors"), obs, repeats),
            target="median ≤ 10 µs", note="no estimation window, Kalman observer (default)"),
        _row("SelfTuningLQR.predict (balance, estimator='filter')", _time_predict(
            lambda: SelfTuningLQR(obs_mode="sensors", estimator="filter"), obs, repeats),
            note="G1 velocity filters: the estimator before the observer"),
        _row("FixedLQR.predict", _time_predict(lambda: FixedLQR(obs_mode="sensors"), obs, repeats),
             target="median ≤ 10 µs", note="Kalman observer (default)"),
        _row("FixedLQR.predict (estimator='filter')", _time_predict(
            lambda: FixedLQR(obs_mode="sensors", estimator="filter"), obs, repeats)),
        _row("OracleLQR.predict", _time_predict(lambda: OracleLQR(obs_mode="sensors"), obs, repeats),
             target="median ≤ 10 µs", note="Kalman observer, redesigned with the gain"),
        _row("OracleLQR.predict (estimator='filter')", _time_predict(
            lambda: OracleLQR(obs_mode="sensors", estimator="filter"), obs, repeats)),
        _row("SwingUpFixedLQR.predict (swing-up)", _time_predict(
            lambda: SwingUpFixedLQR(obs_mode="sensors"),
            _record(min(n, 3000), lambda: SwingUpFixedLQR(obs_mode="sensors"), "swingup"), repeats),
            target="median ≤ 10 µs", note="energy pumping + catch test, from hanging"),
    ]
    by_name = {r["name"]: r for r in rows}
    for name in ("SelfTuningLQR.predict (balance)", "FixedLQR.predict", "OracleLQR.predict"):
        base = name.replace(")", ", estimator='filter')") if name.endswith(")") else name + " (estimator='filter')"
        by_name[name]["ratio_to_filter"] = by_name[name]["median_us"] / by_name[base]["median_us"]
    a, b = linear_matrices(TABLE1_SIGMA, 0.435, 9.81)
    f = np.zeros((1, 4))
    x = np.zeros((4, 4))
    poles = np.zeros(4, dtype=np.complex128)
    _lqr_kernel(a, b, Q_PAPER, R_PAPER, f, x, poles)
    m = 200 if quick else 1000
    ours, ref = [], []
    clock = time.perf_counter_ns
    for _ in range(repeats):
        for _ in range(m):
            t0 = clock()
            _lqr_kernel(a, b, Q_PAPER, R_PAPER, f, x, poles)
            ours.append(clock() - t0)
        for _ in range(max(m // 5, 20)):
            t0 = clock()
            scipy.linalg.solve_continuous_are(a, b, Q_PAPER, R_PAPER)
            ref.append(clock() - t0)
    ours_us = np.asarray(ours) / 1e3
    ref_us = np.asarray(ref) / 1e3
    rows.append(_row("redesign (Hamiltonian eigenvectors + gain + checks)", ours_us, unit="µs (median)",
                     baseline="scipy.linalg.solve_continuous_are",
                     baseline_value=float(np.median(ref_us)),
                     ratio=float(np.median(ref_us) / np.median(ours_us)), target="≤ 50 µs"))
    v1, v2 = ObserverConfig().measurement_variances()
    od, p_obs, opoles = np.zeros(N_OD), np.zeros((4, 4)), np.zeros(4, dtype=np.complex128)
    obs_us = []
    for _ in range(repeats):
        for _ in range(m):
            t0 = clock()
            _kalman_kernel(a, b, 1e-3, 0.3, 0.5, v1, v2, od, p_obs, opoles)
            obs_us.append(clock() - t0)
    rows.append(_row("observer redesign (ZOH + symplectic eigenvectors + gain + checks)", np.asarray(obs_us) / 1e3,
                     unit="µs (median)", note="agents.observer._kalman_kernel, with each gain redesign"))
    agent = SelfTuningLQR(obs_mode="sensors")
    sig = np.asarray(TABLE1_SIGMA) * np.array([1.0, 2.0, 1.4, 1.0, 1.0, 1.0])
    agent.try_redesign(sig)
    full = []
    for _ in range(repeats):
        for _ in range(m):
            t0 = clock()
            agent.try_redesign(sig)
            full.append(clock() - t0)
    rows.append(_row("SelfTuningLQR.try_redesign (plausibility + A(σ̂) + LQR + observer)", np.asarray(full) / 1e3,
                     unit="µs (median)", note="the extra cost of the one predict call that redesigns"))
    rows.append(_rescale_row(repeats, 10 if quick else 40))
    return rows


def _rescale_row(repeats: int, m: int) -> dict[str, Any]:
    """``SelfTuningLQR._rescale_filters`` (the upright bank restarted for a 1024-count encoder,
    closed-form coefficients, inside the control loop) against building the same bank with
    scipy's bilinear transform (``packed_bank`` without ``closed_form``), alternately."""
    from agents.filters import packed_bank
    from agents.self_tuning import REG_KINDS, S_Q1, S_Q2, S_Z1, S_Z2, regressor_taus

    agent = SelfTuningLQR(obs_mode="sensors")
    taus = regressor_taus(0.03 * 1.74, 0.06 * 1.74, 1e-3)
    clock = time.perf_counter_ns
    ours, ref = [], []
    for _ in range(repeats):
        for _ in range(m):
            agent.reset()
            agent.sc[S_Q1] = agent.sc[S_Q2] = 2 * np.pi / 1024
            agent.sc[S_Z1] = agent.sc[S_Z2] = 100.0
            t0 = clock()
            agent._rescale_filters()
            ours.append(clock() - t0)
            t0 = clock()
            packed_bank(REG_KINDS, taus, 1e-3)
            ref.append(clock() - t0)
    ours_us, ref_us = np.asarray(ours) / 1e3, np.asarray(ref) / 1e3
    return _row("SelfTuningLQR._rescale_filters (1024-count encoder: bank restarted, closed form)", ours_us,
                unit="µs (median)", baseline="the same bank by scipy.signal.bilinear",
                baseline_value=float(np.median(ref_us)), ratio=float(np.median(ref_us) / np.median(ours_us)),
                note="once per episode with coarse encoders, inside the control loop")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    for r in run(args.repeats, args.quick):
        extra = f"  (scipy {r['baseline_value']:.1f} µs, ×{r['ratio']:.1f} slower)" if "ratio" in r else ""
        if "ratio_to_filter" in r:
            extra += f"  (×{r['ratio_to_filter']:.2f} the estimator='filter' row, same process)"
        print(f"{r['name']:55s} median {r['median_us']:7.2f} µs  p99 {r['p99_us']:7.2f} µs  n={r['n']}{extra}")


if __name__ == "__main__":
    main()
