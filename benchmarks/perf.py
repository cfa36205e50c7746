#!/usr/bin/env python
"""Speed figures of the project in one markdown table.

``python benchmarks/perf.py [--quick] [--repeats R] [--json PATH]`` runs, in this order, every
perf module that exists in ``benchmarks/`` (``perf_env``: the simulator; ``perf_agents``,
``perf_policy``, ``perf_hardware``: written alongside), skipping the absent ones, and prints
one table. ``--quick`` finishes in under a minute; the default takes a few minutes.

Each module exposes ``run(repeats: int = 5, quick: bool = False) -> list[dict]``. A row is a
dict with ``name`` (what was measured) and preferably ``value`` and ``unit`` (the figure),
``baseline`` and ``baseline_value`` (the reference measured in the same process), ``ratio``
(ours against the baseline, > 1 better) and ``target``; any other keys are shown in the
table's ``details`` column as ``key=value``.

Timings are medians of ``repeats`` runs; every ratio compares two things timed in the same
process, so it depends on the machine's load but not on its speed.
"""

from __future__ import annotations

import os

# Before numpy loads, in this process and in the subprocesses the modules start.
os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse
import importlib
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

MODULES = ("perf_env", "perf_agents", "perf_policy", "perf_hardware")
"""The perf modules, in the order of the table."""

_COLUMNS = ("name", "value", "unit", "baseline", "baseline_value", "ratio", "target")


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return "" if v is None else str(v)
    if isinstance(v, float):
        if v == 0 or 0.01 <= abs(v) < 1e6:
            return f"{v:.3g}" if abs(v) < 100 else f"{v:,.0f}"
        return f"{v:.3g}"
    if isinstance(v, int):
        return f"{v:,}" if abs(v) >= 10_000 else str(v)
    return str(v).replace("|", "\\|")


def markdown_table(results: dict[str, list[dict[str, Any]]]) -> str:
    """One markdown table of the rows of every module (``results``: module name → rows)."""
    lines = [
        "| module | " + " | ".join(_COLUMNS) + " | details |",
        "|---" * (len(_COLUMNS) + 2) + "|",
    ]
    for module, rows in results.items():
        for row in rows:
            cells = [_fmt(row.get(c)) for c in _COLUMNS]
            details = "; ".join(
                f"{k}={_fmt(v)}" for k, v in row.items() if k not in _COLUMNS
            )
            lines.append(f"| {module} | " + " | ".join(cells) + f" | {details} |")
    return "\n".join(lines)


def machine() -> str:
    """One line describing the machine and the versions that matter for the figures."""
    import gymnasium
    import numba
    import numpy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = ""
    if hasattr(os, "getloadavg"):
        load = ", load average %.2f" % os.getloadavg()[0]
    return (
        f"{cpu}, {os.cpu_count()} logical cores{load}; Python {platform.python_version()}, "
        f"numpy {numpy.__version__}, numba {numba.__version__} "
        f"({numba.get_num_threads()} threads), gymnasium {gymnasium.__version__}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (under a minute)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure (median)")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args()
    root = Path(__file__).resolve().parent.parent
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))

    results: dict[str, list[dict[str, Any]]] = {}
    skipped: list[str] = []
    t0 = time.perf_counter()
    for name in MODULES:
        if not (root / "benchmarks" / f"{name}.py").exists():
            skipped.append(name)
            continue
        module = importlib.import_module(f"benchmarks.{name}")
        results[name] = module.run(repeats=args.repeats, quick=args.quick)
    elapsed = time.perf_counter() - t0

    command = "python benchmarks/perf.py" + (" --quick" if args.quick else "")
    if args.repeats != 5:
        command += f" --repeats {args.repeats}"
    print(f"Speed figures (`{command}`, OPENBLAS_NUM_THREADS=1, medians of {args.repeats}):")
    print(f"{machine()}.")
    print()
    print(markdown_table(results))
    print()
    note = f"{elapsed:.0f} s in all"
    if skipped:
        note += "; not present, skipped: " + ", ".join(skipped)
    print(note + ".")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1, default=str))


if __name__ == "__main__":
    main()
