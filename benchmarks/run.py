#!/usr/bin/env python
"""Compare the project's agents on the extensible rotary pendulum.

``python benchmarks/run.py`` runs the default preset (every agent × the five severity
families of ``benchmarks.severity`` × every level × 10 paired seeds), prints the comparison in
markdown and writes into ``--out`` (default ``results/benchmark/``):

- ``table.md``: the printed report: the robustness scores and per-family survival with 95 %
  intervals first (``benchmarks.robustness``), then the fixed scenarios' tables, if any;
- ``summary.csv``: one row per agent and scenario; ``episodes.csv``: one row per episode;
- ``results.json``: the versioned results file (``benchmarks.results_file``; compare two
  with ``python benchmarks/compare.py A.json B.json``);
- ``survival.png``: survival-vs-severity curves of every family;
- ``timeseries_<scenario>.png``: the first seed's episode of every agent (scenarios);
- ``metrics.png``: the key metrics across agents and scenarios.

``--agents`` takes registry names, ``module:factory`` (your own agent factory, called as the
registry's: ``f(*, obs_mode, control_dt, params) -> Agent``) and model paths (``MODEL.zip``
with ``MODEL.json`` beside it, as ``python -m agents.train`` writes into its run directory);
``--scenario-file FILE.yml`` adds scenarios (``benchmarks.scenarios.load_scenarios``).

``benchmarks/`` is not installed by ``pip install rip-env``: run it from a checkout of the
repository (``python benchmarks/run.py`` or ``python -m benchmarks.run`` at its root). See
``docs/benchmarks.md`` for the scenarios and the metrics.
"""

from __future__ import annotations

import os
import sys

# Before numpy loads, here and (through the environment) in every spawned worker: the grid is
# parallel over episodes, so each process must use one BLAS / OpenMP thread.
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.setdefault("MPLBACKEND", "Agg")

if __package__ in (None, ""):
    # Run as a script: make the checkout importable (``benchmarks`` is not installed).
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import datetime  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from benchmarks import report, results_file, robustness, severity  # noqa: E402
from benchmarks.episode import (  # noqa: E402
    TRUTH_AGENTS,
    AgentSpec,
    EpisodeResult,
    EpisodeSpec,
    agent_kind,
    can_run_task,
    known_agents,
    resolve_agent,
)
from benchmarks.executors import EXECUTORS, run_grid  # noqa: E402
from benchmarks.presets import BOUND_AGENTS, PRESETS, Preset, get_preset  # noqa: E402
from benchmarks.scenarios import SCENARIOS, Scenario, help_text, load_scenarios  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402

DEFAULT_OUT = Path("results/benchmark")


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"5"`` → seeds 0..4; ``"3,7,11"`` → those; ``"10-19"`` → 10..19 (inclusive)."""
    text = text.strip()
    try:
        if "," in text:
            seeds = tuple(int(s) for s in text.split(",") if s.strip())
        elif "-" in text.lstrip("-"):
            lo, hi = text.split("-", 1)
            seeds = tuple(range(int(lo), int(hi) + 1))
        else:
            seeds = tuple(range(int(text)))
    except ValueError as e:
        raise argparse.ArgumentTypeError(
            f"expected a count (5), a list (3,7,11) or a range (10-19), found {text!r}"
        ) from e
    if not seeds or any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"expected at least one seed >= 0, found {text!r}")
    return seeds


def _names(values: Sequence[str] | None) -> tuple[str, ...] | None:
    if values is None:
        return None
    return tuple(n.strip() for v in values for n in v.split(",") if n.strip())


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface (``--help`` lists the presets and the scenarios)."""
    presets = "\n".join(
        f"  {p.name:<9} {len(p.families)} families, {len(p.scenarios)} scenarios × {p.duration:g} s; "
        f"{len(p.seeds)} seeds"
        for p in PRESETS.values()
    )
    parser = argparse.ArgumentParser(
        prog="benchmarks/run.py",
        description="Benchmark the agents of rip_env on RotaryPendulumExtensible-v0.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=(
            f"presets:\n{presets}\n\nfamilies:\n{severity.help_text()}\n\nscenarios:\n{help_text()}\n\n"
            f"agents: {', '.join(known_agents())}\n"
            "  (oracle-lqr is told the true plant where a family changes it: an upper bound;\n"
            "  reference-lqr is the benchmark's\n"
            "  own nominal LQR for tests, not in any preset), or mypkg.mod:factory, or a\n"
            "  model path (runs/ppo-seed0/ppo.zip with its .json)\n\n"
            "Needs a checkout of the repository (benchmarks/ is not part of the installed\n"
            "package).\n\n"
            "An agent whose module is not importable or that cannot be built is skipped with a\n"
            "one-line note. See docs/benchmarks.md for the metrics."
        ),
    )
    parser.add_argument("--preset", default="default", choices=list(PRESETS),
                        help="grid to run (default: %(default)s)")
    parser.add_argument("--agents", nargs="+", metavar="AGENT",
                        help="agents to compare, comma- or space-separated: names, module:factory or "
                             "model paths (default: the preset's)")
    parser.add_argument("--scenarios", nargs="+", metavar="NAME",
                        help="scenarios to run, comma- or space-separated (default: the preset's, or "
                             "every scenario of --scenario-file)")
    parser.add_argument("--families", nargs="+", metavar="NAME",
                        help="severity families to run, comma- or space-separated, or 'none' (default: "
                             "the preset's; none when --scenarios or --scenario-file is given)")
    parser.add_argument("--scenario-file", type=Path, metavar="FILE.yml",
                        help="YAML mapping of scenario name → {extension, description, sensors, pushes}")
    parser.add_argument("--seeds", type=parse_seeds, metavar="N|LIST|RANGE",
                        help="seeds: a count (10 → 0..9), a list (3,7) or a range (10-19)")
    parser.add_argument("--duration", type=float, metavar="SECONDS",
                        help="episode horizon of the scenarios [s] (default: the preset's; each family "
                             "has its own)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help="output folder (default: %(default)s)")
    parser.add_argument("--executor", default="local", choices=list(EXECUTORS),
                        help="local processes (default) or a Ray cluster")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="local processes, or CPUs of a local Ray (default: %(default)s)")
    parser.add_argument("--ray-address", default=None,
                        help="Ray cluster address (default: start a local ray.init())")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def make_specs(
    agents: Sequence[Any], scenarios: Sequence[str], seeds: Sequence[int], duration: float,
    record_period: float, extra: dict[str, Scenario] | None = None,
) -> list[EpisodeSpec]:
    """The grid, scenario-major; the first seed of every cell records its trajectory.
    ``extra`` scenarios (from a file) travel inside their specs."""
    extra = extra or {}
    specs = []
    for scenario in scenarios:
        for agent in agents:
            for seed in seeds:
                specs.append(
                    EpisodeSpec(len(specs), agent, scenario, seed, duration,
                                record=seed == seeds[0], record_period=record_period,
                                scenario_def=extra.get(scenario))
                )
    return specs


def make_family_specs(
    agents: Sequence[AgentSpec], task_agents: Sequence[AgentSpec], families: Sequence[severity.SeverityFamily],
    seeds: Sequence[int], preset: Preset, first_index: int = 0,
) -> tuple[list[EpisodeSpec], set[tuple[str, str]]]:
    """The family grid (family-major, then level, agent, seed) and the (agent, family) pairs
    that are n/a (the agent cannot run the family's task). ``task_agents`` run only in the
    families whose task is not balance."""
    specs: list[EpisodeSpec] = []
    not_applicable: set[tuple[str, str]] = set()
    for f in families:
        levels = (f.levels[0], f.levels[-1]) if preset.family_ends_only else f.levels
        duration = f.duration if preset.family_horizon is None else min(f.duration, preset.family_horizon)
        runs = [a for a in [*agents, *(task_agents if f.task != "balance" else ())]]
        for a in runs:
            if not can_run_task(a, f.task):
                not_applicable.add((a.name, f.name))
        for lv in levels:
            name = f"{f.name}@{lv:g}"
            scenario = Scenario(name, f"{f.description}: {lv:g} {f.unit}", {"profile": "constant", "value": 0.0})
            for a in runs:
                if (a.name, f.name) in not_applicable:
                    continue
                for seed in seeds:
                    specs.append(EpisodeSpec(
                        first_index + len(specs), a, name, seed, duration, scenario_def=scenario,
                        options=tuple(f.options(lv, seed).items()), task=f.task, family=f.name, level=lv,
                        tell_truth=f.changes_plant,
                    ))
    return specs, not_applicable


def _cpu_seconds() -> float:
    """User + system CPU time [s] of this process and its finished children (the local
    workers), so that a run on a loaded machine still says what it cost."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _outcomes(results: Sequence[EpisodeResult]) -> list[robustness.Outcome]:
    return [robustness.Outcome(r.spec.agent.name, r.spec.family, float(r.spec.level or 0.0), r.spec.seed,
                               bool(r.metrics["success"] == 1.0), dict(r.metrics))
            for r in results if r.spec.family]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit status (0, or 2 when nothing could run)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    started = time.perf_counter()
    scenarios: dict[str, Scenario] = dict(SCENARIOS)
    extra: dict[str, Scenario] = {}
    if args.scenario_file is not None:
        try:
            extra = load_scenarios(args.scenario_file)
        except InvalidOptionError as e:
            parser.error(f"--scenario-file: {e}")
        scenarios.update(extra)
    chosen = _names(args.scenarios)
    if chosen is None and extra:
        chosen = tuple(extra)
    fam_names = _names(args.families)
    if fam_names == ("none",):
        fam_names = ()
    elif fam_names is None and chosen is not None:
        fam_names = ()
    if fam_names is not None and chosen is None:
        chosen = ()
    unknown_families = [f for f in fam_names or () if f not in severity.FAMILIES]
    if unknown_families:
        parser.error(f"--families: expected names from {list(severity.FAMILIES)} or 'none', found {unknown_families}")
    preset = get_preset(args.preset).with_overrides(
        agents=_names(args.agents), scenarios=chosen, seeds=args.seeds, duration=args.duration,
        families=fam_names,
    )
    unknown_scenarios = [s for s in preset.scenarios if s not in scenarios]
    if unknown_scenarios:
        parser.error(f"--scenarios: expected names from {list(scenarios)}, found {unknown_scenarios}")
    unknown = []
    for a in preset.agents:
        try:
            agent_kind(a)
        except InvalidOptionError:
            unknown.append(a)
    if unknown:
        parser.error(
            f"--agents: expected names from {known_agents()}, module:factory or model paths "
            f"(MODEL.zip with MODEL.json), found {unknown}"
        )
    if not (preset.duration > 0 and preset.duration < float("inf")):
        parser.error(f"--duration: expected a positive number of seconds, found {preset.duration!r}")
    if args.workers < 1:
        parser.error(f"--workers: expected an integer >= 1, found {args.workers}")
    if args.ray_address is not None and args.executor != "ray":
        parser.error("--ray-address: expected --executor ray with it, found --executor local")

    notes: list[str] = []
    agent_specs = []
    for name in preset.agents:
        spec, note = resolve_agent(name)
        if spec is None:
            notes.append(str(note))
            print(f"note: {note}", flush=True)
        else:
            agent_specs.append(spec)
    if not agent_specs:
        print("error: no agent could be built; nothing to run", file=sys.stderr)
        return 2

    families = [severity.get_family(f) for f in preset.families]
    skipped: dict[str, str] = {}
    for f in families:
        why = severity.available(f) if f.needs_option else None
        if why is not None:
            skipped[f.name] = why
            print(f"note: {why}", flush=True)
    task_specs = []
    if any(f.task != "balance" for f in families if f.name not in skipped):
        for name in preset.task_agents:
            if name in preset.agents:
                continue
            spec, note = resolve_agent(name)
            if spec is None:
                notes.append(str(note))
            else:
                task_specs.append(spec)
    specs = make_specs(agent_specs, preset.scenarios, preset.seeds, preset.duration,
                       preset.record_period, extra)
    fam_specs, not_applicable = make_family_specs(
        agent_specs, task_specs, [f for f in families if f.name not in skipped], preset.seeds, preset, len(specs))
    print(
        f"{len(agent_specs)} agents × ({len(preset.scenarios)} scenarios × {preset.duration:g} s + "
        f"{len(families) - len(skipped)} families) × {len(preset.seeds)} seeds = {len(specs) + len(fam_specs)} "
        f"episodes on {args.executor} ({args.workers} workers)",
        flush=True,
    )
    grid_start = time.perf_counter()
    cpu_start = _cpu_seconds()
    # the longest episodes (swing-up, the self-tuning agent's) first, so that no worker is left
    # with a long one at the end
    grid = sorted(specs + fam_specs, key=lambda e: -e.duration)
    done = run_grid(grid, args.executor, args.workers, args.ray_address, progress=not args.quiet)
    by_index = {r.spec.index: r for r in done}
    results = [by_index[e.index] for e in specs]
    fam_results = [by_index[e.index] for e in fam_specs]
    grid_seconds = time.perf_counter() - grid_start
    grid_cpu = _cpu_seconds() - cpu_start
    for r in [*results, *fam_results]:
        if r.error:
            notes.append(f"{r.spec.agent.name} / {r.spec.scenario} / seed {r.spec.seed}: {r.error}")

    rows = report.summarize(results)
    header = (
        f"## Benchmark: preset {preset.name}, {len(preset.seeds)} paired seeds"
        + (f"; scenarios {preset.duration:g} s per episode" if preset.scenarios else "")
        + f"\n\nCommand: `python benchmarks/run.py"
        + (f" {' '.join(argv)}" if argv else (" " + " ".join(sys.argv[1:]) if sys.argv[1:] else ""))
        + "`"
    )
    told = {a.name: ("true plant where it changes" if a.name in TRUTH_AGENTS else "nominal")
            for a in [*agent_specs, *task_specs]}
    all_agents = [a.name for a in [*agent_specs, *task_specs]]
    outcomes = _outcomes(fam_results)
    parts = [header]
    if families:
        parts.append(robustness.markdown(outcomes, families, all_agents, not_applicable, told, skipped).rstrip())
    if results:
        descriptions = {name: scenarios[name].description for name in preset.scenarios}
        parts.append(report.markdown_report(rows, descriptions, BOUND_AGENTS, "", notes).rstrip())
    elif notes:
        parts.append("\n".join(f"> {n}" for n in notes))
    text = "\n\n".join(parts) + "\n"

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(text)
    report.write_csv(out / "summary.csv", rows)
    report.write_csv(out / "episodes.csv", report.episode_rows([*results, *fam_results]))
    figures: list[Path] = []
    if not args.no_plots:
        from benchmarks import plots

        live = [f for f in families if f.name not in skipped]
        if live:
            table = robustness.cells(outcomes, live, all_agents, not_applicable)
            figures.append(plots.survival_figure(table, live, all_agents, out / "survival.png", BOUND_AGENTS))
        for scenario in preset.scenarios:
            rep = [r for r in results if r.spec.scenario == scenario and r.trajectory is not None]
            title = f"{scenario}: {scenarios[scenario].description} (seed {preset.seeds[0]})"
            figures.append(plots.timeseries_figure(rep, title, out / f"timeseries_{scenario}.png",
                                                   BOUND_AGENTS))
        if rows:
            figures.append(plots.metrics_figure(rows, out / "metrics.png", BOUND_AGENTS))
    total_seconds = time.perf_counter() - started
    report.write_json(
        out / "results.json",
        {
            **results_file.header(),
            "agents": [{**dataclasses.asdict(a), "told": told[a.name]} for a in [*agent_specs, *task_specs]],
            "seeds": list(preset.seeds),
            "families": [{"name": f.name, "description": f.description, "unit": f.unit, "levels": list(f.levels),
                          "task": f.task, "changes_plant": f.changes_plant, "duration": f.duration,
                          "skipped": skipped.get(f.name)} for f in families],
            "scenarios": list(preset.scenarios),
            "not_applicable": sorted([list(p) for p in not_applicable]),
            "robustness": robustness.summary(outcomes, families, all_agents, not_applicable, skipped),
            "preset": preset,
            "executor": args.executor,
            "workers": args.workers,
            "notes": notes,
            "grid_seconds": grid_seconds,
            "grid_cpu_seconds": grid_cpu,
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "total_seconds": total_seconds,
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "python": platform.python_version(),
            "summary": rows,
            "episodes": report.episode_rows([*results, *fam_results]),
        },
    )
    print()
    print(text)
    print(f"wrote {out}/table.md, summary.csv, episodes.csv, results.json"
          + (f" and {len(figures)} figures" if figures else ""))
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    print(f"{len(grid)} episodes in {grid_seconds:.1f} s ({total_seconds:.1f} s in all; load average "
          f"{load[0]:.1f} {load[1]:.1f} {load[2]:.1f}); CPU time of the episodes {grid_cpu:.0f} s "
          f"(local executor: this process and its workers)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
