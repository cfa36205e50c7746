"""The emulator's ``--lockstep`` test mode, in its own process over TCP.

A host that answers every telemetry frame, however slowly, gets no late commands and no
skipped frames in lockstep, where the real-time emulator flags them (the control case, run
in the same test, shows the slow host is really slow). A host that goes silent still trips
the watchdog: lockstep never keeps the motor on for a host that has stopped answering.
The end-to-end commissioning test (``test_commission_e2e.py``) runs in this mode so that a
loaded CI machine cannot starve the plant of commands.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from rip_env.hardware import protocol as P
from rip_env.hardware.bridge import HardwareBackend
from rip_env.hardware.errors import WatchdogTrippedError
from rip_env.hardware.faults import emulator_process

pytestmark = pytest.mark.usefixtures("device_core")

UPRIGHT = np.array([0.0, 0.0, 0.02, 0.0])
HOST_DELAY = 0.003  # [s] a host three times slower than the 1 ms sample
STEPS = 150


def _slow_run(url: str, tmp_path: Path) -> tuple[dict[str, int], float]:
    with HardwareBackend(0.001, url, place="emulator", settle_time=0.02, timeout=1.0,
                         log_path=tmp_path / "steps.csv") as b:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        c0 = b.counters.snapshot()
        t0 = b.step(0.0, 0.0).time
        for _ in range(STEPS):
            time.sleep(HOST_DELAY)
            m = b.step(0.0, 0.0)
        c1 = b.counters.snapshot()
        return {k: c1[k] - c0[k] for k in ("late_commands", "skipped", "device_deadline_misses")}, m.time - t0


@pytest.mark.parametrize("lockstep", [True, False], ids=["lockstep", "real-time"])
def test_a_slow_host_is_late_only_in_real_time(tmp_path: Path, lockstep: bool) -> None:
    args = ("--tcp", "0", "--test-commands", "--watchdog-ms", "500", "--seed", "3")
    with emulator_process(*args, *(("--lockstep",) if lockstep else ())) as emu:
        counts, device_span = _slow_run(emu.url, tmp_path)
    if lockstep:
        assert counts == {"late_commands": 0, "skipped": 0, "device_deadline_misses": 0}
        # one device sample per host step, whatever the wall clock did
        assert device_span == pytest.approx(STEPS * 0.001, abs=1e-9)
    else:
        # at least 3 ms of wall time per step: the device ran about three samples per step
        assert counts["skipped"] + counts["late_commands"] >= STEPS
        assert device_span >= 2.0 * STEPS * 0.001


def test_a_silent_host_still_trips_the_watchdog_in_lockstep(tmp_path: Path) -> None:
    with emulator_process("--tcp", "0", "--test-commands", "--lockstep", "--watchdog-ms", "100",
                          "--seed", "4") as emu:
        with HardwareBackend(0.001, emu.url, place="emulator", settle_time=0.02, timeout=1.0,
                             log_path=tmp_path / "steps.csv") as b:
            b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
            for _ in range(20):
                m = b.step(0.0, 0.0)
            assert m.flags & P.Flag.ENABLED
            time.sleep(0.5)  # silent for five watchdog timeouts
            with pytest.raises(WatchdogTrippedError):
                for _ in range(5):
                    b.step(0.0, 0.0)
