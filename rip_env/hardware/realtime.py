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


def pin_to_cpus(cpus: set[int]) -> None:
    """Run the calling process on ``cpus`` only (``os.sched_setaffinity``).

    The emulator stands for a device with its own processor; on a host that shares its cores
    with it, the kernel wakes the emulator on the core of the process that sent it a frame
    (wake-affine), so the host's ``send`` waits while the emulator runs its sample. Pinning the
    two to different cores (``--cpu`` of the emulator, ``--pin`` of
    benchmarks/hardware_loopback.py) keeps them apart.

    Raises ``InvalidOptionError`` if ``cpus`` is empty, names a CPU this machine does not have
    or the kernel refuses (a cpuset), or the platform has no affinity call. (A child process
    inherits its parent's affinity, so CPUs outside the current affinity are allowed.)
    """
    from rip_env.errors import InvalidOptionError

    if not hasattr(os, "sched_setaffinity"):
        raise InvalidOptionError("cpu affinity: expected Linux (os.sched_setaffinity), found none")
    n = os.cpu_count() or 1
    if not cpus or not all(isinstance(c, int) and 0 <= c < n for c in cpus):
        raise InvalidOptionError(f"cpu affinity: expected CPUs in 0..{n - 1}, found {sorted(cpus)}")
    try:
        os.sched_setaffinity(0, cpus)
    except OSError as e:
        raise InvalidOptionError(f"cpu affinity: expected CPUs {sorted(cpus)} allowed, found them refused ({e})") from e
