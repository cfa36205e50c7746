"""Device emulator: the firmware of the pendulum controller, in real time, on a pty or TCP.

``python -m rip_env.hardware.emulator [--tcp PORT | --pty] [--rate HZ] [--watchdog-ms MS]
[--plant plant.json] [--test-commands] [--seed N] [--core python|c]`` prints one line ``RIP-EMULATOR READY url=<url>`` (the url to give
the bridge: ``socket://127.0.0.1:PORT`` or ``/dev/pts/N``) and then runs until SIGTERM or
SIGINT. SIGUSR1 presses the e-stop button.

Two layers:

- ``Device``: what the firmware does, one sample at a time, with no clock and no I/O of its
  own (so the safety rules are unit-testable sample by sample). The plant behind it is
  ``rip_env.backends.sim.SimBackend`` (the same physics core and sensor model as the simulated
  env), driven only through its public ``reset``/``step``.
- ``Emulator``: the real-time loop. The device is the clock: every period it runs one sample
  and sends its telemetry; between samples it waits in ``select`` on the link until a short
  spin before the deadline (``time.perf_counter`` scheduling), stamping every command as it
  arrives. It counts its own deadline misses (a sample started more than half a period late).

Safety rules (``docs/protocol.md``): the current setpoint is clamped to ±current limit and the
extension setpoint to [0, stroke]; the motor is off unless the latest command says ENABLE and no
fault is latched; the watchdog latches WATCHDOG and cuts the motor when no valid command has
arrived for ``watchdog_timeout`` while enabled; |θ1| beyond the arm travel latches ARM_LIMIT;
the e-stop (commanded or the button) latches ESTOP. Latched faults clear only with a CLEAR
command (the motor stays off until a later ENABLE). A host that disconnects (TCP) leaves the
motor off. A frame with a NaN or infinite float field (COMMAND, PLACE) is a protocol error:
discarded whole, counted as an rx error (and in ``Device.non_finite``), flagged RX_ERROR; the
previous command holds and the watchdog keeps counting. While one host is connected over TCP,
any other connection gets a BUSY frame in answer to its first frame and is closed.

``--plant plant.json`` emulates a rig that differs from nominal: a JSON object of
``rip_env.params.PlantParams`` fields, applied to the defaults with ``PlantParams.replace``.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import select
import signal
import socket
import sys
import termios
import time
import tty
from dataclasses import dataclass
from typing import Any

import numpy as np

from rip_env.backends.sim import SimBackend
from rip_env.errors import InvalidOptionError, InvalidParameterError
from rip_env.hardware import protocol as P
from rip_env.hardware.framing import DELIMITER, StreamDecoder, encode_frame
from rip_env.hardware.realtime import pin_to_cpus, request_realtime
from rip_env.params import PlantParams, SensorParams

READY = "RIP-EMULATOR READY"
"""Prefix of the line the emulator prints once it accepts connections."""

_HANGING = np.array([0.0, 0.0, math.pi, 0.0])
_MAX_PENDING = 1 << 16
"""Bytes of unsent telemetry kept for a slow reader [bytes]."""
_PLACE_RATE_MAX = 100.0
"""Largest |θ̇1|, |θ̇2| a PLACE may ask for [rad/s] (a hand does not spin a pendulum faster)."""
_PLACE_THETA2_MAX = 4.0 * math.pi
"""Largest |θ2| a PLACE may ask for [rad]."""
CORES = ("python", "c")
"""Device logics ``--core`` selects: this module's ``Device`` or the C firmware core
(``rip_env.hardware.ccore.CDevice``)."""
_BUSY_WAIT = 2.0
"""How long a refused second TCP client may stay connected without sending a frame [s]."""


@dataclass(frozen=True)
class DeviceConfig:
    """What the emulated firmware is configured with."""

    sample_rate: float = 1000.0
    """Samples (telemetry frames) per second [Hz]."""
    physics_dt: float | None = None
    """Integrator step [s]; default one sample period."""
    watchdog_timeout: float = 0.02
    """Motor off after this long without a valid command while enabled [s]."""
    test_commands: bool = False
    """Honour ``EmulatorCommand`` (placing the pendulum, reboot, e-stop button): tests only."""
    protocol_version: tuple[int, int] = P.PROTOCOL_VERSION
    """Version announced in HELLO (another value only to test the host's refusal)."""
    device_id: str = "rip-emulator"
    seed: int | None = None
    """Seed of the sensor-noise generator."""

    def __post_init__(self) -> None:
        if not (isinstance(self.sample_rate, (int, float)) and 1.0 <= self.sample_rate <= 20_000.0):
            raise InvalidOptionError(f"sample_rate: expected 1 to 20000 Hz, found {self.sample_rate!r}")
        if not (isinstance(self.watchdog_timeout, (int, float)) and 0.0 < self.watchdog_timeout <= 10.0):
            raise InvalidOptionError(
                f"watchdog_timeout: expected a number in (0, 10] s, found {self.watchdog_timeout!r}"
            )

    @property
    def period(self) -> float:
        """Sample period [s]."""
        return 1.0 / self.sample_rate


def device_plant(
    config: DeviceConfig, params: PlantParams, sensors: SensorParams
) -> tuple[SimBackend, np.random.Generator, Any]:
    """The plant behind a device's HAL (Python ``Device`` and the C core's ``CDevice`` alike):
    the ``SimBackend``, its generator (seeded with ``config.seed``) and the first measurement,
    hanging at rest. Raises ``InvalidOptionError`` for encoders without counts."""
    if sensors.arm_counts_per_rev <= 0 or sensors.pendulum_counts_per_rev <= 0:
        raise InvalidOptionError(
            "emulator sensors: expected encoders with counts per revolution > 0, found "
            f"{sensors.arm_counts_per_rev} and {sensors.pendulum_counts_per_rev}"
        )
    period = config.period
    plant = SimBackend(params, sensors, period, config.physics_dt or period)
    rng = np.random.default_rng(config.seed)
    # One step before the clock starts loads the compiled kernels (JIT or cache), which
    # would otherwise stall the first real-time sample by a few hundred milliseconds.
    plant.reset(rng, _HANGING, 0.0)
    plant.step(0.0, 0.0)
    return plant, rng, plant.reset(rng, _HANGING, 0.0)


class Device:
    """The firmware's per-sample logic over a ``SimBackend`` plant.

    Call ``handle`` for every payload received and ``tick`` once per sample; ``tick`` returns
    the telemetry payload to send. Time inside the device is the sample count (the device is
    the clock); ``handle`` takes the host clock only to measure response times.
    """

    def __init__(
        self,
        config: DeviceConfig | None = None,
        params: PlantParams | None = None,
        sensors: SensorParams | None = None,
    ) -> None:
        self.config = config or DeviceConfig()
        self.params = params or PlantParams()
        self.sensors = sensors or SensorParams()
        self.plant, self._rng, self.last = device_plant(self.config, self.params, self.sensors)
        period = self.config.period
        self._q1 = 2.0 * math.pi / self.sensors.arm_counts_per_rev
        self._q2 = 2.0 * math.pi / self.sensors.pendulum_counts_per_rev
        self._period_us = round(period * 1e6)
        self._watchdog_samples = max(1, math.ceil(self.config.watchdog_timeout / period - 1e-9))
        self.rx_errors = 0
        self.non_finite = 0
        """Frames refused for a NaN or infinite float field (also counted in ``rx_errors``)."""
        self.busy_refusals = 0
        """Second TCP clients answered with BUSY."""
        self.late_commands = 0
        self.deadline_misses = 0
        self.outbox: list[bytes] = []
        """Payloads to send outside the sample cadence (HELLO)."""
        self._boot()

    # ------------------------------------------------------------------ firmware state
    def _boot(self) -> None:
        """Firmware state after power-up or reset; the plant keeps moving as it was."""
        self.boot_id = int(self._rng.integers(1, 2**32))
        self.seq = 0
        self.latched = 0
        self.fault = P.Fault.NONE
        self.enabled = False
        self.command: P.Command | None = None
        self.command_sample = 0
        self.held: tuple[np.ndarray, float] | None = None
        self._answered = False
        self._refused = False
        self._rx_error = False
        self._sent_at: float | None = None
        self._response_us = 0xFFFF
        self.outbox.append(P.pack_hello(self.hello()))

    def hello(self) -> P.Hello:
        """This device's identity and limits."""
        caps = P.Capability.TEST_COMMANDS if self.config.test_commands else 0
        return P.Hello(
            P.MAGIC, self.config.protocol_version[0], self.config.protocol_version[1], int(caps),
            self.boot_id, self.config.device_id.encode()[:16].ljust(16, b"\0"),
            self.sensors.arm_counts_per_rev, self.sensors.pendulum_counts_per_rev,
            self.params.current_max, self.params.arm_travel, self.params.stroke,
            self.config.sample_rate, self.config.watchdog_timeout,
        )

    def busy(self) -> bytes:
        """The BUSY payload this device sends to a host it cannot serve."""
        v = self.config.protocol_version
        return P.pack_busy(P.Busy(P.MAGIC, v[0], v[1], self.config.device_id.encode()[:16].ljust(16, b"\0")))

    def _latch(self, flag: P.Flag, fault: P.Fault) -> None:
        self.latched |= flag
        if self.fault == P.Fault.NONE:
            self.fault = fault
        self.enabled = False

    def disconnect(self) -> None:
        """The host went away: drop its command (motor off at the next sample)."""
        self.command = None
        self.enabled = False

    # ------------------------------------------------------------------ receive
    def handle(self, payload: bytes, now: float) -> None:
        """Act on one CRC-checked payload received at host-clock time ``now`` [s]."""
        try:
            frame = P.parse(payload)
        except P.NonFiniteFieldError:
            # Never a value: the frame is dropped whole, as a corrupt one is.
            self.non_finite += 1
            self._bad_frame()
            return
        except P.MalformedFrameError:
            self._bad_frame()
            return
        if isinstance(frame, P.Command):
            self._on_command(frame, now)
        elif isinstance(frame, P.HelloRequest):
            # A handshake opens a new host session: the previous session's command (and its
            # sequence numbers) no longer holds, so the motor is off until this host enables it.
            self.disconnect()
            self.outbox.append(P.pack_hello(self.hello()))
        elif isinstance(frame, P.EmulatorCommand):
            self._on_emulator_command(frame)
        else:
            # A device-to-host frame arriving here (e.g. echoed by a misconfigured tty).
            self._bad_frame()

    def bad_bytes(self, count: int) -> None:
        """The link layer dropped ``count`` corrupt chunks."""
        if count:
            self.rx_errors += count
            self._rx_error = True

    def _bad_frame(self) -> None:
        self.rx_errors += 1
        self._rx_error = True

    def _on_command(self, c: P.Command, now: float) -> None:
        if self.command is not None and P.seq_diff(c.seq, self.command.seq) <= 0:
            # Duplicated or reordered on the way: the newer command already holds.
            return
        self.command = c
        self.command_sample = self.seq
        if P.seq_diff(c.answers, self.seq - 1) == 0 and not self._answered:
            self._answered = True
            if self._sent_at is not None:
                self._response_us = min(0xFFFF, max(0, round((now - self._sent_at) * 1e6)))
        if c.mode == P.Mode.ESTOP:
            self._latch(P.Flag.ESTOP, P.Fault.ESTOP)
        elif c.mode == P.Mode.CLEAR:
            self.latched = 0
            self.fault = P.Fault.NONE

    def _on_emulator_command(self, t: P.EmulatorCommand) -> None:
        if not self.config.test_commands:
            self._bad_frame()
            return
        if t.op == P.EmulatorOp.PLACE:
            th1, w1, th2, w2 = t.state
            if not (abs(th1) <= self.params.arm_travel and abs(th2) <= _PLACE_THETA2_MAX
                    and abs(w1) <= _PLACE_RATE_MAX and abs(w2) <= _PLACE_RATE_MAX):
                # Outside what a hand can place (and what the plant model integrates sanely).
                self._bad_frame()
                return
            ext = min(max(t.extension, 0.0), self.params.stroke)
            self.held = (np.array(t.state, dtype=float), ext)
        elif t.op == P.EmulatorOp.REBOOT:
            self._boot()
        elif t.op == P.EmulatorOp.ESTOP_BUTTON:
            self.press_estop()

    def press_estop(self) -> None:
        """The e-stop button."""
        self._latch(P.Flag.ESTOP, P.Fault.ESTOP)

    # ------------------------------------------------------------------ one sample
    def tick(self, late: bool = False) -> bytes:
        """Run one sample period and return its telemetry payload.

        ``late``: the real-time loop started this sample late (reported, counted).
        """
        flags = 0
        c = self.command
        if late:
            self.deadline_misses += 1
            flags |= P.Flag.DEADLINE_MISS
        want = c is not None and c.mode == P.Mode.ENABLE
        if want and self.latched:
            self._refused = True
            want = False
        if want and self.seq - self.command_sample >= self._watchdog_samples - 1:
            # The command arrived before sample command_sample; by this sample it is at most
            # watchdog_samples periods old.
            self._latch(P.Flag.WATCHDOG, P.Fault.WATCHDOG)
            want = False
        if self.enabled and want and self.seq > 0 and not self._answered:
            flags |= P.Flag.COMMAND_LATE
            self.late_commands += 1
        self.enabled = want
        i_max, stroke = self.params.current_max, self.params.stroke
        setpoint = 0.0
        ext_sp = self.last.extension
        if c is not None:
            if self.enabled:
                setpoint = c.current
                if not -i_max <= setpoint <= i_max:
                    setpoint = min(max(setpoint, -i_max), i_max)
                    flags |= P.Flag.CURRENT_CLAMPED
            ext_sp = c.extension
            if not 0.0 <= ext_sp <= stroke:
                ext_sp = min(max(ext_sp, 0.0), stroke)
                flags |= P.Flag.EXTENSION_CLAMPED
        if self.held is not None:
            state, ext = self.held
            m = self.plant.reset(self._rng, state, ext)
            if self.enabled:
                # The hand lets go where the motor takes over: this sample is the placed state.
                self.held = None
                setpoint = 0.0
            else:
                flags |= P.Flag.HELD
        else:
            m = self.plant.step(setpoint, ext_sp)
            # On the encoder counts, as firmware sees θ1 (and the C core decides, bit for bit).
            if abs(round(m.theta1 / self._q1)) * self._q1 > self.params.arm_travel:
                self._latch(P.Flag.ARM_LIMIT, P.Fault.ARM_LIMIT)
        self.last = m
        if self.enabled:
            flags |= P.Flag.ENABLED
        if self._refused:
            flags |= P.Flag.REFUSED
            self._refused = False
        if self._rx_error:
            flags |= P.Flag.RX_ERROR
            self._rx_error = False
        flags |= self.latched
        t = P.Telemetry(
            self.seq, self.boot_id & 0xFFFF, self.seq * self._period_us,
            round(m.theta1 / self._q1), round(m.theta2 / self._q2), m.current, m.extension,
            setpoint, c.seq if c is not None else 0, int(flags), int(self.fault),
            self._response_us, self.rx_errors, self.late_commands, self.deadline_misses,
        )
        self.seq += 1
        self._answered = False
        self._response_us = 0xFFFF
        return P.pack_telemetry(t)

    def sent(self, now: float) -> None:
        """The telemetry of the last ``tick`` left at host-clock time ``now`` [s]."""
        self._sent_at = now

    @property
    def answered(self) -> bool:
        """A command answering the last telemetry has arrived (cleared by ``tick``)."""
        return self._answered


class _Link:
    """The emulator's side of one transport: a pty master or a TCP listener with one client."""

    def __init__(self, mode: str, port: int = 0) -> None:
        self.mode = mode
        self.client: socket.socket | None = None
        self.listener: socket.socket | None = None
        self._waiting: list[tuple[socket.socket, float, bytearray]] = []
        """Second TCP clients, until their first frame: answered with BUSY if a host is still
        connected then, else taken as the host (with what they sent)."""
        self._pending = b""
        self._slave = -1
        if mode == "pty":
            self.master, self._slave = os.openpty()
            # Raw mode: no echo, no CR/LF translation, no signal characters; bytes pass as they are.
            tty.setraw(self._slave, termios.TCSANOW)
            os.set_blocking(self.master, False)
            self.url = os.ttyname(self._slave)
        elif mode == "tcp":
            self.master = -1
            self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.listener.bind(("127.0.0.1", port))
            self.listener.listen(4)
            self.listener.setblocking(False)
            self.url = f"socket://127.0.0.1:{self.listener.getsockname()[1]}"
        else:
            raise InvalidOptionError(f"link: expected 'pty' or 'tcp', found {mode!r}")

    def fds(self) -> list[Any]:
        if self.mode == "pty":
            return [self.master]
        fds: list[Any] = [self.listener, *(w[0] for w in self._waiting)]
        if self.client is not None:
            fds.append(self.client)
        return fds

    def readable(self, ready: list[Any], device: Device) -> bytes:
        """Bytes received from the host (b"" if none); accepts a new TCP client, and refuses
        any other with BUSY while one is connected."""
        if self.mode == "pty":
            try:
                return os.read(self.master, 65536)
            except (BlockingIOError, InterruptedError):
                return b""
        data = b""
        if self.client is not None and self.client in ready:
            # The host first: a host that has just left must not make its successor busy.
            try:
                data = self.client.recv(65536)
                if not data:
                    self.drop(device)
            except (BlockingIOError, InterruptedError):
                data = b""
            except OSError:
                data = b""
                self.drop(device)
        if self.listener in ready:
            try:
                conn, _ = self.listener.accept()  # type: ignore[union-attr]
            except (BlockingIOError, InterruptedError):
                conn = None
            if conn is not None:
                conn.setblocking(False)
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                if self.client is None and not self._waiting:
                    self.client = conn
                else:
                    self._waiting.append((conn, time.perf_counter(), bytearray()))
        if self._waiting:
            data += self._refuse(ready, device)
        return data

    def _refuse(self, ready: list[Any], device: Device) -> bytes:
        """Settle the waiting clients; return the bytes of one taken as the new host.

        A waiting client is decided at its first delimiter (the end of its HELLO_REQUEST) rather
        than at accept, so that a host that discards stale input right after opening the port
        does not discard the answer: BUSY and closed if a host is connected then, else it is
        the host. One that sends nothing is closed after ``_BUSY_WAIT``.
        """
        now = time.perf_counter()
        keep = []
        taken = b""
        for conn, since, buf in self._waiting:
            done = now - since > _BUSY_WAIT
            if conn in ready:
                try:
                    data = conn.recv(4096)
                except (BlockingIOError, InterruptedError):
                    data = None
                except OSError:
                    data = b""
                if data == b"":
                    done = True
                elif data:
                    buf += data
            if not done and DELIMITER in buf:
                if self.client is None:
                    self.client, taken = conn, bytes(buf)
                    continue
                try:
                    conn.send(encode_frame(device.busy()))
                    device.busy_refusals += 1
                except OSError:
                    # It left already: nothing to tell it.
                    pass
                done = True
            if done:
                conn.close()
            else:
                keep.append((conn, since, buf))
        self._waiting = keep
        return taken

    def drop(self, device: Device) -> None:
        self._pending = b""
        if self.client is not None:
            self.client.close()
            self.client = None
        device.disconnect()

    def send(self, data: bytes, device: Device) -> bool:
        """Write one frame after whatever a previous partial write left; True if all left.

        A reader that stops reading fills the buffer: beyond ``_MAX_PENDING`` bytes the backlog
        is dropped (the host's decoder discards the cut frame and counts the gap).
        """
        if self.mode == "tcp" and self.client is None:
            return False
        data = self._pending + data if self._pending else data
        try:
            n = os.write(self.master, data) if self.mode == "pty" else self.client.send(data)  # type: ignore[union-attr]
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            if self.mode == "tcp":
                self.drop(device)
            self._pending = b""
            return False
        self._pending = data[n:] if len(data) - n <= _MAX_PENDING else b""
        return n == len(data)

    def close(self) -> None:
        for conn, _, _ in self._waiting:
            conn.close()
        if self.client is not None:
            self.client.close()
        if self.listener is not None:
            self.listener.close()
        if self.mode == "pty":
            os.close(self.master)
            os.close(self._slave)


class Emulator:
    """The real-time loop around a ``Device`` on a pty or a TCP port of 127.0.0.1."""

    def __init__(
        self,
        device: Device,
        link: str = "tcp",
        port: int = 0,
        spin: float = 2e-4,
        decoder: Any = None,
        lockstep: bool = False,
    ) -> None:
        """``decoder``: the stream decoder of the device's core (default ``StreamDecoder``).

        ``lockstep`` (TESTS ONLY): while the host answers every telemetry frame, the next
        sample runs as soon as the answer arrives instead of on the wall clock, so the plant
        sees no late commands however loaded the machine is (device time then runs ahead of,
        or behind, wall time). A sample whose answer does not come within the watchdog
        timeout [wall s] drops back to the real-time schedule, where the watchdog trips as
        usual: a silent host still gets its motor switched off, one timeout later.
        """
        self.device = device
        self.link = _Link(link, port)
        self.url = self.link.url
        self.spin = float(spin)
        self.lockstep = bool(lockstep)
        self.decoder = decoder if decoder is not None else StreamDecoder()
        self._stop = False
        self.samples = 0
        self.resyncs = 0

    def stop(self) -> None:
        """Ask the loop to end after the current sample (signal-safe)."""
        self._stop = True

    def _service(self, timeout: float) -> None:
        ready, _, _ = select.select(self.link.fds(), [], [], timeout)
        if not ready:
            return
        data = self.link.readable(ready, self.device)
        if not data:
            return
        now = time.perf_counter()
        c = self.decoder.counters
        before = c.cobs_errors + c.crc_errors + c.oversize
        for payload in self.decoder.feed(data):
            self.device.handle(payload, now)
        self.device.bad_bytes(c.cobs_errors + c.crc_errors + c.oversize - before)

    def run(self, seconds: float | None = None) -> None:
        """Run samples until ``stop()`` (or for ``seconds`` of wall time)."""
        period = self.device.config.period
        gc.collect()
        gc.freeze()
        start = time.perf_counter()
        deadline = start
        end = math.inf if seconds is None else start + seconds
        locked = False
        while not self._stop:
            deadline += period
            if locked:
                # The schedule restarts from the answer (or from giving up on it).
                locked = self._await_answer(self.device.config.watchdog_timeout)
                deadline = now = time.perf_counter()
            if not locked:
                while True:
                    now = time.perf_counter()
                    remaining = deadline - now
                    if remaining <= 0.0:
                        break
                    self._service(remaining - self.spin if remaining > self.spin else 0.0)
            lateness = now - deadline
            if lateness > 5 * period:
                # Suspended or starved far beyond a sample: restart the schedule from now rather
                # than bursting out the backlog (each skipped sample counts as a miss).
                skipped = int(lateness / period)
                self.device.deadline_misses += skipped
                self.resyncs += 1
                deadline = now
            for hello in self.device.outbox:
                self.link.send(encode_frame(hello), self.device)
            self.device.outbox.clear()
            locked = self.lockstep and self.device.answered
            frame = encode_frame(self.device.tick(late=lateness > 0.5 * period))
            self.link.send(frame, self.device)
            self.device.sent(time.perf_counter())
            self.samples += 1
            if now >= end:
                break

    def _await_answer(self, limit: float) -> bool:
        """Serve the link until the host answers the last telemetry or ``limit`` [s] passes."""
        give_up = time.perf_counter() + limit
        while not self.device.answered:
            remaining = give_up - time.perf_counter()
            if remaining <= 0.0 or self._stop:
                return False
            self._service(remaining)
        return True

    def close(self) -> None:
        self.link.close()


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m rip_env.hardware.emulator",
        description="Emulated pendulum controller speaking protocol v1 on a pty or TCP port.",
    )
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--tcp", type=int, metavar="PORT", default=None,
                       help="listen on 127.0.0.1:PORT (0 picks a free port; the default)")
    where.add_argument("--pty", action="store_true", help="open a pseudo-terminal instead")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate [Hz] (default 1000)")
    ap.add_argument("--watchdog-ms", type=float, default=20.0, help="watchdog timeout [ms] (default 20)")
    ap.add_argument("--spin-us", type=float, default=200.0,
                    help="busy-wait this long before each sample [µs] (default 200)")
    ap.add_argument("--seed", type=int, default=None, help="sensor noise seed")
    ap.add_argument("--plant", default=None, metavar="PLANT.json",
                    help="plant description: a JSON object of PlantParams fields that differ from "
                         "the nominal (e.g. {\"base_mass\": 0.1, \"torque_constant\": 0.03})")
    ap.add_argument("--test-commands", action="store_true",
                    help="TESTS ONLY: honour commands that place the pendulum, reboot, press e-stop")
    ap.add_argument("--protocol-version", default=None, metavar="MAJOR.MINOR",
                    help="TESTS ONLY: announce another protocol version")
    ap.add_argument("--realtime", action="store_true",
                    help="run under SCHED_FIFO (needs root or CAP_SYS_NICE; see rip_env.hardware.realtime)")
    ap.add_argument("--cpu", type=int, default=None, metavar="N",
                    help="run on CPU N only (a device has its own processor: see "
                         "rip_env.hardware.realtime.pin_to_cpus)")
    ap.add_argument("--lockstep", action="store_true",
                    help="TESTS ONLY: run the next sample as soon as the host answers the last one "
                         "(no late commands on a loaded machine); a host silent for the watchdog "
                         "timeout drops back to real time, where the watchdog trips")
    ap.add_argument("--seconds", type=float, default=None, help="exit after this long")
    ap.add_argument("--core", default="python", metavar="{python,c}",
                    help="device logic: 'python' (Device, the default) or 'c' (the firmware core "
                         "firmware/src through ctypes, the Python plant behind its HAL; built "
                         "with `make -C firmware host`)")
    return ap.parse_args(argv), ap


def load_plant(path: str) -> PlantParams:
    """The ``PlantParams`` of a plant description file: a JSON object of field names and
    values applied to the defaults. Raises ``InvalidOptionError`` naming the problem."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise InvalidOptionError(f"--plant: expected a readable JSON file, found {path!r} ({e.strerror})") from e
    try:
        fields = json.loads(text)
    except json.JSONDecodeError as e:
        raise InvalidOptionError(f"--plant {path}: expected JSON, found invalid JSON ({e})") from e
    if not isinstance(fields, dict):
        raise InvalidOptionError(
            f"--plant {path}: expected a JSON object of PlantParams fields, found {type(fields).__name__} {fields!r}"
        )
    try:
        return PlantParams().replace(**fields)
    except InvalidParameterError as e:
        raise InvalidOptionError(f"--plant {path}: {e}") from e
    except TypeError as e:
        raise InvalidOptionError(f"--plant {path}: {e}") from e


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m rip_env.hardware.emulator``."""
    a, ap = _parse_args(argv)
    version = P.PROTOCOL_VERSION
    try:
        if a.protocol_version is not None:
            major, _, minor = a.protocol_version.partition(".")
            if not (major.isdigit() and (minor.isdigit() or not minor)):
                raise InvalidOptionError(f"--protocol-version: expected MAJOR.MINOR, found {a.protocol_version!r}")
            version = (int(major), int(minor or 0))
        if a.core not in CORES:
            raise InvalidOptionError(f"--core: expected one of {', '.join(CORES)}, found {a.core!r}")
        params = load_plant(a.plant) if a.plant is not None else PlantParams()
        config = DeviceConfig(
            sample_rate=a.rate, watchdog_timeout=a.watchdog_ms * 1e-3, test_commands=a.test_commands,
            protocol_version=version, seed=a.seed,
        )
        if a.cpu is not None:
            pin_to_cpus({a.cpu})
    except InvalidOptionError as e:
        ap.error(str(e))  # usage and the message on stderr, exit status 2
    decoder = None
    if a.core == "c":
        from rip_env.hardware import ccore

        try:
            device: Any = ccore.CDevice(config, params)
            decoder = ccore.CStreamDecoder()
        except ccore.CoreUnavailableError as e:
            print(f"emulator: --core c: {e}", file=sys.stderr, flush=True)
            return 2
    else:
        device = Device(config, params)
    if a.realtime:
        request_realtime()
    emu = Emulator(device, "pty" if a.pty else "tcp", a.tcp or 0, spin=a.spin_us * 1e-6, decoder=decoder,
                   lockstep=a.lockstep)
    signal.signal(signal.SIGTERM, lambda *_: emu.stop())
    signal.signal(signal.SIGINT, lambda *_: emu.stop())
    signal.signal(signal.SIGUSR1, lambda *_: device.press_estop())
    print(f"{READY} url={emu.url}", flush=True)
    try:
        emu.run(a.seconds)
    finally:
        emu.close()
        print(
            f"emulator: {emu.samples} samples, {device.deadline_misses} deadline misses, "
            f"{emu.resyncs} resyncs, {device.late_commands} late commands, "
            f"{device.rx_errors} rx errors ({device.non_finite} non-finite), "
            f"{device.busy_refusals} busy refusals",
            file=sys.stderr, flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
