#!/usr/bin/env python
"""Compare two benchmark results files: ``python benchmarks/compare.py A.json B.json``.

Both files are ``results.json`` of ``benchmarks/run.py`` (format ``rip-env-benchmark-results``
version 2, ``benchmarks.results_file``). For every agent present in both, it prints in markdown:

- the robustness score in A and in B and their difference (B − A);
- per severity family and per fixed scenario present in both: the success rate in A and in B
  and the difference B − A with its 95 % interval (Newcombe's hybrid score interval of two
  independent rates, ``benchmarks.stats.newcombe_difference``: two runs are independent
  samples even when they used the same seeds, e.g. after a code change);
- the mean ISE of θ2 in A and B and the difference with its bootstrap 95 % interval
  (``benchmarks.stats.bootstrap_difference``).

A difference whose interval excludes 0 is marked ``*``. Differences in the env version, the
nominal plant, the seeds or an agent's settings are printed first: such a comparison mixes two
things. Exit status 0, or 2 when a file cannot be read (the message says why).
"""

from __future__ import annotations

import os
import sys

if __package__ in (None, ""):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import argparse  # noqa: E402
import math  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from typing import Any  # noqa: E402

from benchmarks import results_file, stats  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402


def _cells(data: dict[str, Any]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """(agent, condition) → episodes; the condition is the family name or the scenario name."""
    out: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for e in data["episodes"]:
        cond = e.get("family") or e["scenario"]
        out.setdefault((e["agent"], cond), []).append(e)
    return out


def _f(v: Any) -> float:
    return math.nan if v is None else float(v)


def _num(v: float, scale: float = 1.0, digits: int = 0) -> str:
    return "–" if not math.isfinite(v) else f"{scale * v:.{digits}f}"


def caveats(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """What differs between the two runs besides the code under test."""
    out = []
    if a["env"] != b["env"]:
        out.append(f"env differs: A {a['env']}, B {b['env']}")
    if a["plant"] != b["plant"]:
        keys = sorted(k for k in a["plant"] if a["plant"].get(k) != b["plant"].get(k))
        out.append(f"nominal plant differs in {keys}")
    if a["seeds"] != b["seeds"]:
        out.append(f"seeds differ: A {len(a['seeds'])} seeds {a['seeds'][:5]}…, B {len(b['seeds'])} seeds {b['seeds'][:5]}…")
    sa = {x["name"]: x for x in a["agents"]}
    sb = {x["name"]: x for x in b["agents"]}
    for name in sorted(set(sa) & set(sb)):
        if sa[name] != sb[name]:
            out.append(f"agent {name} differs: A {sa[name]}, B {sb[name]}")
    for name in sorted(set(sa) ^ set(sb)):
        out.append(f"agent {name} only in {'A' if name in sa else 'B'}")
    fa = {f["name"]: f for f in a["families"]}
    fb = {f["name"]: f for f in b["families"]}
    for name in sorted(set(fa) & set(fb)):
        if fa[name]["levels"] != fb[name]["levels"]:
            out.append(f"family {name} has other levels: A {fa[name]['levels']}, B {fb[name]['levels']}")
    return out


def compare(a: dict[str, Any], b: dict[str, Any]) -> str:
    """The markdown comparison of results ``a`` and ``b`` (module docstring)."""
    lines = ["# Benchmark comparison (B − A)", ""]
    for c in caveats(a, b):
        lines.append(f"> {c}")
    if lines[-1] != "":
        lines.append("")
    agents = [x["name"] for x in a["agents"] if x["name"] in {y["name"] for y in b["agents"]}]
    sa = a.get("robustness", {}).get("scores", {})
    sb = b.get("robustness", {}).get("scores", {})
    lines += ["| agent | robustness A | robustness B | B − A |", "|---|---:|---:|---:|"]
    for name in agents:
        x = _f(sa.get(name, {}).get("score"))
        y = _f(sb.get(name, {}).get("score"))
        lines.append(f"| {name} | {_num(x, 1, 1)} | {_num(y, 1, 1)} | {_num(y - x, 1, 1)} |")
    ca, cb = _cells(a), _cells(b)
    lines += ["", "| agent | family / scenario | success A | success B | B − A [95 %] | ISE θ2 A | ISE θ2 B "
              "| B − A [95 %] [10⁻³ rad²s] |", "|---|---|---:|---:|---|---:|---:|---|"]
    conds = list(dict.fromkeys(k[1] for k in ca if k in cb))
    for name in agents:
        for cond in conds:
            ea, eb = ca.get((name, cond)), cb.get((name, cond))
            if not ea or not eb:
                continue
            ka = sum(1 for e in ea if _f(e.get("success")) == 1.0)
            kb = sum(1 for e in eb if _f(e.get("success")) == 1.0)
            d, lo, hi = stats.newcombe_difference(kb, len(eb), ka, len(ea))
            mark = " *" if lo > 0 or hi < 0 else ""
            ia = [_f(e.get("ise_theta2")) for e in ea]
            ib = [_f(e.get("ise_theta2")) for e in eb]
            di, dlo, dhi = stats.bootstrap_difference(ib, ia)
            imark = " *" if dlo > 0 or dhi < 0 else ""
            lines.append(
                f"| {name} | {cond} | {ka}/{len(ea)} | {kb}/{len(eb)} | {100 * d:+.0f} % [{100 * lo:+.0f}, {100 * hi:+.0f}]{mark} "
                f"| {_num(stats.bootstrap_mean(ia)[0], 1e3, 2)} | {_num(stats.bootstrap_mean(ib)[0], 1e3, 2)} "
                f"| {_num(di, 1e3, 2)} [{_num(dlo, 1e3, 2)}, {_num(dhi, 1e3, 2)}]{imark} |"
            )
    lines += ["", "* the 95 % interval of the difference excludes 0."]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Print the comparison; exit status 0, or 2 when a file cannot be read."""
    ap = argparse.ArgumentParser(prog="benchmarks/compare.py", description=__doc__.splitlines()[1])
    ap.add_argument("a", metavar="A.json", help="results file of the baseline run")
    ap.add_argument("b", metavar="B.json", help="results file of the run compared with it")
    args = ap.parse_args(argv)
    try:
        a = results_file.load(args.a)
        b = results_file.load(args.b)
    except InvalidOptionError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(compare(a, b), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
