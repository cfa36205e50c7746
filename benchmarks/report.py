"""Benchmark results: aggregation per agent and scenario, markdown tables, CSV and JSON files.

Aggregates over the seeds of one (agent, scenario) cell:

- ``success_rate``: fraction of episodes that ran their whole horizon;
- ``time_upright``, ``ise_theta2``, ``rms_theta1``, ``rms_current``, ``sigma_error``,
  ``redesigns``: mean over episodes (ISE and RMS over the time each episode was alive);
- ``peak_current``: the largest over episodes [A];
- ``t_converge``: mean over the episodes whose σ̂ converged, with their number in
  ``converged``;
- ``predict_median_us``, ``predict_p99_us``: quantiles of every predict call of the cell
  (pooled latency histograms, ``benchmarks.metrics``);
- ``success_lo``, ``success_hi``: the Wilson 95 % interval of the success rate
  (``benchmarks.stats.wilson``); ``ise_theta2_lo``, ``ise_theta2_hi``: the bootstrap 95 %
  interval of the mean ISE (``benchmarks.stats.bootstrap_mean``).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import metrics, stats
from benchmarks.episode import METRIC_NAMES, EpisodeResult

SUMMARY_FIELDS: tuple[str, ...] = (
    "agent",
    "scenario",
    "episodes",
    "success_rate",
    "success_lo",
    "success_hi",
    "time_upright",
    "ise_theta2",
    "ise_theta2_lo",
    "ise_theta2_hi",
    "rms_theta1",
    "rms_current",
    "peak_current",
    "sigma_error",
    "t_converge",
    "converged",
    "redesigns",
    "predict_median_us",
    "predict_p99_us",
    "obs_mode",
    "control_dt",
)


def summarize(results: Sequence[EpisodeResult]) -> list[dict[str, Any]]:
    """One row per (agent, scenario), in the order the cells first appear in ``results``."""
    cells: dict[tuple[str, str], list[EpisodeResult]] = {}
    for r in results:
        if r.spec.family:
            continue  # severity families: benchmarks.robustness
        cells.setdefault((r.spec.agent.name, r.spec.scenario), []).append(r)
    rows = []
    for (agent, scenario), rs in cells.items():
        col = {k: [r.metrics.get(k, math.nan) for r in rs] for k in METRIC_NAMES}
        latency = np.sum([r.latency for r in rs], axis=0)
        t_conv = [v for v in col["t_converge"] if math.isfinite(v)]
        has_estimate = any(math.isfinite(v) for v in col["sigma_error"])
        wins = sum(1 for v in col["success"] if v == 1.0)
        s_lo, s_hi = stats.wilson(wins, len(rs))
        _, i_lo, i_hi = stats.bootstrap_mean(col["ise_theta2"])
        rows.append(
            {
                "agent": agent,
                "scenario": scenario,
                "episodes": len(rs),
                "success_rate": metrics.nanmean(col["success"]),
                "success_lo": s_lo,
                "success_hi": s_hi,
                "time_upright": metrics.nanmean(col["time_upright"]),
                "ise_theta2": metrics.nanmean(col["ise_theta2"]),
                "ise_theta2_lo": i_lo,
                "ise_theta2_hi": i_hi,
                "rms_theta1": metrics.nanmean(col["rms_theta1"]),
                "rms_current": metrics.nanmean(col["rms_current"]),
                "peak_current": max(col["peak_current"], default=math.nan),
                "sigma_error": metrics.nanmean(col["sigma_error"]),
                "t_converge": metrics.nanmean(t_conv),
                "converged": len(t_conv) if has_estimate else math.nan,
                "redesigns": metrics.nanmean(col["redesigns"]),
                "predict_median_us": metrics.histogram_quantile(latency, 0.5),
                "predict_p99_us": metrics.histogram_quantile(latency, 0.99),
                "obs_mode": rs[0].spec.agent.obs_mode,
                "control_dt": rs[0].spec.agent.control_dt,
            }
        )
    return rows


def _fmt(v: float, digits: int) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{digits}f}"


def _label(agent: str, bounds: frozenset[str]) -> str:
    return f"{agent} †" if agent in bounds else agent


def overview_table(rows: Sequence[dict[str, Any]], bounds: frozenset[str] = frozenset()) -> str:
    """Markdown: success rate (and mean time upright where below 100 %), agents × scenarios."""
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    by = {(r["agent"], r["scenario"]): r for r in rows}
    lines = [
        "| agent | " + " | ".join(scenarios) + " |",
        "|---|" + "---:|" * len(scenarios),
    ]
    for a in agents:
        cells = []
        for s in scenarios:
            r = by.get((a, s))
            if r is None:
                cells.append("–")
                continue
            rate = f"{100 * r['success_rate']:.0f} % [{_fmt(100 * r.get('success_lo', math.nan), 0)}–{_fmt(100 * r.get('success_hi', math.nan), 0)}]"
            if r["success_rate"] < 1.0:
                rate += f" ({r['time_upright']:.1f} s)"
            cells.append(rate)
        lines.append(f"| {_label(a, bounds)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


_DETAIL_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("success", "success_rate", -1),
    ("t up [s]", "time_upright", 1),
    ("ISE θ2 [10⁻³ rad²s]", "ise_theta2", -4),
    ("RMS θ1 [rad]", "rms_theta1", 3),
    ("RMS i [A]", "rms_current", 2),
    ("peak i [A]", "peak_current", 1),
    ("σ̂ err [%]", "sigma_error", -2),
    ("t conv [s]", "t_converge", 2),
    ("redesigns", "redesigns", 1),
    ("predict med/p99 [µs]", "predict", -3),
)


def _detail_cell(r: dict[str, Any], key: str, digits: int) -> str:
    if digits == -1:
        return f"{100 * r[key]:.0f} % [{_fmt(100 * r.get('success_lo', math.nan), 0)}–{_fmt(100 * r.get('success_hi', math.nan), 0)}]"
    if digits == -2:
        return _fmt(100 * r[key], 1)
    if digits == -4:
        lo, hi = r.get(f"{key}_lo", math.nan), r.get(f"{key}_hi", math.nan)
        return f"{_fmt(1e3 * r[key], 2)} [{_fmt(1e3 * lo, 2)}–{_fmt(1e3 * hi, 2)}]"
    if digits == -3:
        return f"{_fmt(r['predict_median_us'], 1)} / {_fmt(r['predict_p99_us'], 1)}"
    if key == "t_converge" and math.isfinite(r["converged"]) and r["converged"] < r["episodes"]:
        return f"{_fmt(r[key], digits)} ({int(r['converged'])}/{r['episodes']})"
    return _fmt(r[key], digits)


def scenario_table(
    rows: Sequence[dict[str, Any]], scenario: str, bounds: frozenset[str] = frozenset()
) -> str:
    """Markdown: every metric of every agent on ``scenario``."""
    lines = [
        "| agent | " + " | ".join(c[0] for c in _DETAIL_COLUMNS) + " |",
        "|---|" + "---:|" * len(_DETAIL_COLUMNS),
    ]
    for r in rows:
        if r["scenario"] != scenario:
            continue
        cells = [_detail_cell(r, key, digits) for _, key, digits in _DETAIL_COLUMNS]
        lines.append(f"| {_label(r['agent'], bounds)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown_report(
    rows: Sequence[dict[str, Any]],
    descriptions: dict[str, str],
    bounds: frozenset[str] = frozenset(),
    header: str = "",
    notes: Sequence[str] = (),
) -> str:
    """The whole terminal/markdown report: overview, then one table per scenario."""
    parts = []
    if header:
        parts.append(header)
    for n in notes:
        parts.append(f"> {n}")
    parts.append("### Success rate [Wilson 95 %] (mean time upright when not 100 %)\n\n" + overview_table(rows, bounds))
    for s in dict.fromkeys(r["scenario"] for r in rows):
        parts.append(f"### {s}: {descriptions.get(s, '')}\n\n" + scenario_table(rows, s, bounds))
    footer = [
        "Means over seeds (ISE with its bootstrap 95 % interval); success rates with their Wilson "
        "95 % interval; ISE and RMS over the time each episode stayed up; peak i is the "
        "largest over seeds; σ̂ err is max(|σ̂2−σ2|/σ2, |σ̂3−σ3|/σ3) at the episode end; "
        "t conv is the time from the end of the last extension move until that error stays "
        "below 5 % (converged episodes only); redesigns counts gain changes per episode; "
        "predict times are wall-clock per call in the benchmark workers (a loaded machine "
        "inflates them: benchmarks/perf.py measures them alone)."
    ]
    if any(r["agent"] in bounds for r in rows):
        footer.append("† knows the true σ (an upper bound, not a competitor).")
    parts.append("\n".join(footer))
    return "\n\n".join(parts) + "\n"


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (np.floating, np.integer)):
        return _jsonable(v.item())
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def episode_rows(results: Sequence[EpisodeResult]) -> list[dict[str, Any]]:
    """One flat row per episode: spec, metrics, predict quantiles, error."""
    rows = []
    for r in results:
        row: dict[str, Any] = {
            "agent": r.spec.agent.name,
            "family": r.spec.family,
            "level": r.spec.level,
            "scenario": r.spec.scenario,
            "seed": r.spec.seed,
            "task": r.spec.task,
            "told": r.told,
            "duration": r.spec.duration,
            "obs_mode": r.spec.agent.obs_mode,
            "control_dt": r.spec.agent.control_dt,
            "n_steps": r.n_steps,
            **r.metrics,
            "predict_median_us": metrics.histogram_quantile(r.latency, 0.5),
            "predict_p99_us": metrics.histogram_quantile(r.latency, 0.99),
            "error": r.error or "",
        }
        rows.append(row)
    return rows


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Rows as CSV (NaN written as an empty cell)."""
    if not rows:
        path.write_text("")
        return
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v)
                        for k, v in row.items()})


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """``payload`` as JSON, NaN written as null, dataclasses expanded."""
    def default(o: Any) -> Any:
        if hasattr(o, "__dataclass_fields__"):
            return asdict(o)
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(f"not JSON serializable: {type(o).__name__}")

    path.write_text(json.dumps(_jsonable(payload), indent=1, default=default, ensure_ascii=False) + "\n")
