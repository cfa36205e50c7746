"""The Ray executor gives the same episodes as the local one for the same seeds."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ray = pytest.importorskip(
    "ray", reason="Ray is an optional extra (pip install 'rip-env[ray]'); not installed here"
)

from benchmarks.episode import AgentSpec, EpisodeResult, EpisodeSpec  # noqa: E402
from benchmarks.executors import run_local, run_ray  # noqa: E402
from benchmarks.reference import REFERENCE_AGENT  # noqa: E402


def _same(a: EpisodeResult, b: EpisodeResult) -> None:
    assert a.spec == b.spec
    assert a.n_steps == b.n_steps and a.terminated == b.terminated and a.error == b.error
    assert list(a.metrics) == list(b.metrics)
    # Exact equality (NaN where a metric does not apply): the episode is a function of its spec.
    np.testing.assert_array_equal(list(a.metrics.values()), list(b.metrics.values()))
    assert (a.trajectory is None) == (b.trajectory is None)
    if a.trajectory is not None and b.trajectory is not None:
        for k in a.trajectory:
            np.testing.assert_array_equal(a.trajectory[k], b.trajectory[k], err_msg=k)


def test_ray_matches_local_on_a_tiny_grid() -> None:
    agent = AgentSpec(REFERENCE_AGENT, "sensors", 1e-3)
    grid = [("nominal", 0), ("random-steps", 1), ("sensor-stress", 2), ("long", 3)]
    specs = [EpisodeSpec(i, agent, sc, seed, 0.5, record=i == 0) for i, (sc, seed) in enumerate(grid)]
    local = run_local(specs, workers=1)
    remote = run_ray(specs, address=None, workers=2)
    assert [r.spec.index for r in remote] == list(range(len(specs)))
    for a, b in zip(local, remote):
        _same(a, b)
    # Different seeds give different episodes, so the comparison above can fail.
    assert local[0].metrics["ise_theta2"] != local[1].metrics["ise_theta2"]
