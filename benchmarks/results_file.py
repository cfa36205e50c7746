"""The versioned results file ``results.json`` (issue 14, item 6): what a run did, episode by episode.

Top-level keys (format ``rip-env-benchmark-results``, version ``FORMAT_VERSION``):

=================  ==========================================================================
key                content
=================  ==========================================================================
format, version    ``"rip-env-benchmark-results"``, ``2``
env                ``{"id": "RotaryPendulumExtensible-v0", "package": "rip-env", "version"}``
plant, sensors     the nominal ``PlantParams`` and ``SensorParams`` every agent is told
agents             ``[{name, obs_mode, control_dt, kwargs, told}]``: ``told`` is ``"nominal"``,
                   or ``"true plant where it changes"`` for ``benchmarks.episode.TRUTH_AGENTS``
seeds              the seeds every (agent, condition) ran (paired across agents)
families           ``[{name, unit, levels, task, changes_plant, duration, skipped}]``
scenarios          the fixed scenarios of the run (names)
episodes           one row per episode: agent, family and level (or ``""``/null for a
                   scenario), scenario, seed, task, told, success and every metric
robustness         ``benchmarks.robustness.summary``: scores and per-family cells
not_applicable     ``[[agent, family]]`` pairs that were not run (the agent cannot do the task)
=================  ==========================================================================

plus the run's bookkeeping (preset, executor, workers, notes, timings, created, python,
summary of the scenarios). NaN is written as null. ``load`` checks the format and version and
gives a specific error for anything else, so ``benchmarks/compare.py`` refuses a file it cannot
read instead of comparing the wrong fields.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any

from rip_env.errors import InvalidOptionError

FORMAT = "rip-env-benchmark-results"
FORMAT_VERSION = 2


def env_version() -> str:
    """The installed ``rip-env`` version (``"unknown"`` when run from a bare checkout)."""
    try:
        return metadata.version("rip-env")
    except metadata.PackageNotFoundError:
        return "unknown"


def header() -> dict[str, Any]:
    """format, version, env, plant and sensors of a results file."""
    from rip_env import ENV_ID
    from rip_env.params import PlantParams, SensorParams

    return {"format": FORMAT, "version": FORMAT_VERSION,
            "env": {"id": ENV_ID, "package": "rip-env", "version": env_version()},
            "plant": asdict(PlantParams()), "sensors": asdict(SensorParams())}


def load(path: str | Path) -> dict[str, Any]:
    """Read a results file; raises ``InvalidOptionError`` naming what was expected and found."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise InvalidOptionError(f"results file: expected a file, found nothing at {str(p)!r}") from e
    except json.JSONDecodeError as e:
        raise InvalidOptionError(f"results file {str(p)!r}: expected JSON, found a parse error ({e})") from e
    if not isinstance(data, dict):
        raise InvalidOptionError(f"results file {str(p)!r}: expected a JSON object, found {type(data).__name__}")
    found = (data.get("format"), data.get("version"))
    if found != (FORMAT, FORMAT_VERSION):
        raise InvalidOptionError(
            f"results file {str(p)!r}: expected format {FORMAT!r} version {FORMAT_VERSION}, found "
            f"format {found[0]!r} version {found[1]!r} (written by an older benchmarks/run.py?)"
        )
    for key in ("agents", "seeds", "episodes", "families"):
        if not isinstance(data.get(key), list):
            raise InvalidOptionError(f"results file {str(p)!r}: expected a list under {key!r}, found {data.get(key)!r}")
    return data
