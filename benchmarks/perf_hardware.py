"""Hardware-bridge speed: framing, the emulated firmware's sample, and the loop over loopback.

Rows (``run``), each against a baseline measured in the same process:

- ``framing: encode+decode one telemetry frame``: ``encode_frame`` + ``StreamDecoder.feed``
  with the ``cobs`` C extension, against the same with ``cobs``'s pure-Python implementation.
- ``emulator: Device.tick``: one firmware sample (safety rules, plant step, packing) against
  the ``SimBackend.step`` it wraps.
- ``bridge: HardwareBackend.step over TCP loopback``: per-step wall time at 1 kHz against the
  emulator in its own process, with the device-measured round trip (telemetry out → command
  in) and the fraction of late commands; budget = the 1 ms period.
- ``bridge: fault exit on a socket:// URL`` (motor-off command, fault row, flush, port closed:
  what every raised fault costs) and ``bridge: close()``, against pyserial's own ``close`` of a
  ``socket://`` port (which sleeps 300 ms); target ≤ 20 ms (issue 12).

Run ``python benchmarks/perf_hardware.py [--quick]``; the perf table imports ``run``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

import numpy as np

if __package__ in (None, ""):
    # Run as a script: make the checkout importable (``benchmarks`` is not installed).
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from benchmarks.timing import BUDGET_US, call_times_us, latency_fields


def _row(name: str, t_us: np.ndarray, baseline: np.ndarray | None, baseline_name: str = "", **extra: Any) -> dict[str, Any]:
    med = float(np.median(t_us))
    row: dict[str, Any] = {"name": name, **latency_fields(t_us, 3)}
    if baseline is not None:
        row["baseline"] = baseline_name
        row["baseline_median_us"] = round(float(np.median(baseline)), 3)
        row["ratio_vs_baseline"] = round(float(np.median(baseline)) / med, 2)
    row.update(extra)
    return row


def _framing_rows(n: int, repeats: int) -> list[dict[str, Any]]:
    from cobs.cobs import _cobs_py

    import rip_env.hardware.framing as F
    from rip_env.hardware import protocol as P

    payload = P.pack_telemetry(P.Telemetry(12345, 0xBEEF, 12_345_000, -120, 2047, 1.25, 0.3, 1.2,
                                           9876, 1, 0, 150, 0, 0, 0))
    dec = F.StreamDecoder()

    def c_path(_: Any) -> None:
        dec.feed(F.encode_frame(payload))

    t_c = call_times_us(c_path, [None] * n, repeats)
    saved = F.cobs
    try:
        F.cobs = _cobs_py  # type: ignore[assignment]
        dec_py = F.StreamDecoder()

        def py_path(_: Any) -> None:
            dec_py.feed(F.encode_frame(payload))

        t_py = call_times_us(py_path, [None] * n, repeats)
    finally:
        F.cobs = saved
    return [_row("framing: encode+decode one telemetry frame (cobs C extension)", t_c, t_py,
                 "pure-Python cobs")]


def _device_rows(n: int, repeats: int) -> list[dict[str, Any]]:
    from rip_env.backends.sim import SimBackend
    from rip_env.hardware import protocol as P
    from rip_env.hardware.emulator import Device, DeviceConfig
    from rip_env.params import PlantParams, SensorParams

    dev = Device(DeviceConfig(seed=0))
    cmd = P.pack_command(P.Command(1, 0, 0.0, 0.0, P.Mode.DISABLE))
    dev.handle(cmd, 0.0)
    t_dev = call_times_us(lambda _: dev.tick(), [None] * n, repeats)
    sim = SimBackend(PlantParams(), SensorParams(), 1e-3, 1e-3)
    sim.reset(np.random.default_rng(0), np.array([0.0, 0.0, np.pi, 0.0]), 0.0)
    t_sim = call_times_us(lambda _: sim.step(0.0, 0.0), [None] * n, repeats)
    return [_row("emulator: Device.tick (one firmware sample)", t_dev, t_sim, "SimBackend.step")]


def _loop_rows(seconds: float) -> list[dict[str, Any]]:
    from rip_env.hardware.bridge import HardwareBackend
    from rip_env.hardware.faults import emulator_process

    with emulator_process("--tcp", "0", "--test-commands", "--seed", "0", "--watchdog-ms", "500") as emu:
        with HardwareBackend(1e-3, emu.url, place="emulator", settle_time=0.05, timeout=1.0,
                             log_path=None) as b:
            b.reset(np.random.default_rng(0), np.array([0.0, 0.0, np.pi, 0.0]), 0.0)
            c0 = b.counters.snapshot()
            n = int(seconds * 1000)
            t = np.empty(n)
            clock = time.perf_counter_ns
            for k in range(n):
                t0 = clock()
                b.step(0.0, 0.0)
                t[k] = clock() - t0
            c1 = b.counters.snapshot()
            resp = np.asarray(b.response_us, dtype=float)
    samples = n + (c1["skipped"] - c0["skipped"]) + (c1["dropped"] - c0["dropped"])
    late = c1["late_commands"] - c0["late_commands"]
    # The step blocks for the next sample, so its median is the period; the period is the baseline.
    return [_row(
        "bridge: HardwareBackend.step over TCP loopback (emulator process, 1 kHz)", t / 1e3,
        np.full(1, BUDGET_US), "sample period",
        round_trip_p50_us=float(np.percentile(resp, 50)) if resp.size else None,
        round_trip_p99_us=float(np.percentile(resp, 99)) if resp.size else None,
        late_command_fraction=round(late / max(samples, 1), 5),
    )]


def _close_rows(n: int) -> list[dict[str, Any]]:
    import serial

    from rip_env.hardware.bridge import HardwareBackend
    from rip_env.hardware.errors import DeviceTimeoutError
    from rip_env.hardware.faults import emulator_process

    fail = np.empty(n)
    close = np.empty(n)
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "0", "--watchdog-ms", "500") as emu:
        for k in range(n):
            b = HardwareBackend(1e-3, emu.url, place="emulator", settle_time=0.01, timeout=1.0, log_path=None)
            b.reset(np.random.default_rng(0), np.array([0.0, 0.0, 0.02, 0.0]), 0.0)
            b.step(0.0, 0.0)
            t0 = time.perf_counter()
            b._fail(DeviceTimeoutError("benchmark"))  # the exit path of every raised fault
            fail[k] = time.perf_counter() - t0
            b.reset(np.random.default_rng(0), np.array([0.0, 0.0, 0.02, 0.0]), 0.0)
            b.step(0.0, 0.0)
            t0 = time.perf_counter()
            b.close()
            close[k] = time.perf_counter() - t0
        base = np.empty(3)
        for k in range(3):
            port = serial.serial_for_url(emu.url, timeout=0)
            time.sleep(0.05)
            t0 = time.perf_counter()
            port.close()
            base[k] = time.perf_counter() - t0
    return [
        _row("bridge: fault exit on a socket:// URL (zero+DISABLE, fault row, flush, close)", fail * 1e6, base * 1e6,
             "pyserial socket close", max_ms=round(float(fail.max()) * 1e3, 2)),
        _row("bridge: close() on a socket:// URL (zero+DISABLE, close)", close * 1e6, base * 1e6,
             "pyserial socket close", max_ms=round(float(close.max()) * 1e3, 2)),
    ]


def run(repeats: int = 5, quick: bool = False) -> list[dict[str, Any]]:
    """Rows of the module docstring. ``quick``: fewer calls and a 2 s loop (else 10 s)."""
    n = 2000 if quick else 20000
    rows = _framing_rows(n, repeats) + _device_rows(n // 4, repeats)
    rows += _loop_rows(2.0 if quick else 10.0)
    rows += _close_rows(5 if quick else 20)
    return rows


def main() -> None:
    """Print the rows of ``run`` as a markdown table and as JSON lines."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    p = argparse.ArgumentParser(description="hardware bridge speed")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    rows = run(repeats=args.repeats, quick=args.quick)
    print("| path | median µs | p99 µs | baseline | baseline median µs | ratio |")
    print("|---|---:|---:|---|---:|---:|")
    for r in rows:
        print(f"| {r['name']} | {r['median_us']} | {r['p99_us']} | {r.get('baseline', '')} | "
              f"{r.get('baseline_median_us', '')} | {r.get('ratio_vs_baseline', '')} |")
    for r in rows:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
