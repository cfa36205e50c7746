"""The byte link to the device: pyserial's ``serial_for_url`` with bounded reads and writes.

One code path for a USB CDC device (``/dev/ttyACM0``), a pseudo-terminal (``/dev/pts/N``,
the emulator with ``--pty``) and TCP (``socket://127.0.0.1:PORT``). The port is opened
non-blocking (pyserial ``timeout=0``); ``read`` waits in ``select`` on the port's file
descriptor for at most its timeout and then takes everything available in one call, so a
read never blocks longer than asked and never returns a byte at a time. pyserial errors are
translated into ``DeviceDisconnectedError`` / ``DeviceTimeoutError``.

A serial port or pty is opened exclusively (pyserial ``exclusive=True``: an advisory
``flock`` on POSIX; Windows opens ports exclusively anyway), so a second host process gets
``DeviceBusyError`` at once instead of silently sharing the stream. A TCP device refuses a
second client itself (BUSY, ``docs/protocol.md``).

``close`` of a ``socket://`` port does not use pyserial's, which sleeps 300 ms "to give the
server time": it half-closes the connection after the last write, drains what the device
still sends for at most ``SOCKET_LINGER`` until the device closes its side, and closes, so
the device reads every byte written before close (the DISABLE of a shutdown) and then EOF.
"""

from __future__ import annotations

import select
import socket
import time

import serial

from rip_env.hardware.errors import DeviceBusyError, DeviceDisconnectedError, DeviceTimeoutError

_CHUNK = 65536
SOCKET_LINGER = 0.005
"""Longest ``close`` of a ``socket://`` port waits for the device to close its side [s]."""


class Transport:
    """An open port.

    Parameters
    ----------
    url
        Anything ``serial.serial_for_url`` opens: a device path or ``socket://host:port``.
    baudrate
        Line rate [bit/s] for a real UART (ignored by USB CDC, ptys and sockets).
    write_timeout
        Longest a write may wait for room in the port's buffer [s] before ``DeviceTimeoutError``.
    """

    def __init__(self, url: str, baudrate: int = 921_600, write_timeout: float = 0.05) -> None:
        self.url = url
        self._socket_url = url.startswith("socket://")
        try:
            # Both timeouts 0 (non-blocking): the waits are ours, in select, with our deadlines.
            # pyserial's own write timeout also counts a stall after a complete write as a
            # timeout, which a loaded machine turns into spurious failures. ``exclusive`` is
            # honoured by the POSIX serial class and ignored by URL handlers (socket://).
            self._port = serial.serial_for_url(url, baudrate=baudrate, timeout=0, write_timeout=0,
                                               exclusive=True)
        except (serial.SerialException, OSError, ValueError) as e:
            if "exclusively lock" in str(e):
                raise DeviceBusyError(
                    f"could not open {url!r}: expected a port no other process holds, found it "
                    f"locked by another host ({e})"
                ) from e
            raise DeviceDisconnectedError(f"could not open {url!r}: expected a reachable port, found {e}") from e
        self._write_timeout = float(write_timeout)
        self._fd = self._port.fileno()
        if self._socket_url:
            # pyserial leaves Nagle's algorithm on; small frames would then wait for ACKs.
            # fromfd duplicates the descriptor, so closing the duplicate leaves the port open.
            s = socket.fromfd(self._fd, socket.AF_INET, socket.SOCK_STREAM)
            try:
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            finally:
                s.close()
        self.discard_input()

    @property
    def is_open(self) -> bool:
        return bool(self._port.is_open)

    def discard_input(self) -> None:
        """Drop whatever the port has buffered (stale frames from before we opened it)."""
        try:
            self._port.reset_input_buffer()
        except (serial.SerialException, OSError) as e:
            raise DeviceDisconnectedError(f"{self.url}: expected an open port, found {e}") from e

    def write(self, data: bytes) -> None:
        """Send ``data``, blocking at most ``write_timeout``."""
        view = memoryview(data)
        deadline = time.perf_counter() + self._write_timeout
        try:
            while view:
                remaining = deadline - time.perf_counter()
                _, ready, _ = select.select([], [self._fd], [], max(0.0, remaining))
                if ready:
                    view = view[self._port.write(view) or 0:]
                if view and (not ready or remaining <= 0.0):
                    raise DeviceTimeoutError(
                        f"{self.url}: expected the write of {len(data)} bytes to complete within "
                        f"{self._write_timeout} s, found {len(view)} bytes still waiting"
                    )
        except (serial.SerialException, OSError, ValueError) as e:
            raise DeviceDisconnectedError(f"{self.url}: expected a writable port, found {e}") from e

    def read(self, timeout: float) -> bytes:
        """All bytes available within ``timeout`` [s] (b"" if none came)."""
        try:
            ready, _, _ = select.select([self._fd], [], [], max(timeout, 0.0))
            if not ready:
                return b""
            data = self._port.read(_CHUNK)
        except (serial.SerialException, OSError, ValueError) as e:
            raise DeviceDisconnectedError(f"{self.url}: expected a readable port, found {e}") from e
        if not data and not self._socket_url:
            # A tty that selects readable but gives nothing has hung up.
            raise DeviceDisconnectedError(f"{self.url}: expected data after select, found a hang-up")
        return data

    def close(self) -> None:
        """Close the port (idempotent; errors while closing are not raised)."""
        sock = getattr(self._port, "_socket", None)
        if self._socket_url and isinstance(sock, socket.socket):
            self._close_socket(sock)
            return
        try:
            self._port.close()
        except (serial.SerialException, OSError):
            # Closing a port whose device vanished can fail; it is closed either way.
            pass
        if isinstance(sock, socket.socket):
            # pyserial's socket handler skips close() when shutdown() fails (the peer is
            # already gone), leaking the socket; close it ourselves (a no-op if closed).
            sock.close()

    def _close_socket(self, sock: socket.socket) -> None:
        # Half-close first: the device gets everything written so far, then EOF, and drops
        # the session (motor off). Closing with unread input would send a reset instead, and
        # a reset may overtake the last frames on their way, so drain until the device closes
        # its side (loopback: well under a millisecond), at most SOCKET_LINGER.
        try:
            sock.shutdown(socket.SHUT_WR)
            end = time.perf_counter() + SOCKET_LINGER
            while True:
                remaining = end - time.perf_counter()
                if remaining <= 0.0:
                    break
                ready, _, _ = select.select([sock], [], [], remaining)
                if ready and not sock.recv(_CHUNK):
                    break
        except OSError:
            # The peer is gone already (reset, unreachable): nothing more to deliver.
            pass
        sock.close()
        self._port._socket = None  # type: ignore[attr-defined]
        self._port.is_open = False
