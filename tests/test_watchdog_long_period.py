"""A control period longer than the device's watchdog, against the emulator in its own process.

With ``control_dt`` = 30 ms and the emulator's default 20 ms watchdog, one env step spans 30
device samples; the bridge must re-send the command after every sample it waits through
(``HardwareBackend._step``), or the device latches WATCHDOG within the first step. The other
hardware tests use a 500 ms watchdog and at most two samples per step, so they cannot see
this. ``test_bridge_timing.py`` checks the same rule on a virtual clock; this is the real
thing over TCP and real time.

A scheduling stall of this process longer than 20 ms (a loaded machine) also trips the
watchdog, rightly; so each case gets up to three attempts and passes on the first clean one.
A bridge that does not feed the watchdog trips at the first step of every attempt.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rip_env.hardware import protocol as P
from rip_env.hardware.bridge import HardwareBackend
from rip_env.hardware.errors import WatchdogTrippedError
from rip_env.hardware.faults import EmulatorProcess, emulator_process

pytestmark = pytest.mark.usefixtures("device_core")

UPRIGHT = np.array([0.0, 0.0, 0.02, 0.0])
STEPS, ATTEMPTS = 20, 3


@pytest.fixture(scope="module")
def emulator(device_core: str) -> Iterator[EmulatorProcess]:
    # the emulator's default watchdog (20 ms), unlike the other hardware tests
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "9") as e:
        yield e


@pytest.mark.parametrize("control_dt", [0.03])
def test_control_period_longer_than_the_watchdog_does_not_trip_it(
    emulator: EmulatorProcess, tmp_path: Path, control_dt: float
) -> None:
    with HardwareBackend(control_dt, emulator.url, place="emulator", settle_time=0.02,
                         timeout=0.5, log_path=tmp_path / "steps.csv") as b:
        assert b.hello is not None and b.hello.watchdog_timeout == pytest.approx(0.02)
        assert b.decimation == 30
        trips: list[str] = []
        for _ in range(ATTEMPTS):
            b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
            try:
                for k in range(STEPS):
                    m = b.step(0.0, 0.0)
                    assert m.flags & P.Flag.ENABLED and not m.flags & P.Flag.WATCHDOG
                break
            except WatchdogTrippedError as e:
                trips.append(f"step {k}: {e}")
        else:
            pytest.fail(f"the 20 ms watchdog tripped in all {ATTEMPTS} attempts: {trips}")
        # every step spanned 30 device samples
        assert m.time == pytest.approx(STEPS * control_dt, abs=0.05)
