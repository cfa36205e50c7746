"""Step log of the hardware bridge: one CSV row per exchange with the device.

The file starts with ``# rip-env hardware step log v1`` and a header row; columns
(``COLUMNS``, documented in ``docs/hardware.md``):

==================  ======  ====================================================================
column              unit    meaning
==================  ======  ====================================================================
host_time           s       host ``time.perf_counter`` since the log opened
event               —       ``reset`` (first sample of an episode), ``step``, ``wait`` (a reset
                            procedure sample), ``fault`` (the row written when a fault raised)
seq                 —       telemetry sequence number
device_time         s       device time since boot
theta1              rad     arm angle from the encoder
theta2              rad     pendulum angle, wrapped, 0 upright
current             A       measured motor current
extension           m       measured extension
setpoint            A       current the device applied (after its safety rules)
ack                 —       sequence number of the command in force at the device
flags               —       telemetry status bits (``rip_env.hardware.protocol.Flag``)
fault               —       fault code (``rip_env.hardware.protocol.Fault``)
cmd_seq             —       sequence number of the command sent in this step
cmd_current         A       current command sent (after host clamping)
cmd_extension       m       extension setpoint sent
rtt_us              µs      host round trip: command sent → telemetry answering it received
response_us         µs      device-measured telemetry → command response time
skipped             —       telemetry frames that arrived but were superseded in this step
note                —       exception text on a ``fault`` row
==================  ======  ====================================================================

Rows go through a 1 MiB buffer; ``flush()`` is called on close and on every fault.
"""

from __future__ import annotations

import csv
import io
import os
import time
from typing import Any

COLUMNS = (
    "host_time", "event", "seq", "device_time", "theta1", "theta2", "current", "extension",
    "setpoint", "ack", "flags", "fault", "cmd_seq", "cmd_current", "cmd_extension", "rtt_us",
    "response_us", "skipped", "note",
)
HEADER = "# rip-env hardware step log v1"


class StepLog:
    """Appends rows to ``path`` (a new file; an existing one is replaced)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self._file: io.TextIOWrapper | None = open(  # noqa: SIM115 - closed by close()
            self.path, "w", newline="", buffering=1 << 20, encoding="utf-8"
        )
        self._file.write(HEADER + "\n")
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)
        self._t0 = time.perf_counter()
        self.rows = 0

    def row(self, event: str, values: tuple[Any, ...], note: str = "") -> None:
        """One row: ``values`` are the columns from ``seq`` to ``skipped`` in order."""
        if self._file is None:
            return
        self._writer.writerow((f"{time.perf_counter() - self._t0:.6f}", event, *values, note))
        self.rows += 1

    def flush(self) -> None:
        """Write buffered rows to the OS."""
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._file is not None:
            self._file.flush()
            self._file.close()
            self._file = None
