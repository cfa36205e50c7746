"""Encoder quantization as errors in variables: ``python benchmarks/eiv_replay.py [--tau 0.01]``.

Diagnosis of Table 3's realistic all-free bias (``benchmarks/paper.py``: σ̂2, σ̂3 ≈ −47 % at
τf = 0.01 with one τf for both rows). Runs that case (10 s, realistic sensors, the self-tuning
agent as in ``paper.table3``), records the measured angles, the command and the simulator's
state at each observation's instant, and refits the run offline by least squares from an
independent ``scipy.signal.lfilter`` regressor: its linear columns (G1θ, G2θ, both rows) from the
measured or the true angles, its product remainders and the Coulomb sign from the true state
(so that only the linear columns carry noise). Then it removes the noise's share of the normal
matrix, N·Σ_v, three ways: the white quantization model (q²/12 through the filters,
``agents.bias_compensation``), the noise's empirical Gram matrix VᵀV (oracle: V = measured −
true columns), and VᵀV with the cross terms (which gives back the true-angle fit). The truth
is read here for the diagnosis only; no agent reads it.

``--two-stage``: the agent's own all-free two-stage fit on its last statistics of those runs
(realistic and noise-free), plain and compensated.

``--windows I ...``: the upright-start mismatch episodes of tuning plants I (``benchmarks/
mismatch.py``, variant ``bcls``); at every all-free two-stage fit the agent evaluates, the fit
with and without the bias compensation, as errors [%] of σ̂1 and σ̂3 (distinct fits only).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.signal
from numpy.typing import NDArray

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.bias_compensation import noise_gains  # noqa: E402
from agents.filters import discrete_filter  # noqa: E402
from agents.self_tuning import ST_N, SelfTuningLQR, two_stage_fit  # noqa: E402
from benchmarks.episode import ENV_ID  # noqa: E402
from benchmarks.families import TUNING_SEED, family  # noqa: E402
from benchmarks.paper import FULL_EXCITATION, T1, _env  # noqa: E402
from benchmarks.scenarios import get_scenario  # noqa: E402

DT, L1, G = 1e-3, 0.435, 9.81
SKIP = 500
"""Samples left out at the start (the filters' transient)."""


def record(tau: float, steps: int = 10000, sensors: str = "realistic") -> dict[str, Any]:
    """Measured θ1, θ2 [rad], command u [A], true state x (steps, 4) at each observation, true σ,
    and the agent (``bias_compensation=True``, which changes nothing of the RLS run)."""
    agent = SelfTuningLQR(obs_mode="sensors", tau_f=tau, pendulum_tau_f=None, fixed=(), hold="model",
                          prior=0.5 * T1, start_estimation=True, auto_redesign=False, excitation=FULL_EXCITATION,
                          bias_compensation=True)
    env = _env(sensors)
    obs, info = env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0]})
    agent.reset()
    m = np.zeros((steps, 2))
    u = np.zeros(steps)
    x = np.zeros((steps, 4))
    state = np.zeros(4)
    for k in range(steps):
        m[k], x[k] = (obs[0], obs[1]), state
        a, _ = agent.predict(obs)
        u[k] = float(a[0])
        obs, _, _, _, info = env.step(a)
        state = np.asarray(info["state"], dtype=np.float64)[:4]
    return {"m": m, "u": u, "x": x, "sigma": np.asarray(info["sigma"], dtype=np.float64),
            "rls": np.asarray(agent.sigma_hat, dtype=np.float64), "agent": agent}


def two_stage(rec: dict[str, Any]) -> dict[str, NDArray[np.float64]]:
    """σ̂ errors [%] of the agent's all-free two-stage fit on its last statistics (the recent 2 s),
    plain and bias-compensated."""
    agent, true = rec["agent"], rec["sigma"]
    total = agent.stats.sum(axis=0)
    free = np.arange(6, dtype=np.int64)
    noise = agent._regressor_noise(total)
    out = {}
    for name, nz in (("two-stage, last 2 s", None), ("two-stage, last 2 s, compensated", noise)):
        fit = two_stage_fit(total, agent.sigma_hat, free, agent.l1, agent.g, nz)
        out[name] = np.full(6, np.nan) if fit is None else 100 * (fit - true) / true
    return out


def replay(rec: dict[str, Any], tau: float) -> dict[str, NDArray[np.float64]]:
    """σ̂ errors [%] of the offline fits (module docstring) and the G2[e] variance ratios."""
    filt = [discrete_filter(k, tau, DT) for k in range(3)]

    def f(k: int, s: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(scipy.signal.lfilter(filt[k][0], filt[k][1], s))

    t1, w1, t2, w2 = rec["x"].T
    b1, b2 = np.gradient(w1, DT), np.gradient(w2, DT)
    u = rec["u"]
    y = f(0, np.concatenate(([u[0]], 0.5 * (u[1:] + u[:-1]))))
    s, c = np.sin(t2), np.cos(t2)
    p12, p13 = f(0, s * s * b1 + 2 * s * c * w1 * w2), f(0, s * w2 * w2 + (1 - c) * b2)
    p22, p23, ps, sg = f(0, s * c * w1 * w1), f(0, (1 - c) * b1), f(0, s), f(0, np.sign(w1))

    def rows(th1: NDArray[np.float64], th2: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        a1, a2, v1, v2 = f(2, th1), f(2, th2), f(1, th1), f(1, th2)
        arm, pend = np.zeros((th1.size, 6)), np.zeros((th1.size, 6))
        arm[:, 0], arm[:, 1], arm[:, 2], arm[:, 3], arm[:, 5] = a1, p12, L1 * (p13 - a2) / 2, v1, sg
        pend[:, 1], pend[:, 2], pend[:, 4] = a2 - p22, -L1 * (a1 - p23) / 2 - G * ps, v2
        return arm[SKIP:], pend[SKIP:]

    yy = y[SKIP:]
    at, pt = rows(t1, t2)
    am, pm = rows(rec["m"][:, 0], rec["m"][:, 1])
    mt, mm = at.T @ at + pt.T @ pt, am.T @ am + pm.T @ pm
    bt, bm = at.T @ yy, am.T @ yy
    n = yy.size
    q = 2 * math.pi / 4096
    s11, s22, s12 = noise_gains(tau, DT)
    sv = np.zeros((6, 6))
    # arm row noise [G2e1, 0, −l1/2·G2e2, G1e1, 0, 0]; pendulum row [0, G2e2, −l1/2·G2e1, 0, G1e2, 0]
    sv[0, 0] = sv[1, 1] = s22
    sv[2, 2] = 2 * L1 * L1 / 4 * s22
    sv[3, 3] = sv[4, 4] = s11
    sv[0, 3] = sv[3, 0] = sv[1, 4] = sv[4, 1] = s12
    sv *= q * q / 12
    va, vp = am - at, pm - pt
    vv = va.T @ va + vp.T @ vp
    cross = va.T @ at + at.T @ va + vp.T @ pt + pt.T @ vp
    true = rec["sigma"]

    def err(m: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        return 100 * (np.linalg.solve(m, b) - true) / true

    e1, e2 = rec["m"][:, 0] - t1, rec["m"][:, 1] - t2
    white = q * q / 12
    return {
        "agent RLS": 100 * (rec["rls"] - true) / true,
        "true angles": err(mt, bt),
        "measured angles": err(mm, bm),
        "BCLS, white q²/12": err(mm - n * sv, bm),
        "BCLS, empirical VᵀV (oracle)": err(mm - vv, bm),
        "BCLS, VᵀV + cross terms (oracle)": err(mm - vv - cross, bm - va.T @ yy),
        "var G2[e] / white model (arm, pendulum)": np.array(
            [np.var(f(2, e1)[SKIP:]) / (white * s22), np.var(f(2, e2)[SKIP:]) / (white * s22)]),
    }


Fit = tuple[float, NDArray[np.float64], NDArray[np.float64]]
"""(n samples, plain σ̂ (6,), compensated σ̂ (6,)) of one logged all-free two-stage fit."""


class _Logged(SelfTuningLQR):
    """The agent of variant ``bcls``, logging every all-free two-stage fit with and without the
    compensation (``fits``: (n samples, plain σ̂ (6,), compensated σ̂ (6,)))."""

    def _candidate(self, order: list[int], emergency: bool) -> NDArray[np.float64]:
        if len(order) >= 2 and not (emergency or self._hanging):
            total = self.stats[order].sum(axis=0)
            free = np.arange(6, dtype=np.int64)
            s = self.rls.theta
            plain = two_stage_fit(total, s, free, self.l1, self.g)
            comp = two_stage_fit(total, s, free, self.l1, self.g, self._regressor_noise(total))
            if plain is not None and comp is not None:
                self.fits.append((float(total[ST_N]), plain, comp))
        return super()._candidate(order, emergency)


def windows(index: int, duration: float = 30.0, at: float = 3.0) -> tuple[NDArray[np.float64], list[Fit]]:
    """True σ at the end and the logged fits of tuning plant ``index`` (``benchmarks/mismatch.py``'s episode)."""
    m = family(TUNING_SEED, index + 1)[index]
    n = int(round(duration / DT))
    env = gym.make(ENV_ID, obs_mode="sensors", control_dt=DT, max_episode_steps=n,
                   episode_seconds=None, task="balance")
    options = get_scenario("nominal").reset_options()
    options.update({"params": m.params, "extension": m.extension(at)})
    obs, info = env.reset(seed=m.seed, options=options)
    agent = _Logged(obs_mode="sensors", control_dt=DT, bias_compensation=True)
    agent.fits = []
    agent.reset()
    for _ in range(n):
        obs, _, term, trunc, info = env.step(agent.predict(obs)[0])
        if term or trunc:
            break
    return np.asarray(info["sigma"], dtype=np.float64), agent.fits


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tau", type=float, nargs="+", default=[0.01, 0.02, 0.03], help="τf [s]")
    ap.add_argument("--windows", type=int, nargs="+", default=None, help="tuning plants (indices)")
    ap.add_argument("--two-stage", action="store_true",
                    help="the agent's two-stage fit on Table 3's runs (realistic and ideal), plain and compensated")
    args = ap.parse_args(argv)
    if args.windows is not None:
        for i in args.windows:
            true, fits = windows(i)
            print(f"\ntuning plant {i}: all-free two-stage fits, error [%] of σ̂1, σ̂3 (distinct fits)")
            seen: set[float] = set()
            for n, plain, comp in fits:
                key = round(float(plain[0]), 9)
                if key in seen:
                    continue
                seen.add(key)
                e = [100 * (v[j] / true[j] - 1) for v in (plain, comp) for j in (0, 2)]
                print(f"  n {n:5.0f}  plain σ1 {e[0]:+6.2f} σ3 {e[1]:+7.2f}   "
                      f"compensated σ1 {e[2]:+6.2f} σ3 {e[3]:+7.2f}")
        return
    for tau in args.tau:
        if args.two_stage:
            for sensors in ("realistic", "ideal"):
                rec = record(tau, sensors=sensors)
                print(f"\nτf = {tau} s, {sensors}: σ̂ error [%] (σ1 .. σ6); q found {rec['agent'].encoder_steps}")
                for name, v in two_stage(rec).items():
                    print(f"  {name:42s} " + " ".join(f"{x:+7.2f}" for x in v))
            continue
        print(f"\nτf = {tau} s: σ̂ error [%] (σ1 .. σ6)")
        for name, v in replay(record(tau), tau).items():
            print(f"  {name:42s} " + " ".join(f"{x:+7.2f}" for x in v))


if __name__ == "__main__":
    main()
