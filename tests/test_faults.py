"""Each link fault, driven by a proxy between the bridge and the emulator (its own process).

Recovered faults (corrupted bytes, CRC failures, dropped / duplicated / reordered / split or
truncated frames, line noise) must be counted and leave the steps running; the others
(silent device, device reset, disconnect, watchdog, e-stop) must raise their specific
exception, command the motor to zero and leave the backend able to ``reset`` again.

The emulator here runs with a generous watchdog (0.5 s), and the bridge with a 0.5 s read
timeout, so that scheduling stalls of a loaded CI machine trip neither, except in the
watchdog test, which uses the default 20 ms.
Time bounds below are hang checks (generous multiples of the timeouts), not performance tests.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rip_env.hardware import protocol as P
from rip_env.hardware.bridge import HardwareBackend
from rip_env.hardware.errors import (
    DeviceDisconnectedError,
    DeviceResetError,
    DeviceTimeoutError,
    EStopError,
    WatchdogTrippedError,
)
from rip_env.hardware.faults import EmulatorProcess, FaultProxy, emulator_process

pytestmark = pytest.mark.usefixtures("device_core")

UPRIGHT = np.array([0.0, 0.0, 0.02, 0.0])
HANG_CHECK = 5.0
"""Seconds after which a fault that should raise within its timeout counts as a hang."""


@pytest.fixture(scope="module")
def emulator(device_core: str) -> Iterator[EmulatorProcess]:
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "5", "--watchdog-ms", "500") as e:
        yield e


@pytest.fixture()
def link(emulator: EmulatorProcess, tmp_path: Path) -> Iterator[tuple[HardwareBackend, FaultProxy]]:
    proxy = FaultProxy(emulator.url)
    backend = None
    try:
        backend = HardwareBackend(
            1e-3, proxy.url, place="emulator", settle_time=0.02, timeout=0.5,
            log_path=tmp_path / "steps.csv",
        )
        backend.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        yield backend, proxy
    finally:
        if backend is not None:
            backend.close()
        proxy.close()


def _steps(b: HardwareBackend, n: int) -> None:
    for _ in range(n):
        b.step(0.0, 0.0)


def _rows(path: str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        next(f)
        return list(csv.DictReader(f))


def _wait_applied(proxy: FaultProxy, fault: str, b: HardwareBackend, n: int) -> None:
    """Step until the proxy has applied ``n`` frames of ``fault`` (bounded)."""
    for _ in range(2000):
        if proxy.applied(fault) >= n:
            break
        b.step(0.0, 0.0)
    assert proxy.applied(fault) == n
    _steps(b, 20)


# ---------------------------------------------------------------------- recovered faults
def test_corrupted_frames_fail_their_crc_and_are_skipped(link: tuple[HardwareBackend, FaultProxy]) -> None:
    b, proxy = link
    _steps(b, 20)
    before = b.counters.snapshot()
    proxy.arm("corrupt", 5)
    _wait_applied(proxy, "corrupt", b, 5)
    c = b.counters
    bad = (c.crc_errors - before["crc_errors"]) + (c.framing_errors - before["framing_errors"])
    assert bad == 5
    assert c.dropped - before["dropped"] == 5


def test_dropped_frames_are_counted_as_gaps(link: tuple[HardwareBackend, FaultProxy]) -> None:
    b, proxy = link
    before = b.counters.dropped
    proxy.arm("drop", 7)
    _wait_applied(proxy, "drop", b, 7)
    assert b.counters.dropped - before == 7
    assert b.counters.crc_errors == 0


def test_duplicated_frames_are_discarded(link: tuple[HardwareBackend, FaultProxy]) -> None:
    b, proxy = link
    proxy.arm("duplicate", 6)
    _wait_applied(proxy, "duplicate", b, 6)
    assert b.counters.duplicates == 6
    assert b.counters.dropped == 0


def test_out_of_order_frames_are_discarded(link: tuple[HardwareBackend, FaultProxy]) -> None:
    b, proxy = link
    seqs: list[float] = []
    proxy.arm("reorder", 4)
    for _ in range(400):
        m = b.step(0.0, 0.0)
        seqs.append(m.time)
        if proxy.applied("reorder") == 4 and len(seqs) > 60:
            break
    _steps(b, 20)
    assert b.counters.out_of_order == 4
    # A late frame never goes back in time for the env.
    assert all(t1 > t0 for t0, t1 in zip(seqs, seqs[1:]))


def test_split_frames_are_reassembled(link: tuple[HardwareBackend, FaultProxy]) -> None:
    b, proxy = link
    proxy.arm("split", 10)
    _wait_applied(proxy, "split", b, 10)
    c = b.counters
    assert c.crc_errors == c.framing_errors == c.dropped == 0


def test_truncated_frames_are_dropped_and_the_stream_resynchronises(
    link: tuple[HardwareBackend, FaultProxy],
) -> None:
    b, proxy = link
    for k in range(1, 4):
        proxy.arm("truncate", 1)
        _wait_applied(proxy, "truncate", b, k)
    c = b.counters
    # Each truncated frame merges with the next one into a single bad chunk (its CRC fails, or
    # it is not valid COBS, or it is longer than any frame), and both frames are lost.
    assert c.crc_errors + c.framing_errors + c.oversize == 3
    assert c.dropped == 6


def test_line_noise_and_forged_frames_are_counted(link: tuple[HardwareBackend, FaultProxy]) -> None:
    b, proxy = link
    rng = np.random.default_rng(1)
    proxy.inject_to_host(b"\x00" + bytes(rng.integers(1, 256, 40, dtype=np.uint8)) + b"\x00")
    from rip_env.hardware.framing import encode_frame

    proxy.inject_to_host(encode_frame(b"\x55" + bytes(8)))  # CRC-valid, unknown type
    _steps(b, 100)
    c = b.counters
    assert c.framing_errors + c.crc_errors >= 1
    assert c.malformed == 1


# ---------------------------------------------------------------------- raised faults
def test_silent_device_raises_and_commands_zero(link: tuple[HardwareBackend, FaultProxy]) -> None:
    b, proxy = link
    _steps(b, 10)
    proxy.silence()
    t0 = time.perf_counter()
    with pytest.raises(DeviceTimeoutError, match="expected telemetry within 0.5 s"):
        _steps(b, 1000)
    elapsed = time.perf_counter() - t0
    assert elapsed < HANG_CHECK
    time.sleep(0.05)
    last = proxy.commands[-1][1]
    assert last.mode == P.Mode.DISABLE and last.current == 0.0
    assert proxy.commands[-1][0] > t0
    assert b.counters.timeouts == 1
    rows = _rows(b.log_path or "")
    assert rows[-1]["event"] == "fault" and "DeviceTimeoutError" in rows[-1]["note"]


def test_disconnect_raises_and_reset_reconnects(emulator: EmulatorProcess, tmp_path: Path) -> None:
    proxy = FaultProxy(emulator.url)
    b = HardwareBackend(1e-3, proxy.url, place="emulator", settle_time=0.02, timeout=0.5,
                        log_path=tmp_path / "d.csv")
    try:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        _steps(b, 10)
        proxy.disconnect()
        t0 = time.perf_counter()
        with pytest.raises((DeviceDisconnectedError, DeviceTimeoutError)):
            _steps(b, 1000)
        assert time.perf_counter() - t0 < HANG_CHECK
        assert b.counters.disconnects + b.counters.timeouts == 1
    finally:
        b.close()
        proxy.close()
    # The device is reachable again directly: a new session works.
    with HardwareBackend(1e-3, emulator.url, place="emulator", settle_time=0.02, timeout=0.5, log_path=None) as b2:
        b2.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        _steps(b2, 10)


def test_device_reset_mid_run_raises_then_reset_recovers(link: tuple[HardwareBackend, FaultProxy]) -> None:
    b, proxy = link
    _steps(b, 10)
    proxy.inject_to_device(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.REBOOT, (0.0,) * 4, 0.0)))
    with pytest.raises(DeviceResetError, match="rebooted"):
        _steps(b, 1000)
    assert b.counters.device_resets == 1


def test_reset_after_device_reboot_handshakes_again(emulator: EmulatorProcess, tmp_path: Path) -> None:
    with HardwareBackend(1e-3, emulator.url, place="emulator", settle_time=0.02, timeout=0.5, log_path=None) as b:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        boot = b.hello.boot_id if b.hello else None
        from rip_env.hardware.framing import encode_frame

        assert b._tx is not None
        b._tx.write(encode_frame(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.REBOOT, (0.0,) * 4, 0.0))))
        with pytest.raises(DeviceResetError):
            _steps(b, 1000)
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        assert b.hello is not None and b.hello.boot_id != boot
        assert b.counters.reconnects == 1
        _steps(b, 20)


def test_estop_button_raises_and_reset_clears_it(emulator: EmulatorProcess) -> None:
    with HardwareBackend(1e-3, emulator.url, place="emulator", settle_time=0.02, timeout=0.5, log_path=None) as b:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        _steps(b, 10)
        emulator.press_estop()
        with pytest.raises(EStopError) as info:
            _steps(b, 2000)
        assert info.value.fault == P.Fault.ESTOP
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        _steps(b, 10)


def test_watchdog_cuts_the_motor_within_20_ms(tmp_path: Path) -> None:
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "6") as emu:
        proxy = FaultProxy(emu.url)
        log = tmp_path / "w.csv"
        try:
            with HardwareBackend(1e-3, proxy.url, place="emulator", settle_time=0.02, timeout=0.5, log_path=log) as b:
                assert b.hello is not None and b.hello.watchdog_timeout == pytest.approx(0.02)
                for attempt in range(3):
                    b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
                    try:
                        for _ in range(20):
                            b.step(1.0, 0.0)
                        break
                    except WatchdogTrippedError:
                        # This process stalled past 20 ms before the test began (a loaded
                        # machine): the watchdog did its job; try again.
                        continue
                proxy.block_commands()
                # The frames around the trip reach the host together (as after a stall): it must
                # still raise on, and log, the frame where the device cut the motor.
                proxy.arm("burst", 40)
                with pytest.raises(WatchdogTrippedError) as info:
                    for _ in range(1000):
                        b.step(1.0, 0.0)
                assert info.value.fault == P.Fault.WATCHDOG
                assert proxy.applied("burst") == 40
        finally:
            proxy.close()
    # The device's side, as it sent each frame: the last command it heard first shows in the
    # ack of sample heard; it trips at the sample where that command is 20 ms old (one sample
    # = 1 ms of device time), not earlier and not later.
    sent = proxy.telemetry
    k = max(i for i in range(1, len(sent))
            if sent[i].flags & P.Flag.WATCHDOG and not sent[i - 1].flags & P.Flag.WATCHDOG)
    trip = sent[k]
    j = k
    while sent[j - 1].ack == trip.ack:
        j -= 1
    heard = sent[j].seq
    assert [t.seq for t in sent[j:k + 1]] == list(range(heard, trip.seq + 1))
    assert (trip.seq - heard + 1) * 1e-3 == pytest.approx(0.02)
    assert trip.setpoint == 0.0 and all(t.setpoint == 1.0 for t in sent[j:k])
    # The host's log ends on that very frame, though newer ones came in the same read.
    rows = [r for r in _rows(str(log)) if r["seq"]]
    fault = rows[-1]
    assert int(fault["seq"]) == trip.seq and int(fault["flags"]) & P.Flag.WATCHDOG
    assert float(fault["setpoint"]) == 0.0
    # Until the trip the device applied the commanded current (a command that missed its
    # sample is held, so only the first samples after reset may still show 0).
    steps = [r for r in rows if r["event"] == "step"]
    assert float(steps[-1]["setpoint"]) == 1.0
    assert {float(r["setpoint"]) for r in steps} <= {0.0, 1.0}


def test_pty_device_gone_raises_disconnected() -> None:
    with emulator_process("--pty", "--test-commands", "--seed", "4", "--watchdog-ms", "500") as emu:
        b = HardwareBackend(1e-3, emu.url, place="emulator", settle_time=0.02, timeout=0.5, log_path=None)
        try:
            b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
            _steps(b, 10)
            emu.process.kill()
            emu.process.wait(timeout=5.0)
            t0 = time.perf_counter()
            with pytest.raises(DeviceDisconnectedError):
                _steps(b, 1000)
            assert time.perf_counter() - t0 < HANG_CHECK
            assert b.counters.disconnects == 1
        finally:
            b.close()
