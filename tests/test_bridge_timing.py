"""The bridge's timing against a device on a virtual clock: no wall clock, no flakes.

``HardwareBackend`` talks to its port through ``Transport`` and reads the time with
``time.perf_counter``. Here both are replaced: ``VirtualLink`` is a transport whose far end is
the emulator's firmware logic (``rip_env.hardware.emulator.Device``), ticked once per device
period of a virtual clock, and the clock advances only while the bridge waits in ``read``. So
"how long after the device fell silent did the bridge raise" is exact, whatever the load of
the machine running the test.

- A silent device must raise ``DeviceTimeoutError`` at the configured ``timeout`` after the
  command that went unanswered, not at some multiple of it.
- With a control period spanning several device samples (decimation), the bridge re-sends the
  command between samples, so a control period longer than the device's watchdog does not trip
  it (the real-process version of this is ``test_watchdog_long_period.py``).
"""

from __future__ import annotations

import time
import types
from collections.abc import Iterator

import numpy as np
import pytest

from rip_env.hardware import bridge as bridge_module
from rip_env.hardware import protocol as P
from rip_env.hardware.bridge import HardwareBackend
from rip_env.hardware.emulator import Device, DeviceConfig
from rip_env.hardware.errors import DeviceTimeoutError, WatchdogTrippedError
from rip_env.hardware.framing import StreamDecoder, encode_frame

UPRIGHT = np.array([0.0, 0.0, 0.02, 0.0])
POLL_COST = 5e-6
"""Virtual seconds one read takes even with a zero timeout."""


class VirtualClock:
    """Seconds of virtual time; only ``VirtualLink.read`` advances it."""

    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        return self.now


class VirtualLink:
    """A ``Transport`` look-alike whose far end is an emulated ``Device`` on ``clock``.

    ``silent``: the device keeps running but nothing it sends reaches the host.
    """

    def __init__(self, clock: VirtualClock, config: DeviceConfig) -> None:
        self.clock = clock
        self.device = Device(config)
        self.period = config.period
        self.next_tick = clock.now + self.period
        self.silent = False
        self.is_open = True
        self.commands: list[tuple[float, P.Command]] = []
        """(virtual time, command) of every command the device received."""
        self._rx = StreamDecoder()
        self._out = bytearray()

    def discard_input(self) -> None:
        self._out.clear()

    def write(self, data: bytes) -> None:
        for payload in self._rx.feed(data):
            frame = P.parse(payload)
            if isinstance(frame, P.Command):
                self.commands.append((self.clock.now, frame))
            self.device.handle(payload, self.clock.now)

    def _collect(self) -> None:
        for payload in self.device.outbox:
            if not self.silent:
                self._out += encode_frame(payload)
        self.device.outbox.clear()

    def read(self, timeout: float) -> bytes:
        # A poll (timeout 0) costs real time too: without that, a host that polls around the
        # due frame (the bridge's spin) would spin forever on a clock that never moves.
        deadline = self.clock.now + max(timeout, POLL_COST)
        while True:
            self._collect()
            if self._out:
                data = bytes(self._out)
                self._out.clear()
                return data
            if self.next_tick > deadline:
                self.clock.now = deadline
                return b""
            self.clock.now = self.next_tick
            self.next_tick += self.period
            telemetry = self.device.tick()
            self.device.sent(self.clock.now)
            if not self.silent:
                self._out += encode_frame(telemetry)

    def close(self) -> None:
        self.is_open = False


@pytest.fixture()
def virtual(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[VirtualClock, list[VirtualLink]]]:
    """Patch the bridge module's ``Transport`` and clock; yields (clock, links opened)."""
    clock = VirtualClock()
    links: list[VirtualLink] = []
    config = {"watchdog_timeout": 0.02}

    def transport(url: str, baudrate: int = 0, write_timeout: float = 0.0) -> VirtualLink:
        link = VirtualLink(clock, DeviceConfig(seed=1, test_commands=True, **config))
        links.append(link)
        return link

    fake_time = types.SimpleNamespace(perf_counter=clock.perf_counter, strftime=time.strftime)
    monkeypatch.setattr(bridge_module, "Transport", transport)
    monkeypatch.setattr(bridge_module, "time", fake_time)
    yield clock, links


def _backend(control_dt: float, timeout: float) -> HardwareBackend:
    b = HardwareBackend(control_dt, "virtual://device", place="emulator", settle_time=0.02,
                        timeout=timeout, log_path=None)
    b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
    return b


@pytest.mark.parametrize("control_dt", [1e-3, 3e-3])
@pytest.mark.parametrize("timeout", [0.05, 0.5])
def test_silent_device_raises_at_the_configured_timeout(
    virtual: tuple[VirtualClock, list[VirtualLink]], control_dt: float, timeout: float
) -> None:
    clock, links = virtual
    b = _backend(control_dt, timeout)
    try:
        for _ in range(20):
            b.step(0.0, 0.0)
        link = links[-1]
        link.silent = True
        silent_since = clock.now
        with pytest.raises(DeviceTimeoutError, match=f"expected telemetry within {timeout} s"):
            for _ in range(100_000):
                b.step(0.0, 0.0)
        elapsed = clock.now - silent_since
        # The deadline counts from the unanswered command, sent at once after the last sample;
        # a decimated step adds the samples it waits for anyway.
        expected = timeout + (round(control_dt / 1e-3) - 1) * 1e-3
        assert expected - 1e-9 <= elapsed <= expected + 0.3 * timeout, (
            f"raised {elapsed:.4f} s after silence, configured timeout {timeout} s"
        )
        assert b.counters.timeouts == 1
        # on the way out the motor was commanded off
        last = link.commands[-1][1]
        assert last.mode == P.Mode.DISABLE and last.current == 0.0
    finally:
        b.close()


@pytest.mark.parametrize("control_dt", [0.03, 0.05])
def test_control_period_longer_than_the_watchdog_keeps_it_fed(
    virtual: tuple[VirtualClock, list[VirtualLink]], control_dt: float
) -> None:
    clock, links = virtual
    b = _backend(control_dt, 0.05)
    try:
        assert b.hello is not None and b.hello.watchdog_timeout == pytest.approx(0.02)
        assert b.decimation == round(control_dt / 1e-3)
        t0 = clock.now
        for _ in range(20):
            m = b.step(0.5, 0.0)
            assert not m.flags & P.Flag.WATCHDOG
        assert clock.now - t0 == pytest.approx(20 * control_dt, abs=2e-3)
        # the device heard a command at every one of its samples (no gap near 20 ms)
        times = [t for t, c in links[-1].commands if t >= t0]
        assert max(np.diff(times)) <= 1.5e-3
    finally:
        b.close()


def test_virtual_device_does_trip_when_commands_stop(
    virtual: tuple[VirtualClock, list[VirtualLink]]
) -> None:
    # The fake is faithful: the device's 20 ms watchdog is live in virtual time.
    clock, links = virtual
    b = _backend(1e-3, 0.05)
    try:
        b.step(0.5, 0.0)
        link = links[-1]
        link.write = lambda data: None  # type: ignore[method-assign]  (commands lost on the way)
        with pytest.raises(WatchdogTrippedError):
            for _ in range(100):
                b.step(0.5, 0.0)
        assert b.counters.safety_faults == 1
    finally:
        b.close()


class _Hang(Exception):
    """The bridge kept reading long past its deadline."""


@pytest.mark.parametrize("babble", ["line-noise", "stale-frame"])
def test_babbling_device_without_new_telemetry_raises_at_the_timeout(
    virtual: tuple[VirtualClock, list[VirtualLink]], babble: str
) -> None:
    clock, links = virtual
    b = _backend(1e-3, 0.05)
    try:
        link = links[-1]
        delivered: list[bytes] = []
        real_read = link.read

        def recording_read(timeout: float) -> bytes:
            data = real_read(timeout)
            delivered.append(data)
            return data

        link.read = recording_read  # type: ignore[method-assign]
        for _ in range(10):
            b.step(0.0, 0.0)
        # the last telemetry frame the host received: from now on only its duplicate arrives
        frames = [f for f in StreamDecoder().feed(b"".join(delivered)) if type(P.parse(f)) is P.Telemetry]
        stale = encode_frame(frames[-1])
        reads = 0

        def read(timeout: float) -> bytes:
            nonlocal reads
            reads += 1
            if reads > 10_000:
                raise _Hang(f"{reads} reads over {clock.now - t0:.3f} s, timeout {b.timeout} s")
            clock.now += 1e-4  # bytes keep arriving every 0.1 ms
            return b"\x55" if babble == "line-noise" else stale

        link.read = read  # type: ignore[method-assign]
        t0 = clock.now
        with pytest.raises(DeviceTimeoutError):
            b.step(0.0, 0.0)
        assert clock.now - t0 <= b.timeout + 0.3 * b.timeout
    finally:
        b.close()
