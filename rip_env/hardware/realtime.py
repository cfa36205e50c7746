"""Real-time scheduling for the emulator and the host loop (Linux ``SCHED_FIFO``).

A 1 kHz loop in a user process is at the mercy of the scheduler: on a loaded machine a
time-shared process is routinely descheduled for milliseconds, far longer than a period.
``SCHED_FIFO`` lets the loop pre-empt time-shared work, as firmware's timer interrupt does.
It needs root or ``CAP_SYS_NICE`` (or an ``rtprio`` limit); without them the loop runs
time-shared and counts its deadline misses. The kernel's RT throttling (by default 95 % of
each second) still keeps a runaway loop from locking up a core.
"""

from __future__ import annotations

import os
import sys


def request_realtime(priority: int = 50) -> bool:
    """Put the calling process under ``SCHED_FIFO`` at ``priority`` (1-99); True on success.

    On failure (no permission, not Linux) the process keeps its policy and a note goes to
    stderr: the caller carries on with ordinary scheduling.
    """
    if not hasattr(os, "sched_setscheduler"):
        print("realtime: SCHED_FIFO is not available on this platform", file=sys.stderr)
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as e:
        print(f"realtime: expected SCHED_FIFO priority {priority}, found it refused ({e})", file=sys.stderr)
        return False
    return True
