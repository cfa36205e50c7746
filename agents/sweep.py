"""Seed sweeps of ``agents.train``: one training run per seed, one after another in this
process (``executor="local"``) or as Ray tasks of one CPU each (``executor="ray"``).

Every run writes the run directory that ``python -m agents.train --seed S`` writes, with the
same model: a run is a function of its seed and settings (one torch thread, CPU, all
randomness from the seed), whatever process trains it. ``tests/test_train_sweep.py`` checks
that a Ray sweep and a local sweep give the same weights, periodic evaluations and scores.

The Ray plumbing (``ray.init`` with a ``runtime_env`` that reaches the checkout, one task per
item, results in submission order) is the benchmark's, ``benchmarks.executors.run_ray``; it
needs a checkout (``benchmarks/`` is not installed with the package) and the optional Ray extra
(``pip install 'rip-env[ray]'``). A Ray task trains into a temporary folder on its worker and
returns the run directory's files, which this process writes into the run directory, so a
remote cluster's runs land here as well.
"""

from __future__ import annotations

import importlib.util
import shlex
import string
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from agents.train import (
    ALGOS, CHECKPOINT_FREQ, EVAL_FREQ, N_EVAL_EPISODES, RUNS_DIR, _check_out, check_seed, load_config,
    require_rl, resolve_timesteps, train,
)
from rip_env.errors import InvalidOptionError

EXECUTORS: tuple[str, ...] = ("local", "ray")
"""Where a sweep's runs train (the names of ``benchmarks.executors.EXECUTORS``)."""

RAY_INSTALL_HINT = "pip install 'rip-env[ray]'"


@dataclass(frozen=True)
class TrainSpec:
    """One run of a sweep: the arguments of ``agents.train.train`` for one seed.

    ``out`` is the run directory (absolute); ``config`` the hyperparameter file (absolute, or
    ``None`` for ``agents/config/ALGO.yml``) and ``config_text`` its content, for a worker that
    cannot read the file. ``command`` is the single-seed command that trains this run alone;
    ``sweep`` what the metadata records about the sweep.
    """

    algo: str
    seed: int
    out: str
    timesteps: int
    config: str | None = None
    config_text: str | None = None
    eval_episodes: int = 100
    eval_freq: int = EVAL_FREQ
    n_eval_episodes: int = N_EVAL_EPISODES
    checkpoint_freq: int = CHECKPOINT_FREQ
    force: bool = False
    command: str = ""
    sweep: Mapping[str, Any] = field(default_factory=dict)


def check_seeds(seeds: Sequence[Any]) -> tuple[int, ...]:
    """``seeds`` as distinct integers >= 0, at least one; else ``InvalidOptionError``."""
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence) or len(seeds) == 0:
        raise InvalidOptionError(f"seeds: expected a non-empty list of integers >= 0, found {seeds!r}")
    bad = [s for s in seeds if isinstance(s, bool) or not isinstance(s, int) or s < 0]
    if bad:
        raise InvalidOptionError(f"seeds: expected integers >= 0, found {bad}")
    repeated = sorted({s for s in seeds if list(seeds).count(s) > 1})
    if repeated:
        raise InvalidOptionError(
            f"seeds: expected distinct seeds (a repeated seed trains the same run twice into one "
            f"run directory), found {repeated} more than once in {list(seeds)}"
        )
    return tuple(int(s) for s in seeds)


def run_dirs(algo: str, seeds: Sequence[int], out: str | Path | None = None) -> list[Path]:
    """The run directory of each seed: ``runs/ALGO-seedS`` by default, else ``out`` with its
    ``{seed}`` placeholder filled in (required with more than one seed)."""
    if out is None:
        return [RUNS_DIR / f"{algo}-seed{s}" for s in seeds]
    text = str(out)
    expected = "--out: expected a folder name whose only placeholder is {seed}"
    try:
        fields = {name for _, name, _, _ in string.Formatter().parse(text) if name is not None}
    except ValueError as e:
        raise InvalidOptionError(f"{expected}, found {text!r} ({e})") from e
    if fields - {"seed"}:
        raise InvalidOptionError(f"{expected}, found {sorted(fields - {'seed'})} in {text!r}")
    try:
        dirs = [Path(text.format(seed=s)) for s in seeds]
    except (ValueError, IndexError) as e:  # a format spec that an int does not take, e.g. {seed:s}
        raise InvalidOptionError(f"{expected} (and a format spec for an integer), found {text!r} ({e})") from e
    if len(seeds) > 1 and "seed" not in fields:
        raise InvalidOptionError(
            f"--out: expected a {{seed}} placeholder with {len(seeds)} seeds (e.g. runs/{algo}-seed{{seed}}), "
            f"found {text!r}, which would put every run in one folder"
        )
    return dirs


def seed_command(spec: TrainSpec) -> str:
    """The ``python -m agents.train`` command that trains ``spec`` on its own."""
    argv = ["--algo", spec.algo, "--seed", str(spec.seed), "--timesteps", str(spec.timesteps)]
    if spec.config is not None:
        argv += ["--config", spec.config]
    argv += ["--out", spec.out, "--eval-episodes", str(spec.eval_episodes), "--eval-freq", str(spec.eval_freq),
             "--checkpoint-freq", str(spec.checkpoint_freq)]
    return "python -m agents.train " + shlex.join(argv)


def train_spec(spec: TrainSpec, progress: bool = False) -> Path:
    """Train ``spec`` into its run directory; returns the metadata path (``agents.train.train``)."""
    return train(
        spec.algo, spec.timesteps, spec.seed, config=spec.config, out=spec.out, progress=progress,
        eval_episodes=spec.eval_episodes, eval_freq=spec.eval_freq, n_eval_episodes=spec.n_eval_episodes,
        checkpoint_freq=spec.checkpoint_freq, force=spec.force, command=spec.command, sweep=spec.sweep,
    )


def train_to_files(spec: TrainSpec) -> dict[str, bytes]:
    """The Ray task: train ``spec`` into a temporary folder and return its files
    (path relative to the run directory, POSIX separators → content)."""
    with tempfile.TemporaryDirectory(prefix=f"{spec.algo}-seed{spec.seed}-") as tmp:
        config = spec.config
        if config is not None and not _same_text(Path(config), spec.config_text):
            config = str(Path(tmp) / Path(config).name)
            Path(config).write_text(spec.config_text or "", encoding="utf-8")
        run = Path(tmp) / "run"
        train_spec(replace(spec, out=str(run), config=config, force=False))
        return {p.relative_to(run).as_posix(): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


def _same_text(path: Path, text: str | None) -> bool:
    try:
        return path.read_text(encoding="utf-8") == text
    except OSError:
        return False


def write_files(run: Path, files: Mapping[str, bytes]) -> None:
    """Write ``files`` (as ``train_to_files`` returns them) into the run directory ``run``."""
    for rel, data in files.items():
        target = run / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)


def sweep(
    algo: str,
    seeds: Sequence[int],
    *,
    executor: str = "local",
    ray_address: str | None = None,
    workers: int | None = None,
    out: str | Path | None = None,
    timesteps: int | None = None,
    config: str | Path | None = None,
    progress: bool = True,
    eval_episodes: int = 100,
    eval_freq: int = EVAL_FREQ,
    n_eval_episodes: int = N_EVAL_EPISODES,
    checkpoint_freq: int = CHECKPOINT_FREQ,
    force: bool = False,
    command: str | None = None,
) -> list[Path]:
    """Train ``algo`` once per seed of ``seeds``; returns the metadata paths in seed order.

    Parameters
    ----------
    executor
        ``"local"``: the seeds one after another in this process; ``"ray"``: one Ray task
        (``num_cpus=1``) per seed through ``benchmarks.executors.run_ray``.
    ray_address
        With ``"ray"``: a running cluster (``"ray://host:10001"``, ``"auto"``); ``None`` starts
        a local Ray with ``workers`` CPUs (``None``: all) and stops it afterwards.
    out
        Run directory per seed with a ``{seed}`` placeholder (default ``runs/ALGO-seed{seed}``).
    timesteps, config, eval_episodes, eval_freq, n_eval_episodes, checkpoint_freq, force
        As in ``agents.train.train``, the same for every seed.
    command
        The sweep's command line for the metadata (default: this process's ``sys.argv``).

    Every input is checked, and every run directory against ``force``, before any training.
    """
    if executor not in EXECUTORS:
        raise InvalidOptionError(f"executor: expected one of {EXECUTORS}, found {executor!r}")
    if executor == "local" and (ray_address is not None or workers is not None):
        given = "ray_address" if ray_address is not None else "workers"
        raise InvalidOptionError(f"{given}: expected executor 'ray' with it, found executor 'local'")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidOptionError(f"workers: expected an integer >= 1, found {workers!r}")
    if algo not in ALGOS:
        raise InvalidOptionError(f"algo: expected one of {ALGOS}, found {algo!r}")
    seeds = check_seeds(seeds)
    if executor == "ray":
        _require_ray_executor()
    require_rl()
    cfg = load_config(algo, config)
    steps = resolve_timesteps(cfg, timesteps)
    dirs = [d.resolve() for d in run_dirs(algo, seeds, out)]
    for d in dirs:
        _check_out(d, algo, force)
    config_path = None if config is None else str(Path(config).resolve())
    config_text = None if config_path is None else Path(config_path).read_text(encoding="utf-8")
    record = {
        "seeds": list(seeds),
        "executor": executor,
        "command": command or "python -m agents.train " + shlex.join(sys.argv[1:]),
    }
    specs = []
    for seed, d in zip(seeds, dirs):
        spec = TrainSpec(
            algo, seed, str(d), steps, config_path, config_text, eval_episodes, eval_freq, n_eval_episodes,
            checkpoint_freq, force, sweep=record,
        )
        specs.append(replace(spec, command=seed_command(spec)))
    if executor == "local":
        return [train_spec(spec, progress) for spec in specs]

    from benchmarks.executors import run_ray

    results = run_ray(specs, ray_address, workers, progress, fn=train_to_files, unit="run")
    for spec, files in zip(specs, results):
        write_files(Path(spec.out), files)
    return [Path(spec.out) / f"{algo}.json" for spec in specs]


def _require_ray_executor() -> None:
    """Ray and the checkout's ``benchmarks.executors`` importable, else ``InvalidOptionError``."""
    if importlib.util.find_spec("benchmarks") is None:
        raise InvalidOptionError(
            "--executor ray: expected a checkout of rip-env (benchmarks/executors.py runs the Ray tasks; "
            "run from the checkout root), found no importable benchmarks package"
        )
    from benchmarks.executors import require_ray

    require_ray()
