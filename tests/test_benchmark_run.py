"""``benchmarks/run.py``: the tiny preset runs end to end and reports every agent and scenario."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents import registry  # noqa: E402
from benchmarks import run  # noqa: E402
from benchmarks.episode import AgentSpec, EpisodeSpec, resolve_agent, run_episode  # noqa: E402
from benchmarks.executors import run_local  # noqa: E402
from benchmarks.presets import get_preset  # noqa: E402
from benchmarks.reference import REFERENCE_AGENT  # noqa: E402
from benchmarks.scenarios import SCENARIOS  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402


def _table_rows(table: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines()
            if line.startswith("|") and not line.startswith("|---")]


def test_tiny_preset_reports_every_agent_and_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    preset = get_preset("tiny")
    # Every agent of the preset that can be built here, plus the benchmark's own reference,
    # so the test runs whichever of the project's agents exist yet.
    agents = [a for a in preset.agents if resolve_agent(a)[0] is not None] + [REFERENCE_AGENT]
    status = run.main(["--preset", "tiny", "--agents", ",".join(agents), "--workers", "1",
                       "--quiet", "--out", str(tmp_path)])
    assert status == 0
    printed = capsys.readouterr().out
    table = (tmp_path / "table.md").read_text()
    assert table in printed

    overview = table.split("### ")[1]  # the success-rate table comes first
    rows = _table_rows(overview)
    assert rows[0][1:] == list(preset.scenarios)
    assert sorted(r[0].rstrip(" †") for r in rows[1:]) == sorted(agents)
    for s in preset.scenarios:
        assert f"### {s}: {SCENARIOS[s].description}" in table
        detail = _table_rows(table.split(f"### {s}:")[1].split("###")[0])
        assert sorted(r[0].rstrip(" †") for r in detail[1:]) == sorted(agents)

    with (tmp_path / "summary.csv").open() as f:
        summary = list(csv.DictReader(f))
    assert {(r["agent"], r["scenario"]) for r in summary} == {
        (a, s) for a in agents for s in preset.scenarios
    }
    with (tmp_path / "episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    assert len(episodes) == len(agents) * len(preset.scenarios) * len(preset.seeds)
    payload = json.loads((tmp_path / "results.json").read_text())
    assert payload["preset"]["duration"] == preset.duration
    assert len(payload["summary"]) == len(summary)
    for s in preset.scenarios:
        assert (tmp_path / f"timeseries_{s}.png").stat().st_size > 10_000
    assert (tmp_path / "metrics.png").stat().st_size > 10_000


def test_an_agent_that_is_not_importable_is_skipped_with_a_note(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(registry.AGENTS, "ghost", "agents._no_such_module:make")
    status = run.main(["--agents", f"{REFERENCE_AGENT},ghost", "--scenarios", "nominal",
                       "--seeds", "1", "--duration", "0.2", "--workers", "1", "--quiet",
                       "--no-plots", "--out", str(tmp_path)])
    assert status == 0
    out = capsys.readouterr().out
    notes = [line for line in out.splitlines() if line.startswith("note: skipped ghost")]
    assert len(notes) == 1 and "agents._no_such_module" in notes[0]
    assert "| ghost" not in out and f"| {REFERENCE_AGENT} |" in out


def test_unknown_names_are_refused() -> None:
    with pytest.raises(InvalidOptionError, match="expected one of"):
        run.main(["--scenarios", "no-such-scenario", "--out", "/nonexistent"])
    with pytest.raises(InvalidOptionError, match="expected names from"):
        run.main(["--agents", "no-such-agent", "--out", "/nonexistent"])


def test_seed_syntax() -> None:
    assert run.parse_seeds("3") == (0, 1, 2)
    assert run.parse_seeds("4,9") == (4, 9)
    assert run.parse_seeds("10-12") == (10, 11, 12)


def test_results_do_not_depend_on_the_number_of_workers() -> None:
    agent = AgentSpec(REFERENCE_AGENT, "sensors", 1e-3)
    specs = [EpisodeSpec(i, agent, sc, seed, 0.3) for i, (sc, seed) in
             enumerate([("nominal", 0), ("sensor-stress", 1), ("random-steps", 2)])]
    one = run_local(specs, workers=1)
    two = run_local(specs, workers=2)
    for a, b in zip(one, two):
        assert a.spec == b.spec
        np.testing.assert_array_equal(list(a.metrics.values()), list(b.metrics.values()))


def test_an_unstable_length_topples_the_nominal_reference() -> None:
    # The nominal gain is unstable at d = 0.58 m (scenario docstring): with seed 0's initial
    # error the episode ends early and counts as a failure, with the metrics over its time up.
    r = run_episode(EpisodeSpec(0, AgentSpec(REFERENCE_AGENT, "sensors", 1e-3), "long", 0, 20.0))
    assert r.terminated and r.metrics["success"] == 0.0
    assert 0.0 < r.metrics["time_upright"] < 20.0
    assert r.metrics["time_upright"] == pytest.approx(r.n_steps * 1e-3)
    assert math.isfinite(r.metrics["ise_theta2"]) and r.metrics["peak_current"] > 0


def test_pushes_cover_the_steps_that_start_inside_them() -> None:
    from benchmarks.scenarios import Scenario, disturbance

    s = Scenario("x", "", {"profile": "constant", "value": 0.0},
                 pushes=((0.002, 0.003, 2.0), (0.004, 0.002, -0.5)))
    np.testing.assert_allclose(disturbance(s, 8, 1e-3), [0, 0, 2.0, 2.0, 1.5, -0.5, 0, 0])
