"""Benchmark figures (matplotlib, Agg backend, PNG).

- ``timeseries_figure``: one representative episode of one scenario, every agent overlaid:
  θ2, θ1, motor current, extension (true and target) and, for agents that expose σ̂ (the
  self-tuning LQR), σ̂2 and σ̂3 against the truth with the agent's phases shaded; pushes
  (``Scenario.pushes``) are marked by dotted red lines.
- ``metrics_figure``: success rate, mean time upright, ISE of θ2 and RMS current across
  agents, grouped by scenario.
- ``survival_figure``: the severity families' survival-vs-severity curves with Wilson
  intervals (``benchmarks.robustness``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from benchmarks.episode import EpisodeResult  # noqa: E402
from benchmarks.scenarios import get_scenario  # noqa: E402


def _colors(agents: Sequence[str]) -> dict[str, Any]:
    cmap = plt.get_cmap("tab10")
    return {a: cmap(i % 10) for i, a in enumerate(agents)}


def timeseries_figure(
    results: Sequence[EpisodeResult], title: str, path: Path, bounds: frozenset[str] = frozenset()
) -> Path:
    """Write the time-series figure of ``results`` (one episode per agent, same scenario)."""
    recorded = [r for r in results if r.trajectory is not None]
    estimators = [r for r in recorded if "sigma_hat" in (r.trajectory or {})]
    n_rows = 5 if estimators else 4
    fig, axes = plt.subplots(n_rows, 1, figsize=(10, 2.1 * n_rows + 0.6), sharex=True)
    colors = _colors([r.spec.agent.name for r in recorded])
    ax_th2, ax_th1, ax_i, ax_d = axes[:4]
    for r in recorded:
        tr = r.trajectory or {}
        name = r.spec.agent.name
        label = f"{name} †" if name in bounds else name
        if r.terminated:
            label += f" (fell at {r.metrics['time_upright']:.1f} s)"
        c = colors[name]
        ax_th2.plot(tr["t"], tr["theta2"], color=c, lw=0.8, label=label)
        ax_th1.plot(tr["t"], tr["theta1"], color=c, lw=0.8)
        ax_i.plot(tr["t"], tr["current"], color=c, lw=0.5, alpha=0.8)
    # The extension is the same for every agent until it falls: draw the longest episode.
    longest = max(recorded, key=lambda r: r.n_steps, default=None)
    if longest is not None and longest.trajectory is not None:
        tr = longest.trajectory
        ax_d.plot(tr["t"], tr["extension"], color="k", lw=1.0, label="d (true)")
        ax_d.plot(tr["t"], tr["extension_target"], color="0.6", lw=1.0, ls="--", label="d* (target)")
        ax_d.legend(loc="upper left", fontsize=7)
    ax_th2.set_ylabel("θ2 [rad]")
    ax_th1.set_ylabel("θ1 [rad]")
    ax_i.set_ylabel("current [A]")
    ax_d.set_ylabel("extension [m]")
    ax_th2.legend(loc="upper right", fontsize=7, ncol=2)
    if estimators:
        ax_s = axes[4]
        phase_colors = plt.get_cmap("Pastel1")
        if longest is not None and longest.trajectory is not None:
            tr = longest.trajectory
            ax_s.plot(tr["t"], tr["sigma"][:, 1], color="k", lw=0.8, ls="--")
            ax_s.plot(tr["t"], tr["sigma"][:, 2], color="0.4", lw=0.8, ls="--")
        for r in estimators:
            tr = r.trajectory or {}
            c = colors[r.spec.agent.name]
            ax_s.plot(tr["t"], tr["sigma_hat"][:, 1], color=c, lw=1.0, label=f"σ̂2 {r.spec.agent.name}")
            ax_s.plot(tr["t"], tr["sigma_hat"][:, 2], color=c, lw=1.0, ls=":", label=f"σ̂3 {r.spec.agent.name}")
        first = estimators[0]
        tr = first.trajectory or {}
        if "phase" in tr and first.phases:
            t, ph = tr["t"], tr["phase"].astype(int)
            edges = np.flatnonzero(np.diff(ph)) + 1
            starts = np.concatenate(([0], edges))
            ends = np.concatenate((edges, [len(ph) - 1]))
            shown: set[int] = set()
            for s, e in zip(starts, ends):
                code = int(ph[s])
                ax_s.axvspan(t[s], t[e], color=phase_colors(code % 9), alpha=0.5, lw=0,
                             label=None if code in shown else f"phase: {first.phases[code]}")
                shown.add(code)
        ax_s.set_ylabel("σ2, σ3 [A s², A s²/m]")
        ax_s.legend(loc="lower right", fontsize=7, ncol=3)
        ax_s.set_ylim(bottom=0.0)
        ax_s.set_title("dashed: true σ2 (black), σ3 (grey)", fontsize=8, loc="right")
    axes[-1].set_xlabel("time [s]")
    horizon = recorded[0].spec.duration if recorded else 0.0
    pushes = [p for p in get_scenario(recorded[0].spec.scenario).pushes if p[0] < horizon] if recorded else []
    for ax in axes:
        ax.grid(True, alpha=0.3)
        for start, _, current in pushes:
            ax.axvline(start, color="r", lw=0.8, ls=":", alpha=0.8)
    if recorded:
        axes[-1].set_xlim(0.0, horizon)
    if pushes:
        ax_th2.text(pushes[0][0], ax_th2.get_ylim()[1], " push", color="r", fontsize=7, va="top")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


_CHART_METRICS: tuple[tuple[str, str, bool], ...] = (
    ("success_rate", "success rate", False),
    ("time_upright", "mean time upright [s]", False),
    ("ise_theta2", "ISE θ2 [rad² s]", True),
    ("rms_current", "RMS current [A]", False),
)


def metrics_figure(
    rows: Sequence[dict[str, Any]], path: Path, bounds: frozenset[str] = frozenset()
) -> Path:
    """Write a bar chart of the key metrics, agents side by side within each scenario."""
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    by = {(r["agent"], r["scenario"]): r for r in rows}
    colors = _colors(agents)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7))
    x = np.arange(len(scenarios))
    width = 0.8 / max(1, len(agents))
    for ax, (key, label, log) in zip(axes.flat, _CHART_METRICS):
        for j, a in enumerate(agents):
            vals = [by[(a, s)][key] if (a, s) in by else np.nan for s in scenarios]
            ax.bar(x + (j - (len(agents) - 1) / 2) * width, vals, width,
                   color=colors[a], label=f"{a} †" if a in bounds else a,
                   hatch="//" if a in bounds else None)
        ax.set_xticks(x, scenarios, rotation=20, fontsize=8)
        ax.set_ylabel(label)
        if log:
            ax.set_yscale("log")
        ax.grid(True, axis="y", alpha=0.3)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(agents), fontsize=8,
               bbox_to_anchor=(0.5, 0.955), frameon=False)
    fig.suptitle("benchmark metrics by scenario († knows the true σ: an upper bound)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def survival_figure(
    table: dict[tuple[str, str], Any], families: Sequence[Any], agents: Sequence[str], path: Path,
    bounds: frozenset[str] = frozenset(), dpi: int = 110,
) -> Path:
    """Write the survival-vs-severity curves: one panel per family, success rate per level with
    its Wilson 95 % interval, one line per agent (``benchmarks.robustness.cells`` gives
    ``table``; an n/a agent has no line in that panel)."""
    from benchmarks import stats

    colors = _colors(agents)
    n = len(families)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.2), squeeze=False)
    for ax, f in zip(axes[0], families):
        idx = np.arange(len(f.levels))
        for j, a in enumerate(agents):
            c = table.get((a, f.name))
            if c is None or not c.applicable:
                continue
            ks = [c.levels.get(lv, (0, 0)) for lv in f.levels]
            rate = np.array([k / m if m else np.nan for k, m in ks])
            ci = np.array([stats.wilson(k, m) if m else (np.nan, np.nan) for k, m in ks])
            off = (j - (len(agents) - 1) / 2) * 0.05
            ax.errorbar(idx + off, 100 * rate, yerr=[100 * (rate - ci[:, 0]), 100 * (ci[:, 1] - rate)],
                        color=colors[a], marker="o", ms=3, capsize=2, lw=1.2,
                        ls="--" if a in bounds else "-", label=f"{a} †" if a in bounds else a)
        ax.axhline(90, color="0.6", lw=0.8, ls=":")
        ax.set_xticks(idx, [f"{v:g}" for v in f.levels])
        ax.set_xlabel(f"{f.name} [{f.unit}]", fontsize=9)
        ax.set_ylim(-5, 105)
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("success [%] (Wilson 95 %)")
    handles, labels = [], []
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.88))
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
