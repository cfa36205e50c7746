"""Where the benchmark grid runs: local processes (default) or a Ray cluster.

Both executors map ``benchmarks.episode.run_episode`` over a list of ``EpisodeSpec`` and
return the results in the order of the specs, whatever order they finish in, so the tables
do not depend on the executor or the number of workers. No distribution logic lives here
beyond what ``concurrent.futures`` and Ray provide.

- ``run_local``: ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn`` start method
  (no state inherited from the parent but its environment, so ``OPENBLAS_NUM_THREADS=1`` set
  by ``benchmarks/run.py`` reaches every worker before numpy loads); ``workers=1`` runs in
  the calling process.
- ``run_ray``: one Ray task per episode (``num_cpus=1``) on the cluster at ``address``, or
  on a local ``ray.init()`` when no address is given. Ray is an optional extra
  (``pip install rip-env[ray]``).

Both take the task function as ``fn`` (default ``run_episode``), so the training sweeps of
``python -m agents.train --seeds ... --executor ray`` run on the same plumbing.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from benchmarks.episode import EpisodeResult, EpisodeSpec, run_episode
from rip_env.errors import InvalidOptionError

EXECUTORS: tuple[str, ...] = ("local", "ray")
REPO_ROOT = Path(__file__).resolve().parent.parent
"""The checkout that holds ``benchmarks/``, ``agents/`` and ``rip_env/``."""

T = TypeVar("T")


class RayUnavailableError(InvalidOptionError):
    """``--executor ray`` was asked for but Ray is not installed."""


def _progress(items: Iterable[T], total: int, enabled: bool, unit: str = "episode") -> Iterable[T]:
    if not enabled:
        return items
    from tqdm import tqdm

    return tqdm(items, total=total, unit=unit, desc=f"{unit}s", dynamic_ncols=True)


def _check_workers(workers: int) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidOptionError(f"workers: expected an integer >= 1, found {workers!r}")
    return workers


def run_local(
    specs: Sequence[EpisodeSpec],
    workers: int = 1,
    progress: bool = False,
    fn: Callable[[EpisodeSpec], EpisodeResult] = run_episode,
) -> list[EpisodeResult]:
    """Run every spec on ``workers`` local processes; results in the order of ``specs``."""
    _check_workers(workers)
    if workers == 1 or len(specs) <= 1:
        return [fn(s) for s in _progress(specs, len(specs), progress)]
    results: list[EpisodeResult | None] = [None] * len(specs)
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(fn, s): i for i, s in enumerate(specs)}
        for fut in _progress(concurrent.futures.as_completed(futures), len(futures), progress):
            results[futures[fut]] = fut.result()
    return [r for r in results if r is not None]


def _ray_runtime_env(address: str | None) -> dict[str, Any]:
    env_vars = {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    if address is None:
        # A local cluster shares this file system: point the workers at the checkout rather
        # than copying it (and its numba cache) into Ray's session folder.
        path = os.pathsep.join(p for p in (str(REPO_ROOT), os.environ.get("PYTHONPATH", "")) if p)
        return {"env_vars": {**env_vars, "PYTHONPATH": path}}
    # A remote cluster gets the code shipped as Ray's working_dir.
    return {
        "env_vars": env_vars,
        "working_dir": str(REPO_ROOT),
        # runs/ holds training run directories (models, checkpoints): outputs, not code.
        "excludes": [".git", "results", "runs", "**/__pycache__", "*.egg-info"],
    }


def require_ray() -> None:
    """Raise ``RayUnavailableError`` (with the install command) unless ``ray`` imports."""
    try:
        import ray  # noqa: F401
    except ImportError as e:
        raise RayUnavailableError(
            f"--executor ray: expected the optional Ray extra (pip install 'rip-env[ray]'), found {e}"
        ) from e


def run_ray(
    specs: Sequence[Any],
    address: str | None = None,
    workers: int | None = None,
    progress: bool = False,
    fn: Callable[[Any], Any] = run_episode,
    unit: str = "episode",
) -> list[Any]:
    """Run ``fn`` on every spec as a Ray task (``num_cpus=1``); results in the order of ``specs``.

    Parameters
    ----------
    address
        A running cluster (``"ray://host:10001"``, ``"auto"``, ...); ``None`` starts a local
        Ray with ``workers`` CPUs and stops it afterwards. An existing connection in this
        process is reused and left open.
    workers
        CPUs of the local Ray (``None``: all); ignored with an address (the cluster decides).
    fn
        A module-level function of the checkout (the workers import it by name), one spec in,
        one picklable result out; default ``run_episode``.
    unit
        What one task is, for the progress bar.
    """
    require_ray()
    import ray
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "runtime_env": _ray_runtime_env(address),
            "include_dashboard": False,
            "log_to_driver": False,
        }
        if address is None:
            if workers is not None:
                kwargs["num_cpus"] = _check_workers(workers)
        else:
            kwargs["address"] = address
        ray.init(**kwargs)
        started = True
    try:
        task = ray.remote(num_cpus=1)(fn)
        refs = [task.remote(s) for s in specs]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list[Any] = [None] * len(specs)
        pending = list(refs)

        def finished() -> Iterable[int]:
            nonlocal pending
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    i = index[ref]
                    results[i] = ray.get(ref)
                    yield i

        for _ in _progress(finished(), len(refs), progress, unit):
            pass
    finally:
        if started:
            ray.shutdown()
    return results


def run_grid(
    specs: Sequence[EpisodeSpec],
    executor: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = False,
) -> list[EpisodeResult]:
    """Dispatch to ``run_local`` or ``run_ray`` by name (``EXECUTORS``)."""
    if executor == "local":
        return run_local(specs, workers, progress)
    if executor == "ray":
        return run_ray(specs, ray_address, workers, progress)
    raise InvalidOptionError(f"executor: expected one of {EXECUTORS}, found {executor!r}")
