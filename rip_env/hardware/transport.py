"""The byte link to the device: pyserial's ``serial_for_url`` with bounded reads and writes.

One code path for a USB CDC device (``/dev/ttyACM0``), a pseudo-terminal (``/dev/pts/N``,
the emulator with ``--pty``) and TCP (``socket://127.0.0.1:PORT``). The port is opened
non-blocking (pyserial ``timeout=0``); ``read`` waits in ``select`` on the port's file
descriptor for at most its timeout and then takes everything available in one call, so a
read never blocks longer than asked and never returns a byte at a time. pyserial errors are
translated into ``DeviceDisconnectedError`` / ``DeviceTimeoutError``.
"""

from __future__ import annotations

import select
import socket
import time

import serial

from rip_env.hardware.errors import DeviceDisconnectedError, DeviceTimeoutError

_CHUNK = 65536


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
        try:
            # Both timeouts 0 (non-blocking): the waits are ours, in select, with our deadlines.
            # pyserial's own write timeout also counts a stall after a complete write as a
            # timeout, which a loaded machine turns into spurious failures.
            self._port = serial.serial_for_url(url, baudrate=baudrate, timeout=0, write_timeout=0)
        except (serial.SerialException, OSError, ValueError) as e:
            raise DeviceDisconnectedError(f"could not open {url!r}: expected a reachable port, found {e}") from e
        self._write_timeout = float(write_timeout)
        self._fd = self._port.fileno()
        if url.startswith("socket://"):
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
        if not data and not self.url.startswith("socket://"):
            # A tty that selects readable but gives nothing has hung up.
            raise DeviceDisconnectedError(f"{self.url}: expected data after select, found a hang-up")
        return data

    def close(self) -> None:
        """Close the port (idempotent; errors while closing are not raised)."""
        # pyserial's socket handler skips close() when shutdown() fails (the peer is already
        # gone), leaking the socket; close it ourselves afterwards (a no-op if it was closed).
        sock = getattr(self._port, "_socket", None)
        try:
            self._port.close()
        except (serial.SerialException, OSError):
            # Closing a port whose device vanished can fail; it is closed either way.
            pass
        if isinstance(sock, socket.socket):
            sock.close()
