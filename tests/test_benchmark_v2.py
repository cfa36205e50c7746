"""Benchmark v2 (issue 14): interval statistics, severity families, the oracle's truth, the
results file and ``benchmarks/compare.py``."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.fixed_lqr import design_gain  # noqa: E402
from benchmarks import compare, results_file, run, severity, stats  # noqa: E402
from benchmarks.episode import AgentSpec, EpisodeSpec, can_run_task, run_episode  # noqa: E402
from benchmarks.scenarios import Scenario  # noqa: E402
from rip_env.errors import InvalidOptionError  # noqa: E402
from rip_env.params import PlantParams, sigma  # noqa: E402


# ---------------------------------------------------------------- statistics


@pytest.mark.parametrize("k, n", [(0, 10), (5, 10), (10, 10), (3, 7), (47, 50), (1, 1)])
def test_wilson_matches_scipy_binomtest(k: int, n: int) -> None:
    ref = st.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = stats.wilson(k, n)
    assert lo == pytest.approx(ref.low, abs=1e-9) and hi == pytest.approx(ref.high, abs=1e-9)


def test_wilson_hand_values_of_the_issue() -> None:
    # 5/10: 24–76 %; 10/10: 72–100 % (issue 14), by the closed form with z = 1.959964
    assert stats.wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert stats.wilson(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    with pytest.raises(InvalidOptionError, match="expected 0 <= k <= n, found k = 11, n = 10"):
        stats.wilson(11, 10)


def test_newcombe_difference_matches_the_published_example() -> None:
    # Newcombe (1998), Stat. Med. 17:873, Table II example (a): 56/70 − 48/80, method 10
    d, lo, hi = stats.newcombe_difference(56, 70, 48, 80)
    assert d == pytest.approx(0.2) and lo == pytest.approx(0.0524, abs=1e-4) and hi == pytest.approx(0.3339, abs=1e-4)


def test_bootstrap_mean_agrees_with_the_normal_interval_on_a_large_sample() -> None:
    x = np.random.default_rng(3).normal(2.0, 1.0, 400)
    m, lo, hi = stats.bootstrap_mean(list(x))
    half = 1.959964 * x.std(ddof=1) / math.sqrt(x.size)
    assert m == pytest.approx(x.mean())
    assert lo == pytest.approx(m - half, abs=0.1 * half) and hi == pytest.approx(m + half, abs=0.1 * half)
    assert stats.bootstrap_mean([1.5, 1.5, float("nan")]) == (1.5, 1.5, 1.5)
    assert all(math.isnan(v) for v in stats.bootstrap_mean([]))


def test_mcnemar_exact_by_hand() -> None:
    # b = 1, c = 9: p = 2·(C(10,0) + C(10,1))/2¹⁰ = 22/1024
    assert stats.mcnemar_exact(1, 9) == pytest.approx(22 / 1024)
    assert stats.mcnemar_exact(9, 1) == pytest.approx(22 / 1024)
    assert stats.mcnemar_exact(0, 0) == 1.0
    assert stats.paired_counts([True, True, False, False], [True, False, True, True]) == (1, 2)


# ---------------------------------------------------------------- families


def test_levels_increase_and_each_seed_keeps_its_direction() -> None:
    for f in severity.FAMILIES.values():
        assert list(f.levels) == sorted(f.levels) and len(set(f.levels)) == len(f.levels), f.name
    base = PlantParams()
    for seed in range(5):
        devs = []
        for s in (0.0, 0.5, 1.0, 1.5, 2.0):
            p = severity.spread_params(s, seed)
            devs.append([abs(v / getattr(base, k) - 1.0) for k, v in sorted(p.items())])
        d = np.array(devs)
        assert np.all(d[0] < 1e-12)  # spread 0 is the nominal plant
        assert np.all(np.diff(d, axis=0) >= -1e-12)  # every factor moves away as the spread grows
        np.testing.assert_allclose(d[4], 2 * d[2], rtol=1e-9)  # linear in the spread
    speed = severity.FAMILIES["extension-speed"]
    peak = [2 * math.pi * e["amplitude"] / e["period"] for e in (speed.options(v, 0)["extension"] for v in speed.levels)]
    np.testing.assert_allclose(peak, speed.levels)  # the level is the sinusoid's peak speed [m/s]
    assert all(speed.options(v, 0)["params"]["extension_speed_max"] >= v for v in speed.levels)
    grades = [severity.SENSOR_GRADES[int(g)] for g in severity.FAMILIES["sensors"].levels]
    assert all(a["counts"] > b["counts"] and a["current_noise_std"] < b["current_noise_std"]
               and a["delay_samples"] <= b["delay_samples"] for a, b in zip(grades, grades[1:]))
    taps = severity.FAMILIES["taps"]
    assert taps.options(0.05, 3)["disturbances"] == [{"kind": "tap", "time": 1.0, "impulse": 0.05}]


def test_survived_level_needs_every_milder_level() -> None:
    levels = (1.0, 2.0, 3.0, 4.0)
    assert severity.survived_level(levels, {1.0: 1.0, 2.0: 0.9, 3.0: 0.5, 4.0: 1.0}) == 2.0
    assert severity.survived_level(levels, {1.0: 0.8, 2.0: 1.0, 3.0: 1.0, 4.0: 1.0}) is None
    assert severity.survived_level(levels, dict.fromkeys(levels, 1.0)) == 4.0


def test_taps_run_or_are_skipped_with_the_reason() -> None:
    why = severity.available(severity.FAMILIES["taps"])
    assert why is None or ("skipped family taps" in why and "'disturbances'" in why)


def test_only_agents_that_declare_a_task_swing_up() -> None:
    assert can_run_task(AgentSpec("self-tuning", "sensors", 1e-3), "swingup")
    assert can_run_task(AgentSpec("swingup-fixed-lqr", "sensors", 1e-3), "swingup")
    for name in ("fixed-lqr", "oracle-lqr", "ppo", "reference-lqr"):
        assert not can_run_task(AgentSpec(name, "sensors", 1e-3), "swingup")
        assert can_run_task(AgentSpec(name, "sensors", 1e-3), "balance")


# ---------------------------------------------------------------- the oracle's truth


def _family_spec(agent: str, family: str, level: float, duration: float) -> EpisodeSpec:
    f = severity.FAMILIES[family]
    return EpisodeSpec(0, AgentSpec(agent, "sensors", 1e-3), f"{family}@{level:g}", 0, duration,
                       scenario_def=Scenario("x", "", {"profile": "constant", "value": 0.0}),
                       options=tuple(f.options(level, 0).items()), task=f.task, family=family,
                       level=level, tell_truth=f.changes_plant)


def test_the_oracle_is_told_the_truth_only_where_the_plant_changes() -> None:
    r = run_episode(_family_spec("oracle-lqr", "mismatch", 2.0, 0.05))
    assert r.told == "true plant"
    true = PlantParams().replace(**severity.spread_params(2.0, 0))
    d = r.final["extension"][0]
    f_true = design_gain(sigma(true, d), true.arm_length, true.gravity)
    f_nom = design_gain(sigma(PlantParams(), d), PlantParams().arm_length, PlantParams().gravity)
    gain = np.array(r.final["gain"])
    # designed on the episode's plant (within the redesign tolerance of 1 mm), not the nominal one
    assert np.max(np.abs(gain - f_true) / np.abs(f_true)) < 0.01 < np.max(np.abs(gain - f_nom) / np.abs(f_nom))
    assert run_episode(_family_spec("fixed-lqr", "mismatch", 2.0, 0.05)).told == "nominal"
    assert run_episode(_family_spec("oracle-lqr", "extension-speed", 8.0, 0.05)).told == "nominal"
    nominal = run_episode(_family_spec("oracle-lqr", "sensors", 4.0, 0.05))
    assert nominal.told == "nominal"


# ---------------------------------------------------------------- results file and compare.py


def _run(tmp_path: Path, name: str) -> Path:
    out = tmp_path / name
    assert run.main(["--preset", "tiny", "--agents", "fixed-lqr,oracle-lqr", "--families", "mismatch",
                     "--seeds", "2", "--workers", "1", "--quiet", "--no-plots", "--out", str(out)]) == 0
    return out / "results.json"


def test_results_file_round_trip_and_compare(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _run(tmp_path, "a")
    data = results_file.load(path)
    assert data["format"] == results_file.FORMAT and data["version"] == results_file.FORMAT_VERSION
    assert data["env"]["id"] == "RotaryPendulumExtensible-v0" and data["seeds"] == [0, 1]
    assert data["plant"]["torque_constant"] == PlantParams().torque_constant
    assert {a["name"]: a["told"] for a in data["agents"]} == {
        "fixed-lqr": "nominal", "oracle-lqr": "true plant where it changes"}
    eps = [e for e in data["episodes"] if e["family"] == "mismatch"]
    assert len(eps) == 2 * 2 * 2  # agents × levels (tiny: mildest and hardest) × seeds
    assert {(e["agent"], e["told"]) for e in eps} == {("fixed-lqr", "nominal"), ("oracle-lqr", "true plant")}
    assert json.loads(json.dumps(data)) == data
    capsys.readouterr()

    # A: the run with every fixed-lqr episode made a success; B: with every one a failure
    def variant(name: str, success: float) -> Path:
        d = json.loads(path.read_text())
        for e in d["episodes"]:
            if e["agent"] == "fixed-lqr":
                e["success"] = success
        p = tmp_path / name
        p.write_text(json.dumps(d))
        return p

    a_path, b_path = variant("a.json", 1.0), variant("b.json", 0.0)
    k = sum(1 for e in eps if e["agent"] == "oracle-lqr" and e["success"] == 1.0)
    assert compare.main([str(a_path), str(a_path)]) == 0
    same = capsys.readouterr().out
    assert "| fixed-lqr | mismatch | 4/4 | 4/4 | +0 % [" in same
    assert " * |" not in same
    assert compare.main([str(a_path), str(b_path)]) == 0
    out = capsys.readouterr().out
    lo, hi = stats.newcombe_difference(0, 4, 4, 4)[1:]
    assert f"| fixed-lqr | mismatch | 4/4 | 0/4 | -100 % [{100 * lo:+.0f}, {100 * hi:+.0f}] * |" in out
    assert f"| oracle-lqr | mismatch | {k}/4 | {k}/4 | +0 % [" in out


def test_compare_refuses_a_file_of_another_format(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"preset": {}, "episodes": []}))
    assert compare.main([str(old), str(old)]) == 2
    err = capsys.readouterr().err
    assert "expected format 'rip-env-benchmark-results' version 2, found format None version None" in err
    with pytest.raises(InvalidOptionError, match="expected a file, found nothing"):
        results_file.load(tmp_path / "missing.json")


def test_an_agent_that_raises_fails_its_episode_with_the_reason(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "raising_agent.py").write_text(
        "from benchmarks.reference import ReferenceLQR\n"
        "class Boom(ReferenceLQR):\n"
        "    def predict(self, obs, state=None, episode_start=None, deterministic=True):\n"
        "        raise ValueError('estimate out of range')\n"
        "def make(*, obs_mode, control_dt, params):\n"
        "    return Boom(obs_mode=obs_mode, control_dt=control_dt, params=params)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    r = run_episode(EpisodeSpec(0, AgentSpec("raising_agent:make", "sensors", 1e-3), "nominal", 0, 0.05))
    assert r.metrics["success"] == 0.0 and r.terminated and r.n_steps == 0
    assert r.error == "agent raised ValueError: estimate out of range"
