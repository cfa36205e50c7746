"""End to end: the env on ``backend="hardware"`` against the emulator in its own process.

The balance runs (TCP and pty, 10 s of real time each) use the self-tuning agent through
``agents.deploy``. The emulators here run with a 0.5 s watchdog so that scheduling stalls of a
loaded CI machine do not trip it; the 20 ms default is tested in ``test_faults.py`` and
``test_protocol.py``. The bridge's read timeout is 1 s here for the same reason (50 ms default).
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rip_env
from rip_env.errors import InvalidOptionError
from rip_env.hardware import protocol as P
from rip_env.hardware.errors import ProtocolVersionError, UprightTimeoutError
from rip_env.hardware.faults import EmulatorProcess, FaultProxy, emulator_process
from rip_env.hardware.log import COLUMNS

pytestmark = pytest.mark.usefixtures("device_core")

FAST = {"place": "emulator", "settle_time": 0.02, "timeout": 1.0}


@pytest.fixture(scope="module")
def emulator(device_core: str) -> Iterator[EmulatorProcess]:
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "7", "--watchdog-ms", "500") as e:
        yield e


@pytest.fixture(scope="module")
def plain_emulator(device_core: str) -> Iterator[EmulatorProcess]:
    """An emulator as a real device behaves: no test commands."""
    with emulator_process("--tcp", "0", "--seed", "8", "--watchdog-ms", "500") as e:
        yield e


def _hw_env(url: str, tmp_path: Path, **kw: object) -> gym.Env:
    return gym.make(rip_env.ENV_ID, backend="hardware", port=url, log_path=str(tmp_path / "log.csv"),
                    **{**FAST, **kw})


@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
def test_spaces_equal_the_simulated_env(emulator: EmulatorProcess, tmp_path: Path, obs_mode: str) -> None:
    sim = gym.make(rip_env.ENV_ID, obs_mode=obs_mode)
    hw = _hw_env(emulator.url, tmp_path, obs_mode=obs_mode)
    try:
        assert hw.observation_space == sim.observation_space
        assert hw.action_space == sim.action_space
        assert hw.unwrapped.control_dt == sim.unwrapped.control_dt
        obs, info0 = hw.reset(seed=1)
        assert hw.observation_space.contains(obs)
        assert info0["flags"] & P.Flag.ENABLED and info0["time"] == 0.0
        for _ in range(50):
            obs, _, terminated, truncated, info = hw.step(np.zeros(1, dtype=np.float32))
            assert hw.observation_space.contains(obs)
        assert not terminated and not truncated
        # Device time advances one sample per step plus any frame superseded or lost.
        l0, l1 = info0["link"], info["link"]
        behind = (l1["skipped"] - l0["skipped"]) + (l1["dropped"] - l0["dropped"])
        assert info["time"] == pytest.approx((50 + behind) * 1e-3)
        assert set(info["link"]) >= {"crc_errors", "dropped", "duplicates", "late_commands"}
    finally:
        hw.close()
        sim.close()


def test_sim_only_reset_options_are_refused(emulator: EmulatorProcess, tmp_path: Path) -> None:
    env = _hw_env(emulator.url, tmp_path)
    try:
        with pytest.raises(InvalidOptionError, match="only exist on the simulated backend"):
            env.reset(options={"state": [0.0, 0.0, 0.1, 0.0]})
        with pytest.raises(InvalidOptionError, match="only exist on the simulated backend"):
            env.reset(options={"randomize": {"base_mass": (0.1, 0.2)}})
    finally:
        env.close()


def test_control_period_must_be_a_multiple_of_the_sample_period(emulator: EmulatorProcess, tmp_path: Path) -> None:
    with pytest.raises(InvalidOptionError, match="integer multiple of the device period"):
        _hw_env(emulator.url, tmp_path, control_dt=1.5e-3)
    # In lockstep (the device's next sample waits for the host's answer) no sample is skipped
    # however loaded the machine, so every step is exactly every second device sample; in real
    # time a stalled host skips samples (CI once measured a median of 4 ms under load).
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "7", "--watchdog-ms", "500",
                          "--lockstep") as lockstep:
        env = _hw_env(lockstep.url, tmp_path, control_dt=2e-3)
        try:
            env.reset(seed=0)
            times = [env.step(np.zeros(1, dtype=np.float32))[4]["time"] for _ in range(20)]
            np.testing.assert_allclose(np.diff(times), 2e-3, rtol=0, atol=1e-9)
        finally:
            env.close()


def test_step_log_has_a_row_per_step(emulator: EmulatorProcess, tmp_path: Path) -> None:
    env = _hw_env(emulator.url, tmp_path)
    env.reset(seed=0)
    for _ in range(100):
        env.step(np.array([0.5], dtype=np.float32))
    env.close()
    with open(tmp_path / "log.csv", newline="") as f:
        assert f.readline().startswith("# rip-env hardware step log v1")
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == COLUMNS
    steps = [r for r in rows if r["event"] == "step"]
    assert len(steps) == 100
    assert all(float(r["cmd_current"]) == pytest.approx(0.5) for r in steps)
    assert [r["event"] for r in rows].count("reset") == 1


def _last_command(proxy: FaultProxy, mode: int) -> P.Command:
    """The last command the proxy recorded, once it is a ``mode`` one or after 5 s: the
    proxy's relay thread records a command when it gets to run, which a loaded machine can
    delay well past a millisecond."""
    deadline = time.monotonic() + 5.0
    while proxy.commands[-1][1].mode != mode and time.monotonic() < deadline:
        time.sleep(0.01)
    return proxy.commands[-1][1]


def test_close_commands_zero_and_disable(emulator: EmulatorProcess, tmp_path: Path) -> None:
    with FaultProxy(emulator.url) as proxy:
        env = _hw_env(proxy.url, tmp_path)
        env.reset(seed=0)
        for _ in range(20):
            env.step(np.array([2.0], dtype=np.float32))
        env.close()
        last = _last_command(proxy, P.Mode.DISABLE)
        assert last.mode == P.Mode.DISABLE and last.current == 0.0


def test_host_clamps_the_command(emulator: EmulatorProcess, tmp_path: Path) -> None:
    with FaultProxy(emulator.url) as proxy:
        env = _hw_env(proxy.url, tmp_path)
        backend = env.unwrapped._backend
        backend.reset(np.random.default_rng(0), np.array([0.0, 0.0, 0.02, 0.0]), 0.0)
        backend.step(55.0, 2.0)
        env.close()
        sent = [c for _, c in proxy.commands if c.mode == P.Mode.ENABLE][-1]
        assert sent.current == 10.0 and sent.extension == pytest.approx(0.6)


def test_keyboard_interrupt_zeroes_the_motor_and_closes_the_port(
    emulator: EmulatorProcess, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with FaultProxy(emulator.url) as proxy:
        env = _hw_env(proxy.url, tmp_path)
        env.reset(seed=0)
        backend = env.unwrapped._backend
        for _ in range(10):
            env.step(np.array([1.0], dtype=np.float32))

        def interrupted(timeout: float) -> bytes:
            raise KeyboardInterrupt

        monkeypatch.setattr(backend._tx, "read", interrupted)
        with pytest.raises(KeyboardInterrupt):
            env.step(np.array([1.0], dtype=np.float32))
        assert backend._tx is None
        last = _last_command(proxy, P.Mode.DISABLE)
        assert last.mode == P.Mode.DISABLE and last.current == 0.0
        env.close()
    with open(tmp_path / "log.csv", newline="") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    assert rows[-1]["event"] == "fault" and "KeyboardInterrupt" in rows[-1]["note"]


def test_protocol_version_mismatch_is_refused(tmp_path: Path) -> None:
    with emulator_process("--tcp", "0", "--protocol-version", "2.0") as emu:
        with pytest.raises(ProtocolVersionError, match=r"expected protocol major version 1 .* found .* 2\.0"):
            _hw_env(emu.url, tmp_path)


def test_emulator_placement_needs_test_commands(plain_emulator: EmulatorProcess, tmp_path: Path) -> None:
    with pytest.raises(InvalidOptionError, match="--test-commands"):
        _hw_env(plain_emulator.url, tmp_path)


def test_operator_placement_times_out_when_nobody_places_it(plain_emulator: EmulatorProcess, tmp_path: Path) -> None:
    env = _hw_env(plain_emulator.url, tmp_path, place="operator", reset_timeout=0.3)
    try:
        with pytest.raises(UprightTimeoutError, match=r"expected the pendulum upright"):
            env.reset(seed=0)
    finally:
        env.close()


def test_hanging_task_reset_waits_for_rest(plain_emulator: EmulatorProcess, tmp_path: Path) -> None:
    env = _hw_env(plain_emulator.url, tmp_path, place="operator", task="hanging", obs_mode="sensors")
    try:
        obs, _ = env.reset(seed=0)
        assert abs(abs(float(obs[1])) - math.pi) < 0.01
        for _ in range(20):
            obs, _, terminated, _, _ = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
    finally:
        env.close()


# The balance runs are real time: a machine loaded enough to stall this process for tens of
# milliseconds (the device then holds the last command) can make the pendulum fall, and one
# that stalls it past the emulator's 0.5 s watchdog trips it. Such a run gets one more try;
# a controller or link that is broken fails both.
RETRIES = 1


@pytest.mark.slow
def test_self_tuning_balances_10_s_over_tcp(emulator: EmulatorProcess, tmp_path: Path) -> None:
    from agents.deploy import deploy

    for attempt in range(RETRIES + 1):
        r = deploy("self-tuning", emulator.url, 10.0, place="emulator",
                   log_path=str(tmp_path / f"tcp{attempt}.csv"),
                   backend_kwargs={"settle_time": 0.02, "timeout": 1.0})
        if r.ended_by == "time":
            break
    assert r.ended_by == "time", r
    assert r.wall_s >= 10.0
    assert r.max_abs_theta2 < 0.2
    assert r.device_s > 5.0


@pytest.mark.slow
def test_self_tuning_balances_10_s_over_a_pty(tmp_path: Path) -> None:
    with emulator_process("--pty", "--test-commands", "--seed", "9", "--watchdog-ms", "500") as emu:
        assert emu.url.startswith("/dev/")
        out = tmp_path / "report.json"
        for attempt in range(RETRIES + 1):
            p = subprocess.run(
                [sys.executable, "-m", "agents.deploy", "--agent", "self-tuning", "--port", emu.url,
                 "--seconds", "10", "--place", "emulator", "--settle-time", "0.02", "--timeout", "1",
                 "--log", str(tmp_path / f"pty{attempt}.csv"), "--json", str(out)],
                capture_output=True, text=True, timeout=120,
                env=dict(os.environ, OPENBLAS_NUM_THREADS="1"),
            )
            if p.returncode == 0 and json.loads(out.read_text())["ended_by"] == "time":
                break
        assert p.returncode == 0, p.stdout + p.stderr
        r = json.loads(out.read_text())
    assert "deadline misses" in p.stdout and "device response" in p.stdout
    assert r["ended_by"] == "time" and r["wall_s"] >= 10.0 and r["max_abs_theta2"] < 0.2, r


def test_extension_profile_drives_the_device(emulator: EmulatorProcess, tmp_path: Path) -> None:
    env = _hw_env(emulator.url, tmp_path, obs_mode="sensors")
    try:
        obs, info = env.reset(seed=0, options={"extension": {"profile": "step", "start": 0.1, "end": 0.15, "at": 0.05}})
        assert float(obs[3]) == pytest.approx(0.1, abs=2e-3)
        for _ in range(1000):
            obs, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        assert info["extension_target"] == pytest.approx(0.15)
        # The drive (0.2 m/s, 1 m/s²) needs about 0.45 s for 5 cm; 1000 steps are ≥ 1 s of
        # device time, the step came at 0.05 s.
        assert float(obs[3]) == pytest.approx(0.15, abs=2e-3)
    finally:
        env.close()


# ---------------------------------------------------------------------- --plant (issue 11, item 5)
def _hanging_period(theta2: np.ndarray, dt: float) -> float:
    """Mean period [s] of the swing about the hanging position, from upward zero crossings."""
    x = np.angle(np.exp(1j * (theta2 - math.pi)))
    up = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]
    assert len(up) >= 2, "fewer than two swings"
    return float(np.mean(np.diff(up))) * dt


def test_emulator_plant_file_changes_the_dynamics(tmp_path: Path) -> None:
    from rip_env.backends.sim import SimBackend
    from rip_env.hardware.bridge import HardwareBackend
    from rip_env.params import PlantParams, SensorParams

    fields = {"gravity": 19.62, "pendulum_viscous": 0.0}
    plant = tmp_path / "plant.json"
    plant.write_text(json.dumps(fields))
    x0 = np.array([0.0, 0.0, math.pi - 0.3, 0.0])
    periods = {}
    for name, p in (("nominal", PlantParams()), ("file", PlantParams().replace(**fields))):
        sim = SimBackend(p, SensorParams.ideal(), 1e-3, 1e-3)
        sim.reset(np.random.default_rng(0), x0, 0.0)
        periods[name] = _hanging_period(np.array([sim.step(0.0, 0.0).theta2 for _ in range(2500)]), 1e-3)
    # Twice the gravity: about 1/√2 of the period.
    assert periods["file"] / periods["nominal"] == pytest.approx(2 ** -0.5, rel=0.05)
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "2", "--watchdog-ms", "500",
                          "--plant", str(plant)) as emu:
        with HardwareBackend(1e-3, emu.url, log_path=None, **FAST) as b:
            assert b.limits() == (10.0, 0.6, math.pi)  # HELLO unchanged: same limits
            b.reset(np.random.default_rng(0), x0, 0.0)
            ms = [b.step(0.0, 0.0) for _ in range(2500)]
    t = np.array([m.time for m in ms])
    th2 = np.array([m.theta2 for m in ms])
    # Device time per sample is exact; a skipped sample on a loaded host is interpolated over.
    grid = np.arange(t[0], t[-1], 1e-3)
    measured = _hanging_period(np.interp(grid, t, np.unwrap(th2)), 1e-3)
    assert measured == pytest.approx(periods["file"], rel=0.03)
    assert abs(measured - periods["nominal"]) > 0.2 * periods["nominal"]


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (None, "expected a readable JSON file"),
        ("{not json", "expected JSON, found invalid JSON"),
        ("[1, 2]", "expected a JSON object of PlantParams fields, found list"),
        ('{"gravty": 9.0}', "unknown PlantParams field.*gravty"),
        ('{"stroke": -0.1}', "PlantParams.stroke: expected > 0"),
        ('{"base_mass": "heavy"}', "PlantParams.base_mass: expected a real number"),
        ('{"gravity": NaN}', "PlantParams.gravity: expected a finite number"),
    ],
)
def test_bad_plant_files_are_clear_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | None, match: str
) -> None:
    from rip_env.hardware.emulator import main

    path = tmp_path / "plant.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(SystemExit) as info:
        main(["--plant", str(path), "--seconds", "0"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err


def test_bad_plant_file_exits_2_without_a_traceback(tmp_path: Path) -> None:
    path = tmp_path / "plant.json"
    path.write_text('{"torque_constant": 0}')
    p = subprocess.run([sys.executable, "-m", "rip_env.hardware.emulator", "--plant", str(path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and "PlantParams.torque_constant: expected > 0" in p.stderr


def test_deploy_builds_the_agent_for_its_task(monkeypatch: pytest.MonkeyPatch) -> None:
    # deploy --task swingup must run the pipeline (make_agent's task), not the balance agent
    import agents.registry
    from agents.deploy import deploy

    seen: dict[str, object] = {}

    class _Built(Exception):
        pass

    def fake(name: str, **kwargs: object) -> None:
        seen.update(kwargs, name=name)
        raise _Built

    monkeypatch.setattr(agents.registry, "make_agent", fake)
    with pytest.raises(_Built):
        deploy("self-tuning", "socket://127.0.0.1:9", 1.0, task="swingup")
    assert seen["name"] == "self-tuning" and seen["task"] == "swingup"
