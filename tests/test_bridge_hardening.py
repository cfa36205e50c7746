"""Bridge hardening (issue 12, items 1-9): each defect found by a skeptical review, driven
against the emulated firmware sample by sample (``Device``), against the firmware in a thread
in lockstep with the host (``ScriptedDevice``: deterministic, no clock), or against the
emulator process where the defect lives in the process (exclusive pty, busy TCP client).

The e-stop, seq-wrap, limits and non-finite tests need no real time; the process tests use a
generous watchdog so that a loaded machine does not trip it. Time bounds are hang checks.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rip_env
from rip_env.errors import InvalidOptionError
from rip_env.hardware import protocol as P
from rip_env.hardware.bridge import HardwareBackend
from rip_env.hardware.emulator import Device, DeviceConfig
from rip_env.hardware.errors import (
    DeviceBusyError,
    DeviceResetError,
    EStopError,
    HandshakeError,
)
from rip_env.hardware.faults import EmulatorProcess, ScriptedDevice, emulator_process, make_device
from rip_env.params import PlantParams

pytestmark = pytest.mark.usefixtures("device_core")

UPRIGHT = np.array([0.0, 0.0, 0.02, 0.0])
FAST: dict[str, Any] = {"place": "emulator", "settle_time": 0.005, "timeout": 1.0}
M32 = 2**32


def _device(**kw: Any) -> Device:
    return make_device(DeviceConfig(seed=3, test_commands=True, **kw))


def _tick(dev: Device) -> P.Telemetry:
    t = P.parse(dev.tick())
    assert isinstance(t, P.Telemetry)
    return t


def _cmd_payload(seq: int, answers: int, current: float, extension: float, mode: int) -> bytes:
    return P.pack_command(P.Command(seq, answers, current, extension, mode))


@pytest.fixture()
def scripted() -> Iterator[ScriptedDevice]:
    with ScriptedDevice() as d:
        yield d
        assert d.error is None


def _backend(d: ScriptedDevice, tmp_path: Path | None = None, **kw: Any) -> HardwareBackend:
    log = tmp_path / "steps.csv" if tmp_path is not None else None
    return HardwareBackend(1e-3, d.url, log_path=log, **{**FAST, **kw})


def _rows(path: str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        next(f)
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------- 1. device: non-finite
@pytest.mark.parametrize("mode", [P.Mode.DISABLE, P.Mode.ENABLE])
@pytest.mark.parametrize("field", ["current", "extension"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_device_refuses_a_non_finite_command(mode: int, field: str, value: float) -> None:
    dev = _device()
    dev.handle(_cmd_payload(1, 0, 1.5, 0.1, P.Mode.ENABLE), 0.0)
    before = _tick(dev)
    assert before.setpoint == 1.5
    c = {"current": 1.5, "extension": 0.1, field: value}
    dev.handle(_cmd_payload(2, dev.seq - 1, c["current"], c["extension"], mode), 0.0)
    t = _tick(dev)  # crashed the emulator before the fix (NaN reached the plant)
    assert t.flags & P.Flag.RX_ERROR and t.rx_errors == 1 and dev.non_finite == 1
    # Refused whole: the previous command holds, as after a corrupt frame.
    assert t.ack == 1 and t.setpoint == 1.5 and t.flags & P.Flag.ENABLED
    assert math.isfinite(t.current) and math.isfinite(t.extension)


@pytest.mark.parametrize("index", range(5))
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_device_refuses_a_non_finite_place(index: int, value: float) -> None:
    dev = _device()
    fields = [0.0, 0.0, 0.02, 0.0, 0.1]
    fields[index] = value
    dev.handle(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.PLACE, tuple(fields[:4]), fields[4])), 0.0)
    t = _tick(dev)
    assert dev.held is None and not t.flags & P.Flag.HELD
    assert t.rx_errors == 1 and dev.non_finite == 1


def test_device_refuses_a_place_no_hand_could_do() -> None:
    dev = _device()
    dev.handle(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.PLACE, (0.0, 1e300, 0.0, 0.0), 0.0)), 0.0)
    t = _tick(dev)  # 1e300 rad/s made the plant overflow before
    assert dev.held is None and t.rx_errors == 1 and dev.non_finite == 0
    for _ in range(5):
        assert math.isfinite(_tick(dev).current)


# ---------------------------------------------------------------------- 2. host: non-finite telemetry
@pytest.mark.parametrize("field", ["current", "extension", "setpoint"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_bridge_drops_non_finite_telemetry_and_takes_the_valid_frame(field: str, value: float) -> None:
    bad_seq: list[int] = []

    def hook(t: P.Telemetry) -> list[P.Telemetry] | None:
        if bad_seq and t.seq == bad_seq[0]:
            return [t._replace(**{field: value}), t]
        return None

    with ScriptedDevice(telemetry=hook) as d:
        with _backend(d) as b:
            b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
            for _ in range(5):
                b.step(0.0, 0.0)
            bad_seq.append(d.device.seq)
            m = b.step(0.0, 0.0)
            good = d.sent[-1]
            assert good.seq == bad_seq[0]
            # Before the fix the NaN copy was the measurement and the good frame a duplicate.
            assert m.current == good.current and m.extension == good.extension
            c = b.counters
            assert c.non_finite == 1 and c.duplicates == 0 and c.malformed == 0
            assert b.extra_info()["link"]["non_finite"] == 1
            b.step(0.0, 0.0)
        assert d.error is None


# ---------------------------------------------------------------------- 3. HELLO limits
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("current_limit", math.inf), ("arm_travel", math.inf), ("stroke", math.inf),
        ("current_limit", math.nan), ("stroke", -1.0),
        ("watchdog_timeout", math.nan), ("watchdog_timeout", math.inf),
        ("watchdog_timeout", 0.0), ("watchdog_timeout", -1.0),
        ("sample_rate", math.inf), ("sample_rate", math.nan), ("sample_rate", 0.0), ("sample_rate", 1e9),
    ],
)
def test_hello_limits_must_be_finite_and_in_range(field: str, value: float) -> None:
    with ScriptedDevice(hello=lambda h: h._replace(**{field: value})) as d:
        t0 = time.perf_counter()
        with pytest.raises(HandshakeError, match=field):
            _backend(d, handshake_timeout=5.0)
        assert time.perf_counter() - t0 < 4.0  # refused at the HELLO, not by the timeout
        assert d.error is None
    # The refused port was closed: the next host gets the (now sane) device.
    with ScriptedDevice() as d2, _backend(d2) as b:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)


def test_refused_hello_closes_the_port() -> None:
    hellos = iter([lambda h: h._replace(sample_rate=math.inf)])

    def once(h: P.Hello) -> P.Hello:
        f = next(hellos, None)
        return f(h) if f is not None else h

    with ScriptedDevice(hello=once) as d:
        with pytest.raises(HandshakeError):
            _backend(d, handshake_timeout=2.0)
        # The device serves one connection at a time: a second host is served only if the
        # first connection was closed (before the fix an OverflowError left it open).
        with _backend(d, handshake_timeout=2.0) as b:
            b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        assert d.sessions == 2


def test_hello_limits_must_not_change_on_reconnect(tmp_path: Path) -> None:
    boot = {"n": 0}

    def hello(h: P.Hello) -> P.Hello:
        boot["n"] += 1
        return h if boot["n"] == 1 else h._replace(stroke=0.3)

    with ScriptedDevice(hello=hello) as d, _backend(d) as b:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        d.telemetry_hook = lambda t: [t._replace(boot=t.boot ^ 1)]
        with pytest.raises(DeviceResetError):
            b.step(0.0, 0.0)
        d.telemetry_hook = None
        with pytest.raises(HandshakeError, match="unchanged"):
            b.reset(np.random.default_rng(0), UPRIGHT, 0.0)


# ---------------------------------------------------------------------- 4. exclusive serial ports
def test_a_second_host_on_the_same_pty_is_refused() -> None:
    with emulator_process("--pty", "--test-commands", "--seed", "4", "--watchdog-ms", "500") as emu:
        with HardwareBackend(1e-3, emu.url, log_path=None, **FAST) as b:
            b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
            with pytest.raises(DeviceBusyError, match="locked"):
                HardwareBackend(1e-3, emu.url, log_path=None, **FAST)
            for _ in range(20):
                b.step(0.0, 0.0)  # the first session was not taken over
            assert b.counters.safety_faults == 0


# ---------------------------------------------------------------------- 5. device limits drive the env
def test_device_limits_drive_the_hardware_envs_spaces_clamp_and_termination() -> None:
    small = PlantParams(arm_travel=1.0, current_max=4.0, stroke=0.3)
    with ScriptedDevice(make_device(DeviceConfig(test_commands=True, seed=0), small)) as d:
        # Hanging: only the arm travel ends the episode.
        env = gym.make(rip_env.ENV_ID, backend="hardware", port=d.url, log_path=None,
                       obs_mode="sensors", task="hanging", **FAST)
        try:
            u = env.unwrapped
            assert env.action_space.high[0] == 4.0 and env.action_space.low[0] == -4.0
            assert env.observation_space.high[0] == pytest.approx(1.0 + math.pi)
            assert env.observation_space.high[3] == pytest.approx(0.3 + 0.5e-4)
            assert u.params.arm_travel == 1.0 and u.params.current_max == 4.0
            env.reset(seed=0)  # raised "reset options: ..." with no options before
            for k in range(5000):
                obs, _, terminated, _, _ = env.step(np.array([9.0], dtype=np.float32))
                assert u._u == 4.0  # the env's clamp is the device's
                if terminated:
                    break
            assert terminated and 1.0 < abs(float(obs[0])) < math.pi
            assert d.commands[-1].current == 4.0
        finally:
            env.close()


def test_backends_report_their_limits_through_the_interface() -> None:
    from rip_env.backends.base import Limits
    from rip_env.backends.sim import SimBackend

    p = PlantParams(arm_travel=2.0)
    sim = SimBackend(p, rip_env.params.SensorParams(), 1e-3, 1e-3)
    assert sim.limits() == Limits(p.current_max, p.stroke, 2.0)
    assert sim.plant_overrides and sim.extra_info() == {}
    env = gym.make(rip_env.ENV_ID, params=p)
    assert env.unwrapped.params is p  # the sim backend agrees: nothing replaced
    assert env.observation_space.high[0] == pytest.approx(2.0 + math.pi)


# ---------------------------------------------------------------------- 6. fast, safe close
def test_close_on_a_socket_url_does_not_sleep_and_disables_first(
    scripted: ScriptedDevice, monkeypatch: pytest.MonkeyPatch
) -> None:
    import serial.urlhandler.protocol_socket as ps

    slept: list[float] = []
    monkeypatch.setattr(ps.time, "sleep", lambda s: slept.append(s))
    b = _backend(scripted)
    b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
    b.step(1.0, 0.0)
    # A fault: the device reboots (new boot id) -> the port is closed by the fault path.
    scripted.telemetry_hook = lambda t: [t._replace(boot=t.boot ^ 1)]
    with pytest.raises(DeviceResetError):
        b.step(1.0, 0.0)
    assert b._tx is None
    scripted.telemetry_hook = None
    b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
    b.close()
    # pyserial's socket close sleeps 0.3 s on every close: before the fix, one per close.
    assert slept == []
    deadline = time.monotonic() + 5.0
    while scripted.sessions < 2 or scripted.commands[-1].mode != P.Mode.DISABLE:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert scripted.commands[-1].current == 0.0


# ---------------------------------------------------------------------- 7. sequence wrap
def test_seq_diff_is_modular() -> None:
    assert P.seq_diff(0, M32 - 1) == 1
    assert P.seq_diff(M32 - 1, 0) == -1
    assert P.seq_diff(3, M32 - 5) == 8
    assert P.seq_diff(5, 5) == 0
    assert P.seq_diff(M32 + 7, 7) == 0


@pytest.mark.parametrize("control_dt", [1e-3, 2e-3])
@pytest.mark.parametrize("wrap_in", ["reset", "steps"])
def test_bridge_runs_through_the_telemetry_seq_wrap(control_dt: float, wrap_in: str) -> None:
    # How many samples the reset procedure takes (deterministic in lockstep).
    with ScriptedDevice() as d0, _backend(d0) as b0:
        b0.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        reset_samples = d0.device.seq
    dev = make_device(DeviceConfig(test_commands=True, seed=0))
    start = M32 - 5 if wrap_in == "reset" else M32 - 5 - reset_samples
    dev.seq = start
    with ScriptedDevice(dev) as d, HardwareBackend(control_dt, d.url, log_path=None, **FAST) as b:
        # Command numbers wrap too (one command per sample in lockstep; the handshake starts
        # the device's count of this session afresh).
        b._cmd_seq = start - 1
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        if wrap_in == "steps":
            assert b._last is not None and b._last.seq == M32 - 6
        times = [b.step(0.0, 0.0).time for _ in range(20)]
        assert d.device.seq > M32 and d.sent[-1].seq < 100  # past 2**32: wrapped on the wire
        assert np.allclose(np.diff(times), control_dt)
        c = b.counters
        assert c.dropped == c.out_of_order == c.duplicates == c.timeouts == c.late_commands == 0
        assert len(b.rtt_us) == 20  # every command acknowledged across the wrap
    assert d.error is None


def test_device_accepts_commands_across_the_seq_wrap() -> None:
    dev = _device()
    dev.seq = M32 - 2
    late = []
    for k, seq in enumerate([M32 - 2, M32 - 1, 0, 1, 2]):
        dev.handle(_cmd_payload(seq, (dev.seq - 1) & 0xFFFFFFFF, float(k), 0.0, P.Mode.ENABLE), 0.0)
        t = _tick(dev)
        assert t.setpoint == float(k) and t.ack == seq
        late.append(bool(t.flags & P.Flag.COMMAND_LATE))
    assert not any(late) and dev.late_commands == 0


# ---------------------------------------------------------------------- 8. e-stop as a fault
def test_estop_is_a_fault_with_its_exception_log_row_and_flush(scripted: ScriptedDevice, tmp_path: Path) -> None:
    b = _backend(scripted, tmp_path)
    try:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        for _ in range(5):
            b.step(0.5, 0.0)
        b.estop()
        # Flushed: the row is in the file while the backend is still open.
        rows = _rows(str(tmp_path / "steps.csv"))
        assert rows[-1]["event"] == "fault" and "EStopError" in rows[-1]["note"]
        modes = [c.mode for c in scripted.commands[-2:]]
        assert modes == [P.Mode.ESTOP, P.Mode.DISABLE]
        with pytest.raises(EStopError) as info:  # was BridgeClosedError("...reset() first")
            b.step(0.5, 0.0)
        assert info.value.fault == P.Fault.ESTOP
        assert b.counters.safety_faults == 1
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        b.step(0.5, 0.0)
    finally:
        b.close()


# ---------------------------------------------------------------------- 9. a second TCP client
@pytest.fixture(scope="module")
def emulator(device_core: str) -> Iterator[EmulatorProcess]:
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "5", "--watchdog-ms", "500") as e:
        yield e


def test_a_second_tcp_client_is_told_the_device_is_busy(emulator: EmulatorProcess) -> None:
    with HardwareBackend(1e-3, emulator.url, log_path=None, **FAST) as b:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        t0 = time.perf_counter()
        # Before the fix: HandshakeError after the whole handshake timeout.
        with pytest.raises(DeviceBusyError, match="already serves another host"):
            HardwareBackend(1e-3, emulator.url, log_path=None, handshake_timeout=5.0, **FAST)
        assert time.perf_counter() - t0 < 4.0
        for _ in range(20):
            b.step(0.0, 0.0)
    with HardwareBackend(1e-3, emulator.url, log_path=None, **FAST) as b2:
        b2.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        b2.step(0.0, 0.0)


# ---------------------------------------------------------------------- options
@pytest.mark.parametrize("spin", [-1e-4, math.nan, math.inf, "0.1", True])
def test_spin_is_validated(scripted: ScriptedDevice, spin: object) -> None:
    with pytest.raises(InvalidOptionError, match="spin"):
        _backend(scripted, spin=spin)


def test_the_wait_polls_only_around_the_due_frame(scripted: ScriptedDevice, monkeypatch: pytest.MonkeyPatch) -> None:
    b = _backend(scripted, spin=2e-4)
    try:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        assert b._tx is not None and b.hello is not None
        timeouts: list[float] = []
        read = b._tx.read
        monkeypatch.setattr(b._tx, "read", lambda t: (timeouts.append(t), read(t))[1])
        # In lockstep the next frame comes right after our command, before it is due (1 ms of
        # device time later): the wait starts with a sleep, not a poll. (Whether the frame beats
        # the poll window, 0.8 ms later, depends on the machine's load: not asserted.)
        b.step(0.0, 0.0)
        assert timeouts and timeouts[0] > 0.0
        last = b._last
        assert last is not None
        assert b._due == pytest.approx(b._offset + last.time_us * 1e-6 + 1e-3)
        # Due soon (a wide margin, so that a loaded machine cannot carry us past the window):
        # the wait polls (timeout 0) instead of sleeping.
        b.spin = 0.05
        b._due = time.perf_counter() + 0.01
        timeouts.clear()
        b.step(0.0, 0.0)
        assert timeouts[0] == 0.0
    finally:
        b.close()
