"""``HardwareBackend``: the env's backend for a device on a serial port, pty or TCP socket.

``gym.make("RotaryPendulumExtensible-v0", backend="hardware", port=URL, **options)`` builds one
(``rip_env.env``); options are the keyword arguments of ``HardwareBackend`` after ``port``.

Per step the bridge clamps the command, sends it (answering the telemetry frame it last
returned) and returns the next telemetry sample; the device is the clock, so ``step`` blocks
until that sample arrives. Faults are detected, counted in ``counters`` (and in the env's
``info["link"]``), and either recovered or raised as a ``rip_env.hardware.errors`` exception
within ``timeout`` (table in ``docs/hardware.md``). Whatever ends a step or reset abnormally
(an exception, KeyboardInterrupt) first commands zero current and DISABLE, writes a ``fault``
row to the step log, flushes it and closes the port; the next ``reset()`` reopens the port and
handshakes again. ``close()`` does the same without the fault row. ``estop()`` is such a fault
too: it commands the device's e-stop, writes the fault row, flushes and closes, and the next
``step`` raises ``EStopError`` until ``reset()``.

Everything the device sends is checked before use: a frame with a NaN or infinite float field
is dropped and counted (``non_finite``); the HELLO's limits must be finite and positive, its
sample rate and watchdog timeout in range, and the same after a reconnect as at construction
(the env's spaces were built on them). Sequence numbers are compared modulo 2³² (they wrap after
49.7 days at 1 kHz).

Waiting for telemetry (``spin``): the bridge sleeps in ``select`` until ``spin`` before the next
frame is due (from the device clock and the earliest arrivals seen), then polls the port
without sleeping (yielding the core between polls) until it comes or is ``spin / 4`` overdue,
then sleeps again. The frame is then
read as it arrives instead of a scheduler wake-up later. ``spin=0`` sleeps throughout.

Reset procedure (``reset``)
---------------------------
1. Reopen and handshake if the port was closed by a fault. Send CLEAR (latched faults) and then
   DISABLE with zero current, answering every telemetry frame, with the extension setpoint at
   the episode's initial target.
2. ``place="emulator"`` only (tests): send the emulator's test-only PLACE command with the
   env's initial state; the emulator holds the pendulum there.
3. Wait, at most ``reset_timeout``, until for ``settle_time`` the encoders move by at most
   ``still_counts`` counts, the extension is within 2 mm of its setpoint and no fault is
   latched; for an upright initial state (|θ2| < π/2: the balance task) also |θ2| ≤
   ``upright_tolerance`` throughout. A person places the pendulum upright and holds it still;
   the motor engages at the end of the hold time and they let go. For a hanging initial
   state the pendulum only has to come to rest. Timeout: ``UprightTimeoutError``.
4. Send ENABLE with zero current; the first ENABLED sample is the episode's first measurement
   (time 0).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections import deque
from dataclasses import dataclass, fields
from typing import Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from rip_env.backends.base import Limits, Measurement
from rip_env.errors import InvalidActionError, InvalidOptionError
from rip_env.hardware import protocol as P
from rip_env.hardware.errors import (
    BridgeClosedError,
    DeviceBusyError,
    DeviceDisconnectedError,
    DeviceFaultError,
    DeviceResetError,
    DeviceTimeoutError,
    EStopError,
    HandshakeError,
    HardwareError,
    ProtocolVersionError,
    UprightTimeoutError,
    WatchdogTrippedError,
)
from rip_env.hardware.framing import StreamDecoder, encode_frame
from rip_env.hardware.log import StepLog
from rip_env.hardware.transport import Transport
from rip_env.params import SensorParams

PLACE_MODES = ("operator", "emulator")
_EXTENSION_TOLERANCE = 2e-3
_HISTORY = 1_000_000
SPIN_DEFAULT = 2e-4
"""Default ``spin`` margin [s]: about twice the p90 oversleep of a 0.5 ms ``select`` timeout on the
development VM (p50 78 µs, p90 94 µs, p99 544 µs at load average 8.8: ``python
benchmarks/hardware_loopback.py --oversleep``; docs/hardware.md). The p99 tail is the scheduler
descheduling the process, which no margin short of spinning all period covers."""
SAMPLE_RATE_MAX = 100_000.0
"""Largest sample rate a HELLO may announce [Hz]."""
WATCHDOG_MAX = 10.0
"""Longest watchdog timeout a HELLO may announce [s]."""

# The flag masks and the mode of the per-step path as plain ints: an IntFlag operation builds
# a new enum member in Python (about a microsecond each, several per step).
_STOP_FLAGS = int(P.Flag.WATCHDOG | P.Flag.ESTOP)
_RUN_FLAGS = int(P.Flag.ENABLED | P.Flag.ARM_LIMIT)
_FAULT_FLAGS = int(P.FAULT_FLAGS)
_ENABLE = int(P.Mode.ENABLE)
_sched_yield = getattr(os, "sched_yield", lambda: None)  # POSIX only
_OFFSET_RISE = 0.02
"""Fraction of a later-than-expected arrival the clock offset follows per frame (the earliest
arrivals set it at once: they are the least delayed)."""


@dataclass
class LinkCounters:
    """Faults and events the bridge has seen since it was made (cumulative over episodes)."""

    frames: int = 0
    """Valid telemetry frames received."""
    crc_errors: int = 0
    """Frames dropped for a CRC mismatch (corrupted bytes)."""
    framing_errors: int = 0
    """Chunks dropped as invalid COBS or too short (line noise, truncated frames)."""
    oversize: int = 0
    """Runs of bytes without a delimiter longer than any frame."""
    malformed: int = 0
    """CRC-valid payloads of an unknown type or the wrong length (or of the wrong direction,
    or a HELLO of another protocol major mid-session)."""
    non_finite: int = 0
    """CRC-valid frames with a NaN or infinite float field (discarded; not in ``malformed``)."""
    dropped: int = 0
    """Telemetry frames missing from the sequence (a gap; a reordered frame also counts here)."""
    duplicates: int = 0
    """Telemetry frames received again (discarded)."""
    out_of_order: int = 0
    """Telemetry frames older than one already received (discarded)."""
    skipped: int = 0
    """Telemetry frames that arrived but were superseded by a newer one in the same step (the
    host fell behind)."""
    late_commands: int = 0
    """Samples the device flagged COMMAND_LATE (our command missed its sample), counted by the
    device (so skipped frames are included) since our first handshake."""
    device_rx_errors: int = 0
    """Corrupt or malformed frames the device reported receiving since our first handshake."""
    device_deadline_misses: int = 0
    """Samples the device reported starting late since our first handshake."""
    device_resets: int = 0
    """Device reboots detected (DeviceResetError)."""
    timeouts: int = 0
    """Reads that ended in DeviceTimeoutError."""
    disconnects: int = 0
    """Port failures (DeviceDisconnectedError)."""
    safety_faults: int = 0
    """Latched device faults that raised (watchdog, e-stop) or refused ENABLE, and ``estop()``."""
    reconnects: int = 0
    """Ports reopened by ``reset`` after a fault."""

    def snapshot(self) -> dict[str, int]:
        """A copy as a plain dict."""
        return dict(self.__dict__)


class HardwareBackend:
    """Backend for a pendulum controller speaking protocol v1 (``docs/protocol.md``).

    Parameters
    ----------
    control_dt
        Env control period [s]; an integer multiple of the device's sample period (the bridge
        then returns every n-th sample and repeats the command in between).
    port
        ``serial_for_url`` URL: ``/dev/ttyACM0``, ``/dev/pts/N``, ``socket://127.0.0.1:PORT``.
    timeout
        Longest wait for the next telemetry sample before ``DeviceTimeoutError`` [s].
    handshake_timeout
        Longest wait for the device's HELLO [s].
    reset_timeout
        Longest wait of the reset procedure for a still (and upright) pendulum [s].
    settle_time
        How long the pendulum must be still (and upright) before the motor engages [s].
    still_counts
        Encoder movement [counts] still counted as still.
    upright_tolerance
        |θ2| [rad] allowed while waiting for an upright placement.
    place
        ``"operator"`` (a person places the pendulum) or ``"emulator"`` (tests: the emulator,
        started with ``--test-commands``, places it at the env's initial state).
    log_path
        Step log CSV path; ``"auto"`` (default) writes ``rip-env-logs/steps-<time>-<pid>.csv``
        under ``$RIP_ENV_LOG_DIR`` or the system temp directory; ``None`` disables the log.
    baudrate, write_timeout
        Passed to ``Transport``.
    spin
        Margin [s] of the sleep-then-poll wait for telemetry (module docstring); 0 sleeps.
    """

    plant_overrides = False
    """The plant is real: ``reset`` takes neither a model nor an arbitrary initial state."""

    def __init__(
        self,
        control_dt: float = 1e-3,
        port: str | None = None,
        *,
        timeout: float = 0.05,
        handshake_timeout: float = 1.0,
        reset_timeout: float = 30.0,
        settle_time: float = 0.5,
        still_counts: int = 2,
        upright_tolerance: float = 0.1,
        place: str = "operator",
        log_path: str | os.PathLike[str] | None = "auto",
        baudrate: int = 921_600,
        write_timeout: float = 0.05,
        spin: float = SPIN_DEFAULT,
    ) -> None:
        if not isinstance(port, str) or not port:
            raise InvalidOptionError(
                f"port: expected a serial_for_url URL such as '/dev/ttyACM0' or "
                f"'socket://127.0.0.1:PORT', found {port!r}"
            )
        for name, v in (("control_dt", control_dt), ("timeout", timeout),
                        ("handshake_timeout", handshake_timeout), ("reset_timeout", reset_timeout),
                        ("write_timeout", write_timeout)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.inf:
                raise InvalidOptionError(f"{name}: expected a positive number of seconds, found {v!r}")
        for name, v in (("settle_time", settle_time), ("spin", spin)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < math.inf:
                raise InvalidOptionError(f"{name}: expected a non-negative number of seconds, found {v!r}")
        if place not in PLACE_MODES:
            raise InvalidOptionError(f"place: expected one of {PLACE_MODES}, found {place!r}")
        self.control_dt = float(control_dt)
        self.port = port
        self.timeout = float(timeout)
        self.handshake_timeout = float(handshake_timeout)
        self.reset_timeout = float(reset_timeout)
        self.settle_time = float(settle_time)
        self.still_counts = int(still_counts)
        self.upright_tolerance = float(upright_tolerance)
        self.place = place
        self.spin = float(spin)
        self._baudrate = baudrate
        self._write_timeout = float(write_timeout)
        self.counters = LinkCounters()
        self.rtt_us: deque[float] = deque(maxlen=_HISTORY)
        """Host round trips [µs]: command sent → first telemetry acknowledging it received."""
        self.response_us: deque[int] = deque(maxlen=_HISTORY)
        """Device-measured response times [µs] (``Telemetry.response_us``)."""
        self._decoder = StreamDecoder()
        self._tx: Transport | None = None
        self._closed = False
        self.hello: P.Hello | None = None
        self._cmd_seq = 0
        self._last: P.Telemetry | None = None
        self._t0_us = 0
        self._episode_extension = 0.0
        self._u = 0.0
        self._ext = 0.0
        self._enabled = False
        self._device_raw: tuple[int, int, int] | None = None
        self._fault_frame: P.Telemetry | None = None
        self._estop: EStopError | None = None
        self._limits0: tuple[float, ...] | None = None
        self._offset = math.inf
        self._due = -math.inf
        self.log: StepLog | None = None
        if log_path == "auto":
            log_dir = os.path.join(os.environ.get("RIP_ENV_LOG_DIR", tempfile.gettempdir()), "rip-env-logs")
            os.makedirs(log_dir, exist_ok=True)
            log_path = os.path.join(log_dir, f"steps-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.csv")
        try:
            self._connect()
            self.log = StepLog(log_path) if log_path is not None else None
        except BaseException:
            self._shutdown()
            raise
        h = self.hello
        assert h is not None  # set by _connect; not user input
        ratio = self.control_dt * h.sample_rate
        self.decimation = round(ratio)
        if self.decimation < 1 or abs(ratio - self.decimation) > 1e-6 * max(ratio, 1.0):
            self._shutdown()
            raise InvalidOptionError(
                f"control_dt: expected an integer multiple of the device period "
                f"{1.0 / h.sample_rate:.6g} s, found {self.control_dt} s"
            )
        if place == "emulator" and not h.capabilities & P.Capability.TEST_COMMANDS:
            self._shutdown()
            raise InvalidOptionError(
                "place='emulator': expected a device that honours test commands (the emulator "
                f"started with --test-commands), found {self.device_id!r} without them"
            )

    # ------------------------------------------------------------------ properties
    @property
    def device_id(self) -> str:
        """The device's identity string from the handshake."""
        return self.hello.device_id.rstrip(b"\0").decode(errors="replace") if self.hello else ""

    @property
    def log_path(self) -> str | None:
        """Where the step log goes (None when disabled)."""
        return self.log.path if self.log is not None else None

    def limits(self) -> Limits:
        """(i_max A, stroke m, arm travel rad) as the device announced them in its HELLO."""
        if self.hello is None:
            raise BridgeClosedError("limits: expected a completed handshake, found none")
        return Limits(self.hello.current_limit, self.hello.stroke, self.hello.arm_travel)

    def sensor_params(self) -> SensorParams:
        """The encoder resolution the device announced (other fields at their defaults)."""
        self.limits()
        h = self.hello
        assert h is not None  # limits() raised otherwise
        return SensorParams(arm_counts_per_rev=h.arm_counts_per_rev,
                            pendulum_counts_per_rev=h.pendulum_counts_per_rev)

    def extra_info(self) -> dict[str, Any]:
        """Extra ``info`` entries for the env: ``{"link": counters}``."""
        return {"link": self.counters.snapshot()}

    # ------------------------------------------------------------------ connection
    def _connect(self) -> None:
        self._tx = Transport(self.port, self._baudrate, self._write_timeout)
        self._decoder.reset()
        self._handshake()

    def _handshake(self) -> None:
        tx = self._tx
        assert tx is not None  # _connect opened it
        request = encode_frame(P.pack_hello_request())
        end = time.perf_counter() + self.handshake_timeout
        next_request = 0.0
        while True:
            now = time.perf_counter()
            if now >= end:
                raise HandshakeError(
                    f"{self.port}: expected a HELLO within {self.handshake_timeout} s, found none "
                    f"({self._decoder.counters.frames} valid frames of other types)"
                )
            if now >= next_request:
                tx.write(request)
                next_request = now + 0.1
            for payload in self._decoder.feed(tx.read(min(end, next_request) - now)):
                try:
                    frame = P.parse(payload)
                except P.NonFiniteFieldError as e:
                    self.counters.non_finite += 1
                    if e.frame_type == P.FrameType.HELLO:
                        raise HandshakeError(f"{self.port}: HELLO refused: {e}") from e
                    continue
                except P.MalformedFrameError:
                    self.counters.malformed += 1
                    continue
                if isinstance(frame, P.Hello):
                    self._accept_hello(frame)
                    return
                if isinstance(frame, P.Busy):
                    raise DeviceBusyError(
                        f"{self.port}: expected HELLO, found BUSY: device "
                        f"{frame.device_id.rstrip(bytes(1)).decode(errors='replace')!r} already serves "
                        "another host (close that session first)"
                    )

    def _accept_hello(self, h: P.Hello) -> None:
        host = P.PROTOCOL_VERSION
        if h.version_major != host[0]:
            raise ProtocolVersionError(
                f"{self.port}: expected protocol major version {host[0]} (host {host[0]}.{host[1]}), "
                f"found device {h.device_id.rstrip(bytes(1)).decode(errors='replace')!r} speaking "
                f"{h.version_major}.{h.version_minor}"
            )
        checks = (
            ("current_limit", h.current_limit, 0.0 < h.current_limit < math.inf, "a finite current > 0 A"),
            ("arm_travel", h.arm_travel, 0.0 < h.arm_travel < math.inf, "a finite angle > 0 rad"),
            ("stroke", h.stroke, 0.0 < h.stroke < math.inf, "a finite length > 0 m"),
            ("sample_rate", h.sample_rate, 0.0 < h.sample_rate <= SAMPLE_RATE_MAX,
             f"a rate in (0, {SAMPLE_RATE_MAX:g}] Hz"),
            ("watchdog_timeout", h.watchdog_timeout, 0.0 < h.watchdog_timeout <= WATCHDOG_MAX,
             f"a timeout in (0, {WATCHDOG_MAX:g}] s"),
            ("arm_counts_per_rev", h.arm_counts_per_rev, h.arm_counts_per_rev > 0, "counts > 0"),
            ("pendulum_counts_per_rev", h.pendulum_counts_per_rev, h.pendulum_counts_per_rev > 0, "counts > 0"),
        )
        for name, value, ok, expected in checks:
            if not ok:
                raise HandshakeError(f"{self.port}: HELLO {name}: expected {expected}, found {value!r}")
        limits = tuple(h[6:])
        if self._limits0 is not None and limits != self._limits0:
            raise HandshakeError(
                f"{self.port}: expected the device's HELLO limits unchanged since the first handshake "
                f"(the env's spaces are built on them): {self._limits0}, found {limits}"
            )
        self._limits0 = limits
        self.hello = h
        self._boot16 = h.boot_id & 0xFFFF
        self._q1 = 2.0 * math.pi / h.arm_counts_per_rev
        self._q2 = 2.0 * math.pi / h.pendulum_counts_per_rev
        self._last = None
        self._enabled = False
        self._device_raw = None
        self._offset = math.inf
        self._due = -math.inf

    def _reconnect(self) -> None:
        if self._tx is not None:
            self._tx.close()
            self._tx = None
        self.counters.reconnects += 1
        self._connect()

    # ------------------------------------------------------------------ frames
    def _send(self, current: float, extension: float, mode: int) -> float:
        """Send one command answering the last telemetry frame; returns the send time [s]."""
        tx = self._tx
        if tx is None:
            raise BridgeClosedError("expected an open port, found it closed")
        self._cmd_seq += 1
        answers = self._last.seq if self._last is not None else 0
        tx.write(encode_frame(P.pack_command(P.Command(self._cmd_seq, answers, current, extension, mode))))
        return time.perf_counter()

    def _receive(self, deadline: float) -> P.Telemetry:
        """The newest telemetry frame newer than the last one, waiting until ``deadline``.

        Except for a fault: when frames arrive together, the first one that latches a safety
        fault is returned instead of the newest, so the step raises on, and the log records,
        the sample where the device cut the motor. Raises DeviceTimeoutError at the deadline,
        DeviceResetError on a reboot.
        """
        tx = self._tx
        if tx is None:
            raise BridgeClosedError("expected an open port, found it closed")
        c = self.counters
        dc = self._decoder.counters
        spin = self.spin
        while True:
            now = time.perf_counter()
            remaining = deadline - now
            due = self._due
            if spin and due - spin <= now < due + 0.25 * spin:
                data = tx.read(0.0)  # the frame is due: poll, do not sleep
                if not data:
                    # Let a runnable process (the emulator, on a shared core) go first; on an
                    # idle core this returns at once.
                    _sched_yield()
            elif spin and now < due - spin < deadline:
                data = tx.read(due - spin - now)  # sleep until the poll window
            else:
                data = tx.read(remaining)
            if not data:
                if remaining <= 0.0:
                    self._timed_out("none")
                continue
            arrival = time.perf_counter()
            newest: P.Telemetry | None = None
            trip: P.Telemetry | None = None
            for payload in self._decoder.feed(data):
                try:
                    frame = P.parse(payload)
                except P.NonFiniteFieldError:
                    # Never a measurement; the valid frame of the same seq may still come.
                    c.non_finite += 1
                    continue
                except P.MalformedFrameError:
                    c.malformed += 1
                    continue
                if type(frame) is P.Telemetry:
                    if frame.boot != self._boot16:
                        c.device_resets += 1
                        raise DeviceResetError(
                            f"{self.port}: expected boot id {self._boot16:#06x}, found "
                            f"{frame.boot:#06x}: the device rebooted"
                        )
                    last = self._last
                    if last is not None:
                        ahead = P.seq_diff(frame.seq, last.seq)
                        if ahead == 0:
                            c.duplicates += 1
                            continue
                        if ahead < 0:
                            c.out_of_order += 1
                            continue
                        c.dropped += ahead - 1
                    if newest is not None:
                        c.skipped += 1
                    if trip is None and frame.flags & _FAULT_FLAGS and not (
                            last is not None and last.flags & _FAULT_FLAGS):
                        trip = frame
                    c.frames += 1
                    self._last = frame
                    newest = frame
                elif type(frame) is P.Hello:
                    if frame.version_major != P.PROTOCOL_VERSION[0]:
                        # Not this protocol's device speaking: garbage, not a reboot.
                        c.malformed += 1
                        continue
                    if self.hello is not None and frame.boot_id == self.hello.boot_id:
                        # A second answer to a repeated handshake request: same boot, harmless.
                        continue
                    c.device_resets += 1
                    raise DeviceResetError(
                        f"{self.port}: expected telemetry, found an unsolicited HELLO: the device rebooted"
                    )
                else:
                    c.malformed += 1
            c.crc_errors = dc.crc_errors
            c.framing_errors = dc.cobs_errors
            c.oversize = dc.oversize
            if newest is not None:
                self._device_counters(newest)
                self._clock(newest, arrival)
                return newest if trip is None else trip
            if arrival >= deadline:
                # Bytes keep coming (line noise, a stale frame re-sent) but no new sample.
                self._timed_out("bytes but no new telemetry frame")

    def _timed_out(self, found: str) -> NoReturn:
        self.counters.timeouts += 1
        raise DeviceTimeoutError(
            f"{self.port}: expected telemetry within {self.timeout} s, found {found} "
            f"(last seq {self._last.seq if self._last else None})"
        )

    def _clock(self, t: P.Telemetry, arrival: float) -> None:
        """Update the host-clock offset of the device clock and when the next frame is due."""
        h = self.hello
        assert h is not None  # frames are only read after a handshake
        device_s = t.time_us * 1e-6
        err = arrival - device_s - self._offset
        if err < 0.0 or self._offset == math.inf:
            self._offset = arrival - device_s
        else:
            # Later than expected: mostly a delayed read, so follow slowly (a device clock
            # that restarted its schedule after a stall is caught up within a few hundred frames).
            self._offset += min(err, _OFFSET_RISE * err + 1e-6)
        self._due = self._offset + device_s + 1.0 / h.sample_rate

    def _device_counters(self, t: P.Telemetry) -> None:
        # The device counts since its boot in u16s that wrap; add the increments seen since our
        # handshake (modulo 2^16), so reboots, reconnects and wraps all count right.
        raw = self._device_raw
        c = self.counters
        if raw is None:
            self._device_raw = (t.rx_errors, t.late_commands, t.deadline_misses)
            return
        c.device_rx_errors += (t.rx_errors - raw[0]) & 0xFFFF
        c.late_commands += (t.late_commands - raw[1]) & 0xFFFF
        c.device_deadline_misses += (t.deadline_misses - raw[2]) & 0xFFFF
        self._device_raw = (t.rx_errors, t.late_commands, t.deadline_misses)

    def _measurement(self, t: P.Telemetry) -> Measurement:
        th2 = t.pendulum_counts * self._q2
        th2 = (th2 + math.pi) % (2.0 * math.pi) - math.pi
        return Measurement((t.time_us - self._t0_us) * 1e-6, t.arm_counts * self._q1, th2,
                           t.current, t.extension, t.flags)

    def _log(self, event: str, t: P.Telemetry | None, rtt: float | None, skipped: int, note: str = "") -> None:
        if self.log is None:
            return
        if t is None:
            values: tuple[Any, ...] = ("",) * 10
        else:
            values = (t.seq, t.time_us * 1e-6, t.arm_counts * self._q1, t.pendulum_counts * self._q2,
                      t.current, t.extension, t.setpoint, t.ack, t.flags, t.fault)
        self.log.row(event, (*values, self._cmd_seq, self._u, self._ext,
                             "" if rtt is None else f"{rtt:.1f}",
                             "" if t is None else t.response_us, skipped), note)

    # ------------------------------------------------------------------ Backend protocol
    def reset(
        self,
        rng: np.random.Generator,
        initial_state: NDArray[np.float64],
        extension: float,
        params: Any = None,
        sensors: Any = None,
    ) -> Measurement:
        """Run the reset procedure of the module docstring and return the first measurement.

        ``rng`` is unused (the device has its own noise); ``params``/``sensors`` must be None.
        """
        if params is not None or sensors is not None:
            raise InvalidOptionError(
                "hardware reset: expected params=None and sensors=None (the plant is real), "
                f"found params={params!r}, sensors={sensors!r}"
            )
        if self._closed:
            raise BridgeClosedError("reset: expected an open backend, found it closed")
        x0 = np.asarray(initial_state, dtype=float)
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise InvalidOptionError(f"initial_state: expected 4 finite numbers, found {initial_state!r}")
        try:
            return self._reset(x0, float(extension))
        except BaseException as e:
            self._fail(e)
            raise

    def _reset(self, x0: NDArray[np.float64], extension: float) -> Measurement:
        self._estop = None
        if self._tx is None:
            self._reconnect()
        h = self.hello
        assert h is not None  # _connect sets it
        if not 0.0 <= extension <= h.stroke:
            raise InvalidOptionError(f"initial extension: expected a value in [0, {h.stroke}] m, found {extension!r}")
        self._u, self._ext, self._enabled = 0.0, extension, False
        upright = abs((x0[2] + math.pi) % (2.0 * math.pi) - math.pi) < math.pi / 2
        self._send(0.0, extension, P.Mode.CLEAR)
        if self.place == "emulator":
            tx = self._tx
            assert tx is not None  # connected above
            tx.write(encode_frame(P.pack_emulator(P.EmulatorCommand(
                P.EmulatorOp.PLACE, (float(x0[0]), float(x0[1]), float(x0[2]), float(x0[3])), extension))))
        need = max(1, math.ceil(self.settle_time * h.sample_rate))
        start = time.perf_counter()
        end = start + self.reset_timeout
        ref: tuple[int, int] | None = None
        still = 0
        t = self._receive(time.perf_counter() + self.timeout)
        while True:
            self._log("wait", t, None, 0)
            ok = not t.flags & P.FAULT_FLAGS and abs(t.extension - extension) <= _EXTENSION_TOLERANCE
            if self.place == "emulator":
                ok = ok and bool(t.flags & P.Flag.HELD)
            if upright:
                ok = ok and abs(self._measurement(t).theta2) <= self.upright_tolerance
            if ok and ref is not None and abs(t.arm_counts - ref[0]) <= self.still_counts \
                    and abs(t.pendulum_counts - ref[1]) <= self.still_counts:
                still += 1
            else:
                ref = (t.arm_counts, t.pendulum_counts) if ok else None
                still = 1 if ok else 0
            if still >= need:
                break
            if time.perf_counter() > end:
                m = self._measurement(t)
                what = (f"upright (|θ2| ≤ {self.upright_tolerance} rad)" if upright else "at rest")
                raise UprightTimeoutError(
                    f"reset: expected the pendulum {what} and still for {self.settle_time} s within "
                    f"{self.reset_timeout} s, found θ2 = {m.theta2:.3f} rad, flags {t.flags:#06x}"
                    + (" (place='emulator' but the pendulum is not held)" if self.place == "emulator"
                       and not t.flags & P.Flag.HELD else "")
                )
            self._send(0.0, extension, P.Mode.DISABLE)
            t = self._receive(time.perf_counter() + self.timeout)
        # Engage: the first ENABLED sample starts the episode.
        for _ in range(max(3, math.ceil(self.timeout * h.sample_rate))):
            self._send(0.0, extension, P.Mode.ENABLE)
            t = self._receive(time.perf_counter() + self.timeout)
            if t.flags & P.Flag.ENABLED:
                break
            if t.flags & (P.Flag.REFUSED | P.FAULT_FLAGS):
                self.counters.safety_faults += 1
                raise DeviceFaultError(
                    f"reset: expected the device to enable, found it refused (flags {t.flags:#06x}, fault {t.fault})",
                    t.flags, t.fault,
                )
        else:
            raise DeviceFaultError(
                f"reset: expected ENABLED within {self.timeout} s, found flags {t.flags:#06x}", t.flags, t.fault
            )
        self._enabled = True
        self._t0_us = t.time_us
        self._log("reset", t, None, 0)
        return self._measurement(t)

    def step(self, current_command: float, extension_target: float) -> Measurement:
        """Send the clamped setpoints and return the next telemetry sample (every
        ``decimation``-th sample; the command is repeated in between)."""
        if self._estop is not None:
            raise EStopError(f"step: expected no e-stop, found it latched ({self._estop}); call reset()",
                             self._estop.flags, self._estop.fault)
        try:
            return self._step(current_command, extension_target)
        except BaseException as e:
            self._fail(e)
            raise

    def _step(self, current_command: float, extension_target: float) -> Measurement:
        if self._closed:
            raise BridgeClosedError("step: expected an open backend, found it closed")
        if not self._enabled or self._last is None or self.hello is None:
            raise BridgeClosedError("step: expected a successful reset() first, found none")
        u, ext = float(current_command), float(extension_target)
        if not (math.isfinite(u) and math.isfinite(ext)):
            raise InvalidActionError(f"expected a finite current [A] and extension [m], found {u!r}, {ext!r}")
        h = self.hello
        u = min(max(u, -h.current_limit), h.current_limit)
        ext = min(max(ext, 0.0), h.stroke)
        self._u, self._ext = u, ext
        target = self._last.seq + self.decimation  # compared modulo 2**32
        skipped0 = self.counters.skipped
        sent = self._send(u, ext, _ENABLE)
        cmd = self._cmd_seq
        rtt = None
        deadline = sent + self.timeout + (self.decimation - 1) / h.sample_rate
        while True:
            t = self._receive(deadline)
            if rtt is None and P.seq_diff(t.ack, cmd) >= 0:
                rtt = (time.perf_counter() - sent) * 1e6
                self.rtt_us.append(rtt)
            if t.response_us != 0xFFFF:
                self.response_us.append(t.response_us)
            fl = t.flags
            if fl & _STOP_FLAGS or not fl & _RUN_FLAGS:
                self._enabled = False
                self.counters.safety_faults += 1
                self._fault_frame = t
                kind = (WatchdogTrippedError if fl & P.Flag.WATCHDOG
                        else EStopError if fl & P.Flag.ESTOP else DeviceFaultError)
                raise kind(
                    f"step: expected the device enabled, found flags {fl:#06x} (fault {t.fault}) at seq {t.seq}",
                    fl, t.fault,
                )
            if P.seq_diff(t.seq, target) >= 0:
                break
            # Decimated control: hold the setpoint, and keep the watchdog fed, between our samples.
            self._send(u, ext, _ENABLE)
        self._log("step", t, rtt, self.counters.skipped - skipped0)
        return self._measurement(t)

    def truth(self) -> None:
        """Not known on hardware."""
        return None

    def estop(self) -> None:
        """Command the device's e-stop, latched until the next ``reset``: a fault like the others.

        The ESTOP command goes out first; then zero current and DISABLE, a ``fault`` row in the
        step log, a flush and the port closed (``reset`` reconnects and clears it). Every
        ``step`` until then raises ``EStopError``. Counted in ``safety_faults``.
        """
        if self._closed:
            raise BridgeClosedError("estop: expected an open backend, found it closed")
        self._enabled = False
        self.counters.safety_faults += 1
        fl = int(P.Flag.ESTOP)
        err = EStopError("estop() commanded by the host", fl, int(P.Fault.ESTOP))
        self._estop = err
        try:
            if self._tx is not None:
                self._send(0.0, self._ext, P.Mode.ESTOP)
        except HardwareError:
            # The link is gone: the device's watchdog or disconnect rule has the motor off.
            pass
        finally:
            self._fail(err)

    # ------------------------------------------------------------------ shutdown
    def _safe_zero(self) -> None:
        """Best effort: zero current and DISABLE. The device's watchdog covers a dead link."""
        if self._tx is None:
            return
        self._u = 0.0
        try:
            self._send(0.0, self._ext, P.Mode.DISABLE)
        except HardwareError:
            # The link is already gone; the device's watchdog or disconnect rule stops the motor.
            pass

    def _fail(self, e: BaseException) -> None:
        """Common exit of a failed step or reset: motor off, fault row, flush, port closed."""
        if isinstance(e, DeviceDisconnectedError):
            self.counters.disconnects += 1
        self._enabled = False
        self._safe_zero()
        self._log("fault", self._fault_frame, None, 0, f"{type(e).__name__}: {e}")
        self._fault_frame = None
        if self.log is not None:
            self.log.flush()
        if self._tx is not None:
            self._tx.close()
            self._tx = None

    def _shutdown(self) -> None:
        self._safe_zero()
        if self._tx is not None:
            self._tx.close()
            self._tx = None
        if self.log is not None:
            self.log.close()

    def close(self) -> None:
        """Zero current, DISABLE, close the port and the log (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._enabled = False
        self._shutdown()

    def __enter__(self) -> HardwareBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        # A backend dropped without close() still leaves the motor off and the log flushed.
        if not getattr(self, "_closed", True):
            self.close()


def counter_names() -> tuple[str, ...]:
    """Names of the ``LinkCounters`` fields (the keys of ``info["link"]``)."""
    return tuple(f.name for f in fields(LinkCounters))
