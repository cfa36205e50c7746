"""Survival curves, the robustness score and the paired comparison of the severity families.

From the episodes of the ``benchmarks.severity`` families (every agent on the same
(family, level, seed) episodes):

- **survival curve** of an agent in a family: its success rate at each level, with the Wilson
  95 % interval (``benchmarks.stats.wilson``);
- **largest level survived**: the largest level whose rate, and the rate of every milder level,
  is ≥ 90 % (``benchmarks.severity.survived_level``); "< L₀" when the mildest level is below;
- **family score**: the normalized area under the survival curve over the level index, i.e.
  the mean of the rates over the family's levels, which (every level has the same seeds) is the
  pooled success rate of the family's episodes, so it has a Wilson interval too;
- **robustness score** of an agent: 100 × the mean of its family scores over the families it
  can run (``n/a`` families, e.g. ``swingup`` for an agent that cannot swing up, and families
  the env cannot run are left out, and the score says over how many families it is);
- **separation**: in each family, the pairs of agents whose pooled 95 % intervals do not
  overlap; a family where no pair separates is named, with the reason;
- **McNemar**: self-tuning against fixed-lqr on the paired episodes of each family (exact
  binomial test on the discordant pairs, ``benchmarks.stats.mcnemar_exact``);
- **excitation cost** of an agent with estimation windows (``benchmarks.episode
  .ESTIMATION_PHASES``): mean θ2² inside the windows and outside, per episode, averaged over
  the balance families' episodes that had a window (bootstrap 95 % intervals).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from benchmarks import stats
from benchmarks.severity import SURVIVAL_TARGET, SeverityFamily, survived_level

PAIR = ("self-tuning", "fixed-lqr")
"""The pair compared by McNemar in every family."""


@dataclass
class Outcome:
    """One family episode, as the aggregation needs it (from a result or a results file)."""

    agent: str
    family: str
    level: float
    seed: int
    success: bool
    metrics: dict[str, float] = field(default_factory=dict)


@dataclass
class FamilyCell:
    """One agent in one family."""

    agent: str
    family: str
    applicable: bool
    levels: dict[float, tuple[int, int]]
    """level → (successes, episodes)."""
    k: int
    n: int
    interval: tuple[float, float]
    survived: float | None

    @property
    def score(self) -> float:
        """Mean success rate over the levels (NaN when n/a)."""
        rates = [k / n for k, n in self.levels.values() if n]
        return sum(rates) / len(rates) if rates and self.applicable else math.nan


def cells(outcomes: Sequence[Outcome], families: Sequence[SeverityFamily], agents: Sequence[str],
          not_applicable: set[tuple[str, str]]) -> dict[tuple[str, str], FamilyCell]:
    """(agent, family) → ``FamilyCell`` for every agent and family."""
    by: dict[tuple[str, str, float], list[bool]] = {}
    for o in outcomes:
        by.setdefault((o.agent, o.family, o.level), []).append(o.success)
    out = {}
    for f in families:
        for a in agents:
            levels = {}
            for lv in f.levels:
                s = by.get((a, f.name, lv), [])
                if s:
                    levels[lv] = (sum(s), len(s))
            k = sum(v[0] for v in levels.values())
            n = sum(v[1] for v in levels.values())
            applicable = (a, f.name) not in not_applicable and n > 0
            rates = {lv: kk / nn for lv, (kk, nn) in levels.items() if nn}
            out[(a, f.name)] = FamilyCell(a, f.name, applicable, levels, k, n,
                                          stats.wilson(k, n) if n else (math.nan, math.nan),
                                          survived_level(tuple(rates), rates) if applicable else None)
    return out


def robustness_scores(table: Mapping[tuple[str, str], FamilyCell], agents: Sequence[str],
                      families: Sequence[str]) -> dict[str, tuple[float, int]]:
    """agent → (robustness score [0, 100], number of families it was scored on)."""
    out = {}
    for a in agents:
        s = [table[(a, f)].score for f in families if table[(a, f)].applicable]
        out[a] = (100.0 * sum(s) / len(s) if s else math.nan, len(s))
    return out


def separation(table: Mapping[tuple[str, str], FamilyCell], agents: Sequence[str], family: str) -> tuple[list[tuple[str, str]], str]:
    """(pairs of agents with non-overlapping pooled 95 % intervals, reason when there is none)."""
    run = [a for a in agents if table[(a, family)].applicable]
    if len(run) < 2:
        return [], f"only {len(run)} agent(s) can run it"
    pairs = []
    for i, a in enumerate(run):
        for b in run[i + 1:]:
            if not stats.overlap(table[(a, family)].interval, table[(b, family)].interval):
                pairs.append((a, b))
    if pairs:
        return pairs, ""
    rates = {round(table[(a, family)].k / table[(a, family)].n, 3) for a in run}
    n = max(table[(a, family)].n for a in run)
    if len(rates) == 1:
        return [], f"every agent scores {100 * rates.pop():.0f} % at every level: the levels do not reach a difference"
    return [], f"the rates differ, but with {n} episodes per agent every 95 % interval overlaps another"


def mcnemar(outcomes: Sequence[Outcome], family: str, pair: tuple[str, str] = PAIR) -> tuple[int, int, float] | None:
    """(b, c, p) for ``pair`` on the family's paired episodes: b = first up and second down."""
    first = {(o.level, o.seed): o.success for o in outcomes if o.family == family and o.agent == pair[0]}
    second = {(o.level, o.seed): o.success for o in outcomes if o.family == family and o.agent == pair[1]}
    keys = sorted(set(first) & set(second))
    if not keys:
        return None
    b, c = stats.paired_counts([first[k] for k in keys], [second[k] for k in keys])
    return b, c, stats.mcnemar_exact(b, c)


def excitation_cost(outcomes: Sequence[Outcome], agent: str) -> dict[str, tuple[float, float, float]] | None:
    """Mean θ2² [rad²] inside and outside the estimation windows (bootstrap mean and interval
    over the episodes with a window), and the share of the episode time spent in windows."""
    inside, outside, share = [], [], []
    for o in outcomes:
        if o.agent != agent:
            continue
        w = o.metrics.get("window_time", math.nan)
        if w is None or not math.isfinite(w) or w <= 0:
            continue
        alive = o.metrics.get("time_upright", math.nan)
        inside.append(o.metrics["ise_window"] / w)
        if alive - w > 0:
            outside.append(o.metrics["ise_outside"] / (alive - w))
        share.append(w / alive if alive > 0 else math.nan)
    if not inside:
        return None
    return {"inside": stats.bootstrap_mean(inside), "outside": stats.bootstrap_mean(outside),
            "share": stats.bootstrap_mean(share)}


def _pct(v: float) -> str:
    return "–" if not math.isfinite(v) else f"{100 * v:.0f}"


def _level(f: SeverityFamily, lv: float | None) -> str:
    if lv is None:
        return f"< {f.levels[0]:g}"
    return f"{lv:g}"


def markdown(outcomes: Sequence[Outcome], families: Sequence[SeverityFamily], agents: Sequence[str],
             not_applicable: set[tuple[str, str]], told: Mapping[str, str], skipped: Mapping[str, str]) -> str:
    """The robustness section of ``table.md``: scores at the top, then one table per family."""
    fams = [f for f in families if f.name not in skipped]
    table = cells(outcomes, fams, agents, not_applicable)
    scores = robustness_scores(table, agents, [f.name for f in fams])
    order = sorted(agents, key=lambda a: -scores[a][0] if math.isfinite(scores[a][0]) else 1.0)
    head = ["agent", "told", "robustness score"] + [f"{f.name} [{f.unit}]" for f in fams] + ["excitation cost θ2² in / out of windows [10⁻⁶ rad²]"]
    lines = ["| " + " | ".join(head) + " |", "|---|---|---:|" + "---:|" * len(fams) + "---|"]
    for a in order:
        sc, nf = scores[a]
        row = [a, told.get(a, "nominal"),
               "–" if not math.isfinite(sc) else f"**{sc:.0f}** ({nf} {'family' if nf == 1 else 'families'})"]
        for f in fams:
            c = table[(a, f.name)]
            if not c.applicable:
                row.append("n/a")
                continue
            row.append(f"{_pct(c.k / c.n)} % [{_pct(c.interval[0])}–{_pct(c.interval[1])}], ≥ 90 % to {_level(f, c.survived)}")
        ex = excitation_cost([o for o in outcomes if o.family in {f.name for f in fams if f.task == "balance"}], a)
        if ex is None:
            row.append("–")
        else:
            i, o, s = ex["inside"], ex["outside"], ex["share"]
            row.append(f"{1e6 * i[0]:.0f} [{1e6 * i[1]:.0f}–{1e6 * i[2]:.0f}] / {1e6 * o[0]:.0f} "
                       f"[{1e6 * o[1]:.0f}–{1e6 * o[2]:.0f}] ({100 * s[0]:.0f} % of the time in windows)")
        lines.append("| " + " | ".join(row) + " |")
    parts = [
        "### Robustness (severity families)\n\n"
        "Robustness score = 100 × mean over the families an agent can run of its mean success rate "
        "over the family's levels (the normalized area under its survival curve). Each family cell: "
        "success over all its episodes [Wilson 95 % interval], and the largest level survived in "
        f"≥ {100 * SURVIVAL_TARGET:.0f} % of seeds (with every milder level). n/a: the agent cannot run "
        "the family's task (not a failure, not scored). Told: what the agent was designed from.\n\n"
        + "\n".join(lines)
    ]
    for name, note in skipped.items():
        parts.append(f"> {note}")
    sep_lines = []
    for f in fams:
        pairs, why = separation(table, agents, f.name)
        if pairs:
            shown = ", ".join(f"{a} vs {b}" for a, b in pairs[:4]) + (f" and {len(pairs) - 4} more" if len(pairs) > 4 else "")
            sep_lines.append(f"- {f.name}: separated ({shown})")
        else:
            sep_lines.append(f"- {f.name}: **cannot separate any two agents**: {why}")
    parts.append("Separation (pooled 95 % intervals that do not overlap):\n\n" + "\n".join(sep_lines))
    mc_lines = []
    for f in fams:
        r = mcnemar(outcomes, f.name)
        if r is None:
            continue
        b, c, p = r
        mc_lines.append(f"| {f.name} | {b} | {c} | {p:.3g} |")
    if mc_lines:
        parts.append(f"McNemar, {PAIR[0]} vs {PAIR[1]} on paired episodes (exact binomial test on the discordant pairs):\n\n"
                     f"| family | {PAIR[0]} up, {PAIR[1]} down | {PAIR[1]} up, {PAIR[0]} down | p |\n|---|---:|---:|---:|\n"
                     + "\n".join(mc_lines))
    for f in fams:
        run = [lv for lv in f.levels if any(lv in table[(a, f.name)].levels for a in agents)]
        head = ["agent"] + [f"{lv:g}" for lv in run] + ["mean ISE θ2 [10⁻³ rad²s]", "mean time up [s]"]
        rows = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
        for a in agents:
            c = table[(a, f.name)]
            if not c.applicable:
                rows.append("| " + " | ".join([a] + ["n/a"] * (len(head) - 1)) + " |")
                continue
            cellv = []
            for lv in run:
                k, n = c.levels.get(lv, (0, 0))
                lo, hi = stats.wilson(k, n)
                cellv.append(f"{k}/{n} [{_pct(lo)}–{_pct(hi)}]")
            mine = [o for o in outcomes if o.family == f.name and o.agent == a]
            ise = stats.bootstrap_mean([o.metrics.get("ise_theta2", math.nan) for o in mine])
            tup = stats.bootstrap_mean([o.metrics.get("time_upright", math.nan) for o in mine])
            # the ISE of a swing-up episode is mostly the hanging phase's: not a balance figure
            cellv.append("–" if f.task != "balance" else f"{1e3 * ise[0]:.2f} [{1e3 * ise[1]:.2f}–{1e3 * ise[2]:.2f}]")
            cellv.append(f"{tup[0]:.1f} [{tup[1]:.1f}–{tup[2]:.1f}]")
            rows.append("| " + " | ".join([a] + cellv) + " |")
        parts.append(f"#### {f.name}: {f.description}\n\nSuccesses per level [{f.unit}] [Wilson 95 %]; means with "
                     "bootstrap 95 % intervals (ISE over the time each episode stayed up; balance families "
                     "only)\n\n" + "\n".join(rows))
    return "\n\n".join(parts) + "\n"


def summary(outcomes: Sequence[Outcome], families: Sequence[SeverityFamily], agents: Sequence[str],
            not_applicable: set[tuple[str, str]], skipped: Mapping[str, str]) -> dict[str, Any]:
    """The robustness figures as data (for the results file)."""
    fams = [f for f in families if f.name not in skipped]
    table = cells(outcomes, fams, agents, not_applicable)
    scores = robustness_scores(table, agents, [f.name for f in fams])
    return {
        "scores": {a: {"score": s, "families": n} for a, (s, n) in scores.items()},
        "cells": [
            {"agent": c.agent, "family": c.family, "applicable": c.applicable, "successes": c.k, "episodes": c.n,
             "interval": list(c.interval), "survived_level": c.survived,
             "levels": [{"level": lv, "successes": k, "episodes": n} for lv, (k, n) in c.levels.items()]}
            for c in table.values()
        ],
        "skipped": dict(skipped),
    }
