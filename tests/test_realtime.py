"""CPU pinning of the emulator and the loopback benchmark (``rip_env.hardware.realtime``)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from rip_env.errors import InvalidOptionError
from rip_env.hardware.faults import emulator_process
from rip_env.hardware.realtime import pin_to_cpus

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="Linux only")


def test_pin_refuses_no_cpu_and_cpus_the_machine_does_not_have() -> None:
    before = os.sched_getaffinity(0)
    n = os.cpu_count() or 1
    with pytest.raises(InvalidOptionError, match=rf"expected CPUs in 0\.\.{n - 1}, found \[\]"):
        pin_to_cpus(set())
    with pytest.raises(InvalidOptionError, match=rf"expected CPUs in 0\.\.{n - 1}, found \[{n}\]"):
        pin_to_cpus({n})
    assert os.sched_getaffinity(0) == before  # nothing changed


def test_emulator_runs_on_the_cpu_it_is_given() -> None:
    cpu = max(os.sched_getaffinity(0))
    with emulator_process("--tcp", "0", "--cpu", str(cpu)) as emu:
        assert os.sched_getaffinity(emu.process.pid) == {cpu}


def test_emulator_with_a_cpu_it_cannot_have_exits_with_the_reason() -> None:
    n = os.cpu_count() or 1
    p = subprocess.run(
        [sys.executable, "-m", "rip_env.hardware.emulator", "--tcp", "0", "--cpu", str(n)],
        capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 2
    assert f"cpu affinity: expected CPUs in 0..{n - 1}, found [{n}]" in p.stderr


def test_loopback_benchmark_pins_the_emulator_apart_and_gives_the_cpus_back(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # A short run of benchmarks/hardware_loopback.py --pin: it reports pinned figures (whatever
    # the timing on a loaded machine) and leaves this process on the CPUs it had.
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs 2 CPUs")
    from benchmarks.hardware_loopback import run_loopback

    before = os.sched_getaffinity(0)
    f = run_loopback(seconds=0.5, baseline_seconds=0.1, watchdog_ms=200.0, pin=True)
    assert os.sched_getaffinity(0) == before
    assert f["pinned"] is True and f["device_samples"] > 0 and f["timer_baseline"]
