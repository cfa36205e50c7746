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

    # the robustness section (severity families) comes first, then the scenarios' overview
    assert table.index("### Robustness") < table.index("### Success rate")
    overview = table.split("### Success rate")[1].split("### ")[0]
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
    assert len([e for e in episodes if not e["family"]]) == len(agents) * len(preset.scenarios) * len(preset.seeds)
    payload = json.loads((tmp_path / "results.json").read_text())
    assert payload["preset"]["duration"] == preset.duration
    assert len(payload["summary"]) == len(summary)
    for s in preset.scenarios:
        assert (tmp_path / f"timeseries_{s}.png").stat().st_size > 10_000
    assert (tmp_path / "metrics.png").stat().st_size > 10_000
    assert (tmp_path / "survival.png").stat().st_size > 10_000
    assert payload["format"] == "rip-env-benchmark-results" and payload["version"] == 2
    assert {e["family"] for e in payload["episodes"]} - {""} == {
        f["name"] for f in payload["families"] if f["skipped"] is None}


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


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenarios", "no-such-scenario"], "--scenarios: expected names from"),
        (["--agents", "no-such-agent"], "--agents: expected names from"),
        (["--agents", "not a module:make"], "--agents: expected names from"),
        (["--duration", "-1"], "--duration: expected a positive number of seconds, found -1.0"),
        (["--workers", "0"], "--workers: expected an integer >= 1, found 0"),
        (["--seeds", "x"], "expected a count (5), a list (3,7,11) or a range (10-19)"),
        (["--scenario-file", "no/such.yml"], "--scenario-file: scenario file: expected a YAML file"),
        (["--ray-address", "auto"], "--ray-address: expected --executor ray"),
    ],
)
def test_cli_mistakes_are_argparse_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as e:
        run.main([*argv, "--out", "/nonexistent"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "usage: benchmarks/run.py" in err and message in err


def _small(tmp_path: Path, *args: str) -> list[str]:
    return [*args, "--seeds", "1", "--duration", "0.3", "--workers", "1", "--quiet", "--no-plots",
            "--out", str(tmp_path / "out")]


def test_an_agent_factory_from_outside_the_registry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "my_bench_agents.py").write_text(
        "from benchmarks.reference import ReferenceLQR\n"
        "def make(*, obs_mode, control_dt, params):\n"
        "    return ReferenceLQR(obs_mode=obs_mode, control_dt=control_dt, params=params)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert run.main(_small(tmp_path, "--agents", "my_bench_agents:make", "--scenarios", "nominal")) == 0
    out = capsys.readouterr().out
    assert "| my_bench_agents:make |" in out
    # a module without that factory is skipped with a note, not a traceback
    assert run.main(_small(tmp_path, "--agents", f"my_bench_agents:nope,{REFERENCE_AGENT}",
                           "--scenarios", "nominal")) == 0
    assert "note: skipped my_bench_agents:nope: my_bench_agents has no factory 'nope'" in capsys.readouterr().out


def test_a_model_path_as_agent(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import shutil

    models = Path(__file__).resolve().parents[1] / "agents" / "models"
    # an SB3 zip with its json (no numpy export beside it): exported when the agent is built
    pytest.importorskip("stable_baselines3")
    for suffix in (".zip", ".json"):
        shutil.copyfile(models / f"ppo{suffix}", tmp_path / f"mine{suffix}")
    zip_path = str(tmp_path / "mine.zip")
    assert run.main(_small(tmp_path, "--agents", f"{zip_path},{models / 'ppo.zip'}", "--scenarios", "nominal")) == 0
    out = capsys.readouterr().out
    assert f"| {zip_path} |" in out and f"| {models / 'ppo.zip'} |" in out
    with (tmp_path / "out" / "episodes.csv").open() as f:
        rows = {r["agent"]: r for r in csv.DictReader(f)}
    # the same policy, from the zip or from the shipped npz: the same episode
    assert rows[zip_path]["time_upright"] == rows[str(models / "ppo.zip")]["time_upright"]
    assert float(rows[zip_path]["ise_theta2"]) == pytest.approx(float(rows[str(models / "ppo.zip")]["ise_theta2"]), rel=1e-3)


def test_scenarios_from_a_yaml_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "mine.yml"
    path.write_text(
        "half-step:\n"
        "  description: step 0 → 0.3 m at 0.1 s\n"
        "  extension: {profile: step, start: 0.0, end: 0.3, at: 0.1}\n"
        "noisy:\n"
        "  extension: 0.2\n"
        "  sensors: {current_noise_std: 0.08}\n"
        "  pushes: [[0.1, 0.05, 1.0]]\n"
    )
    assert run.main(_small(tmp_path, "--agents", REFERENCE_AGENT, "--scenario-file", str(path))) == 0
    table = (tmp_path / "out" / "table.md").read_text()
    assert "### half-step: step 0 → 0.3 m at 0.1 s" in table and "### noisy: noisy" in table
    with (tmp_path / "out" / "episodes.csv").open() as f:
        assert sorted(r["scenario"] for r in csv.DictReader(f)) == ["half-step", "noisy"]
    # a file scenario next to a built-in one
    assert run.main(_small(tmp_path, "--agents", REFERENCE_AGENT, "--scenario-file", str(path),
                           "--scenarios", "nominal,noisy")) == 0
    bad = tmp_path / "bad.yml"
    for text, message in (
        ("x:\n  extension: {profile: wobble}\n", "scenario 'x': "),
        ("x:\n  extension: 0.1\n  colour: red\n", "scenario 'x': unknown key(s) ['colour']"),
        ("x:\n  extension: 0.1\n  sensors: {noise: 1}\n", "scenario 'x': reset options: unknown SensorParams field(s) ['noise']"),
        ("x:\n  extension: 0.1\n  pushes: [[1, 2]]\n", "scenario 'x': expected pushes as [start s, duration s, current A]"),
    ):
        bad.write_text(text)
        with pytest.raises(SystemExit):
            run.main(_small(tmp_path, "--scenario-file", str(bad)))
        assert message in capsys.readouterr().err


def test_tiny_preset_reaches_an_event_of_every_scenario() -> None:
    from benchmarks.scenarios import first_event

    preset = get_preset("tiny")
    for name in preset.scenarios:
        t = first_event(SCENARIOS[name])
        assert t is None or t < preset.duration, (name, t, preset.duration)
    assert [n for n in preset.scenarios if first_event(SCENARIOS[n]) is None] == ["nominal"]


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


def test_perf_env_sections_are_checked(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks import perf_env

    with pytest.raises(ValueError, match=r"sections: expected names from \('single', .*found \['vectors'\]"):
        perf_env.run(sections=("vectors",))
    monkeypatch.setattr(sys, "argv", ["perf_env.py", "--sections", "growth,bogus"])
    with pytest.raises(SystemExit) as e:
        perf_env.main()
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--sections: expected names from" in err and "found ['bogus']" in err


def test_perf_env_anchors_not_installed_are_skip_rows(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from benchmarks import perf, perf_env

    # As in CI and the main environment, where the anchors extra is not installed; nothing is
    # timed then (the growth section already has ours against CartPoleVectorEnv).
    monkeypatch.setattr(perf_env, "_installed", lambda package: False)
    monkeypatch.setattr(perf_env, "_ours", lambda *a, **k: pytest.fail("timed with no anchor"))
    assert "anchors" in perf_env.SECTIONS  # so benchmarks/perf.py, which runs them all, has it
    rows = perf_env.run(repeats=1, quick=True, sections=("anchors",))
    assert [r["name"] for r in rows] == ["anchors: gymnax CartPole-v1", "anchors: envpool CartPole-v1"]
    for r, package in zip(rows, ("gymnax", "envpool")):
        assert r["value"] is None
        assert r["skipped"] == f'{package} is not installed: pip install -e ".[anchors]"'
    assert 'skipped=gymnax is not installed: pip install -e ".[anchors]"' in perf.markdown_table({"perf_env": rows})
    monkeypatch.setattr(sys, "argv", ["perf_env.py", "--sections", "anchors", "--quick"])
    perf_env.main()
    assert capsys.readouterr().out.count('is not installed: pip install -e ".[anchors]"') == 2


def test_perf_env_anchors_time_gymnax_and_envpool_when_installed(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("gymnax")
    pytest.importorskip("envpool")
    from benchmarks import perf_env

    monkeypatch.setattr(perf_env, "ANCHOR_N_QUICK", (3,))
    rows = perf_env.run(repeats=2, quick=True, sections=("anchors",))
    assert [r["baseline"].split()[0] for r in rows] == ["CartPoleVectorEnv(3),", "gymnax", "envpool"]
    steps = 20_000 // 3
    assert f"lax.scan of {steps} steps" in rows[1]["baseline"] and "num_threads=1" in rows[2]["baseline"]
    for r in rows:
        assert r["name"] == "anchors: vector env N=3" and r["value"] == rows[0]["value"] > 0
        assert r["baseline_value"] > 0 and r["ratio"] == pytest.approx(r["value"] / r["baseline_value"])
        assert 0 < r["cpu_per_wall"] <= 2.5 and "skipped" not in r


def test_perf_env_contention_rows_run(monkeypatch: pytest.MonkeyPatch) -> None:
    # two worker processes, 8 envs each, every mode in its slots (figures not checked: timing)
    from benchmarks import perf_env

    monkeypatch.setattr(perf_env, "CONTENTION_N", 8)
    rows = perf_env._contention_rows(quick=True)
    assert [r["name"] for r in rows] == [
        "contention: 2 processes x 8 envs, parallel=True",
        "contention: 2 processes x 8 envs, parallel='auto' (default)",
    ]
    assert all(r["value"] > 0 and r["baseline_value"] > 0 for r in rows)
    assert rows[1]["threads_at_end"] == "False, False"  # 8 envs: below AUTO_MIN_ENVS
