"""Test support: the emulator as a subprocess, and a fault-injecting TCP relay.

``emulator_process(*args)`` starts ``python -m rip_env.hardware.emulator`` with ``args``, waits
for its READY line and yields an ``EmulatorProcess`` (its ``url``); on exit it terminates the
process (SIGTERM, then SIGKILL after a grace period) whatever happened.

``FaultProxy(upstream_url)`` listens on 127.0.0.1 (``proxy.url`` is what the bridge opens) and
relays one client to the upstream device. Device-to-host bytes are cut into frames at the
0x00 delimiters (no decoding needed) so that whole frames can be corrupted, dropped,
duplicated, reordered, truncated, split or held back and sent in one burst; both directions are
also decoded on the side, so a test can read back every command the bridge sent
(``proxy.commands``) and every telemetry frame the device sent (``proxy.telemetry``, faults
not applied). The relay runs in a
daemon thread; ``close()`` stops it. Loopback only.

``ScriptedDevice()`` is the emulated firmware in a thread of the test process, without a clock
(one sample per command received), whose outgoing frames a test scripts: fast, deterministic
exchanges for the malformed-input corpus and for frames a real device would never send.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from rip_env.errors import InvalidOptionError
from rip_env.hardware import protocol as P
from rip_env.hardware.framing import DELIMITER, StreamDecoder, encode_frame

@dataclass
class EmulatorProcess:
    """A running emulator subprocess."""

    process: subprocess.Popen[str]
    url: str
    """What the bridge opens: ``socket://127.0.0.1:PORT`` or ``/dev/pts/N``."""

    def press_estop(self) -> None:
        """Press the emulator's e-stop button (SIGUSR1)."""
        self.process.send_signal(signal.SIGUSR1)



_core = "python"
"""Device logic that ``emulator_process``, ``make_device`` and ``ScriptedDevice`` use."""


def use_core(core: str) -> None:
    """Select the device logic of the test helpers: "python" (``emulator.Device``) or "c"
    (the firmware core, ``ccore.CDevice``); the emulator gets ``--core``."""
    from rip_env.hardware.emulator import CORES

    global _core
    if core not in CORES:
        raise InvalidOptionError(f"core: expected one of {', '.join(CORES)}, found {core!r}")
    _core = core


def current_core() -> str:
    """The device logic selected by ``use_core`` ("python" unless changed)."""
    return _core


def make_device(config: Any = None, params: Any = None, sensors: Any = None) -> Any:
    """A device of the selected core: ``emulator.Device`` or ``ccore.CDevice`` (same interface)."""
    if _core == "c":
        from rip_env.hardware.ccore import CDevice

        return CDevice(config, params, sensors)
    from rip_env.hardware.emulator import Device

    return Device(config, params, sensors)


@contextmanager
def emulator_process(*args: str, ready_timeout: float = 60.0) -> Iterator[EmulatorProcess]:
    """Run the emulator with command-line ``args`` for the duration of the ``with`` block
    (with ``--core`` of ``use_core`` unless ``args`` name one).

    Raises ``TimeoutError`` if it does not print its READY line within ``ready_timeout`` [s].
    """
    from rip_env.hardware.emulator import READY

    if "--core" not in args:
        args = (*args, "--core", _core)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    p = subprocess.Popen(
        [sys.executable, "-m", "rip_env.hardware.emulator", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    try:
        ready, _, _ = select.select([p.stdout], [], [], ready_timeout)
        line = p.stdout.readline() if ready and p.stdout is not None else ""
        if not line.startswith(READY):
            # If it died (stdout at EOF), its traceback explains why; once it has exited,
            # reading its stderr cannot block.
            if ready and not line:
                try:
                    p.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    pass
            err = p.stderr.read() if p.poll() is not None and p.stderr is not None else ""
            raise TimeoutError(
                f"emulator: expected {READY!r} within {ready_timeout} s, found {line!r} "
                f"(exit code {p.poll()}) {err[-2000:]}"
            )
        yield EmulatorProcess(p, line.split("url=", 1)[1].strip())
    finally:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5.0)
        if p.stdout is not None:
            p.stdout.close()
        if p.stderr is not None:
            p.stderr.close()


FAULTS = ("corrupt", "drop", "duplicate", "reorder", "truncate", "split", "burst")
"""Per-frame faults on the device-to-host stream, each armed for a number of frames ("burst":
the frames are held and written together after the last of them, as a stalled host reads them)."""


@dataclass
class _Armed:
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FAULTS, 0))
    applied: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FAULTS, 0))


def _parse_url(url: str) -> tuple[str, int]:
    if not url.startswith("socket://"):
        raise InvalidOptionError(f"upstream: expected 'socket://127.0.0.1:PORT', found {url!r}")
    host, _, port = url[len("socket://"):].rpartition(":")
    if host not in ("127.0.0.1", "localhost"):
        raise InvalidOptionError(f"upstream: expected a loopback host, found {host!r}")
    return "127.0.0.1", int(port)


class FaultProxy:
    """Relay with injectable faults (see the module docstring).

    Parameters
    ----------
    upstream
        ``socket://127.0.0.1:PORT`` of the device (the emulator).
    """

    def __init__(self, upstream: str) -> None:
        self._upstream = _parse_url(upstream)
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", 0))
        self._listener.listen(1)
        self.url = f"socket://127.0.0.1:{self._listener.getsockname()[1]}"
        self._lock = threading.Lock()
        self._armed = _Armed()
        self._silent = False
        self._blocked = False
        self._to_device: list[bytes] = []
        self._to_host: list[bytes] = []
        self._disconnect = False
        self._stop = False
        self._held: bytes | None = None
        self._buf = bytearray()
        self._burst: list[bytes] = []
        self._cmd_decoder = StreamDecoder()
        self._tel_decoder = StreamDecoder()
        self.commands: list[tuple[float, P.Command]] = []
        """(time.perf_counter s, command) of every valid command the bridge sent."""
        self.telemetry: list[P.Telemetry] = []
        """Every telemetry frame the device sent while not silenced, in order, before faults."""
        self.frames_to_host = 0
        self._thread = threading.Thread(target=self._run, name="fault-proxy", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ controls
    def arm(self, fault: str, frames: int = 1) -> None:
        """Apply ``fault`` (one of ``FAULTS``) to each of the next ``frames`` device frames."""
        if fault not in FAULTS:
            raise InvalidOptionError(f"fault: expected one of {FAULTS}, found {fault!r}")
        with self._lock:
            self._armed.counts[fault] += frames

    def applied(self, fault: str) -> int:
        """How many frames ``fault`` has been applied to."""
        with self._lock:
            return self._armed.applied[fault]

    def pending(self, fault: str) -> int:
        """Frames ``fault`` is still armed for."""
        with self._lock:
            return self._armed.counts[fault]

    def silence(self, on: bool = True) -> None:
        """Stop (or resume) relaying device-to-host bytes: a device that goes silent."""
        self._silent = on

    def block_commands(self, on: bool = True) -> None:
        """Stop (or resume) relaying host-to-device bytes: the device stops hearing the host."""
        self._blocked = on

    def inject_to_host(self, data: bytes) -> None:
        """Send raw ``data`` to the host between two frames (line noise, forged frames)."""
        with self._lock:
            self._to_host.append(bytes(data))

    def inject_to_device(self, payload: bytes) -> None:
        """Send one framed ``payload`` to the device (e.g. an ``EmulatorCommand``)."""
        with self._lock:
            self._to_device.append(encode_frame(payload))

    def disconnect(self) -> None:
        """Close both connections (a pulled cable)."""
        self._disconnect = True

    def close(self) -> None:
        """Stop the relay thread and close every socket."""
        self._stop = True
        self._thread.join(timeout=2.0)
        self._listener.close()

    def __enter__(self) -> FaultProxy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ relay
    def _take(self, fault: str) -> bool:
        a = self._armed
        if a.counts[fault] > 0:
            a.counts[fault] -= 1
            a.applied[fault] += 1
            return True
        return False

    def _frames_out(self, frame: bytes, client: socket.socket) -> None:
        """Send one device frame (with its delimiter) to the host, faults applied."""
        with self._lock:
            if self._take("drop"):
                return
            if self._take("corrupt"):
                b = bytearray(frame)
                i = len(b) // 2
                # XOR with a value that cannot turn the byte into a delimiter.
                b[i] ^= 0x55 if b[i] != 0x55 else 0xAA
                frame = bytes(b)
            if self._held is not None:
                held, self._held = self._held, None
                out = [frame, held]
            elif self._take("reorder"):
                self._held = frame
                return
            else:
                out = [frame]
            if self._take("duplicate"):
                out.append(out[-1])
            if self._take("burst"):
                self._burst += out
                if self._armed.counts["burst"] > 0:
                    return
                out, self._burst = [b"".join(self._burst)], []
            split = self._take("split")
            truncate = self._take("truncate")
        for f in out:
            if truncate:
                client.sendall(f[: len(f) // 2])
                truncate = False
                continue
            if split:
                client.sendall(f[: len(f) // 2])
                time.sleep(0.001)
                client.sendall(f[len(f) // 2:])
                split = False
                continue
            client.sendall(f)
            self.frames_to_host += 1

    def _from_host(self, data: bytes, up: socket.socket) -> None:
        """Record the commands in ``data`` and relay it to the device (unless blocked)."""
        now = time.perf_counter()
        for payload in self._cmd_decoder.feed(data):
            try:
                f = P.parse(payload)
            except P.MalformedFrameError:
                continue
            if isinstance(f, P.Command):
                self.commands.append((now, f))
        if not self._blocked:
            up.sendall(data)

    def _drain_host(self, client: socket.socket, up: socket.socket) -> None:
        """Relay what the host sent and the relay has not read yet, once its side is gone."""
        try:
            client.settimeout(0.0)
            while True:
                data = client.recv(65536)
                if not data:
                    return
                self._from_host(data, up)
        except OSError:
            # Nothing left to read (or the device is gone too).
            return

    def _run(self) -> None:
        self._listener.settimeout(0.05)
        client: socket.socket | None = None
        while not self._stop and client is None:
            try:
                client, _ = self._listener.accept()
            except TimeoutError:
                continue
        if client is None:
            return
        up = socket.create_connection(self._upstream, timeout=2.0)
        for s in (client, up):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.settimeout(None)
        try:
            while not self._stop and not self._disconnect:
                with self._lock:
                    to_dev, self._to_device = self._to_device, []
                    to_host, self._to_host = self._to_host, []
                for d in to_dev:
                    up.sendall(d)
                for d in to_host:
                    client.sendall(d)
                ready, _, _ = select.select([client, up], [], [], 0.005)
                if up in ready:
                    data = up.recv(65536)
                    if not data:
                        break
                    if not self._silent:
                        self._buf += data
                        while True:
                            i = self._buf.find(DELIMITER)
                            if i < 0:
                                break
                            frame = bytes(self._buf[: i + 1])
                            del self._buf[: i + 1]
                            for payload in self._tel_decoder.feed(frame):
                                try:
                                    t = P.parse(payload)
                                except P.MalformedFrameError:
                                    continue
                                if isinstance(t, P.Telemetry):
                                    self.telemetry.append(t)
                            self._frames_out(frame, client)
                if client in ready:
                    data = client.recv(65536)
                    if not data:
                        break
                    self._from_host(data, up)
        except OSError:
            # Either side went away; the relay ends like a cable would, which still delivers
            # the bytes the host sent before it closed (a host that sends DISABLE and closes
            # while telemetry is still coming in makes the send above fail first).
            self._drain_host(client, up)
        finally:
            for s in (client, up):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    # Already reset by the peer: nothing left to shut down.
                    pass
                s.close()


class ScriptedDevice:
    """The emulated firmware in a thread of this process, in lockstep with the host, on TCP.

    No clock: every valid COMMAND received runs one ``Device`` sample at once and sends its
    telemetry, so a test drives thousands of exchanges in a second, deterministically, and
    the watchdog never trips (one sample per command). A test scripts what goes out:

    - ``inject(data)``: raw bytes written to the host just before the next telemetry frame
      (malformed input, forged frames);
    - ``telemetry``: a function of each ``Telemetry`` frame returning the frames to send in
      its place (e.g. a NaN copy, then the frame itself), or ``None`` for the frame itself;
    - ``hello``: a function of the HELLO the device announces returning the one to send;
    - ``device.seq`` may be set before the host connects (e.g. near 2³² to test the wrap).

    Parameters
    ----------
    device
        The firmware (default: ``make_device(DeviceConfig(test_commands=True, seed=0))``, the
        core of ``use_core``).
    """

    def __init__(self, device: Any = None, *, telemetry: Any = None, hello: Any = None) -> None:
        from rip_env.hardware.emulator import DeviceConfig

        self.device = device if device is not None else make_device(DeviceConfig(test_commands=True, seed=0))
        self.device.outbox.clear()
        self.telemetry_hook = telemetry
        self.hello_hook = hello
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", 0))
        self._listener.listen(1)
        self.url = f"socket://127.0.0.1:{self._listener.getsockname()[1]}"
        self._lock = threading.Lock()
        self._inject: list[bytes] = []
        self._stop = False
        self.sent: list[P.Telemetry] = []
        """Every telemetry frame the device produced (before the hook), in order."""
        self.commands: list[P.Command] = []
        """Every valid command received."""
        self.sessions = 0
        """Connections accepted."""
        self.error: BaseException | None = None
        """What ended the thread abnormally (a test should assert it is None)."""
        self._thread = threading.Thread(target=self._run, name="scripted-device", daemon=True)
        self._thread.start()

    def inject(self, data: bytes) -> None:
        """Write ``data`` to the host before the next telemetry frame."""
        with self._lock:
            self._inject.append(bytes(data))

    def close(self) -> None:
        """Stop the thread and close the sockets."""
        self._stop = True
        self._thread.join(timeout=2.0)
        self._listener.close()

    def __enter__(self) -> ScriptedDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _send_outbox(self, conn: socket.socket) -> None:
        for payload in self.device.outbox:
            h = P.parse(payload)
            if isinstance(h, P.Hello) and self.hello_hook is not None:
                h = self.hello_hook(h)
                payload = P.pack_hello(h) if isinstance(h, P.Hello) else h
            conn.sendall(encode_frame(payload))
        self.device.outbox.clear()

    def _sample(self, conn: socket.socket) -> None:
        payload = self.device.tick()
        t = P.parse(payload)
        assert isinstance(t, P.Telemetry)  # the device packs its own frames
        self.sent.append(t)
        out = self.telemetry_hook(t) if self.telemetry_hook is not None else None
        with self._lock:
            data, self._inject = b"".join(self._inject), []
        if out is None:
            data += encode_frame(payload)
        else:
            data += b"".join(encode_frame(f if isinstance(f, bytes) else P.pack_telemetry(f)) for f in out)
        conn.sendall(data)

    def _serve(self, conn: socket.socket) -> None:
        decoder = StreamDecoder()
        while not self._stop:
            ready, _, _ = select.select([conn], [], [], 0.02)
            if not ready:
                continue
            data = conn.recv(65536)
            if not data:
                return
            now = time.perf_counter()
            for payload in decoder.feed(data):
                self.device.handle(payload, now)
                try:
                    frame = P.parse(payload)
                except P.MalformedFrameError:
                    continue
                self._send_outbox(conn)
                if isinstance(frame, P.Command):
                    self.commands.append(frame)
                    self._sample(conn)
                    self.device.sent(time.perf_counter())

    def _run(self) -> None:
        self._listener.settimeout(0.02)
        try:
            while not self._stop:
                try:
                    conn, _ = self._listener.accept()
                except TimeoutError:
                    continue
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self.sessions += 1
                try:
                    self._serve(conn)
                except OSError:
                    # The host went away mid-write: wait for the next session.
                    pass
                finally:
                    self.device.disconnect()
                    conn.close()
        except BaseException as e:  # reported to the test through ``error``
            self.error = e
