"""Per-sample handling time of the C firmware core against the Python ``Device``
(``python -m benchmarks.perf_firmware [--samples N] [--repeats R]``).

One sample is what the device does per period apart from the plant: decode one wire COMMAND
that answers the previous TELEMETRY and act on it, apply the safety rules and encode the next
TELEMETRY frame. Three variants, timed in this process with ``time.perf_counter_ns`` (the first
two) or ``clock_gettime`` inside C (the third), each sample separately:

- ``python``: ``framing.StreamDecoder`` + ``emulator.Device`` (the emulator's ``--core python``);
- ``c_ctypes``: ``ccore.CStreamDecoder`` + ``ccore.CDevice`` (the emulator's ``--core c``: the
  C core plus the ctypes calls and Python glue around it);
- ``c_native``: the same C code driven by a loop in C (``firmware/src/host/rip_bench.c``): the
  core's own cost, what a microcontroller would pay (at its clock speed) without Python.

The plant is replaced by a stub returning a fixed measurement (in both Python variants), so only
the device logic and the framing are timed. Prints median and p99 [µs] per variant and the
ratios python / c_native and python / c_ctypes.
"""

from __future__ import annotations

import argparse
import ctypes as C
import time
from typing import Any

import numpy as np

from rip_env.backends.base import Measurement
from rip_env.hardware import ccore
from rip_env.hardware import protocol as P
from rip_env.hardware.emulator import Device, DeviceConfig
from rip_env.hardware.framing import StreamDecoder, encode_frame


class _StubPlant:
    """A plant that does not move: the timing excludes the physics."""

    def __init__(self, m: Measurement) -> None:
        self.m = m

    def step(self, current: float, extension: float) -> Measurement:
        return self.m

    def reset(self, *_: Any) -> Measurement:
        return self.m


def _time_python_like(device: Any, decoder: Any, n: int) -> np.ndarray:
    device.plant = _StubPlant(device.last)
    device.outbox.clear()
    device.tick()
    wires = [encode_frame(P.pack_command(P.Command(i + 1, i, 0.5, 0.1, P.Mode.ENABLE))) for i in range(n)]
    out = np.empty(n)
    clock = time.perf_counter_ns
    for i, w in enumerate(wires):
        t0 = clock()
        for payload in decoder.feed(w):
            device.handle(payload, 0.0)
        encode_frame(device.tick())
        out[i] = clock() - t0
    return out * 1e-3


def run(samples: int = 20_000, repeats: int = 3) -> list[dict[str, Any]]:
    """Rows {"name", "median_us", "p99_us", "n"} for the three variants (best median of
    ``repeats`` runs of ``samples`` samples each), plus the ratios."""
    cfg = DeviceConfig(seed=0, watchdog_timeout=10.0)
    lib = ccore.load()
    best: dict[str, np.ndarray] = {}
    for _ in range(repeats):
        runs = {
            "python": _time_python_like(Device(cfg), StreamDecoder(), samples),
            "c_ctypes": _time_python_like(ccore.CDevice(cfg), ccore.CStreamDecoder(), samples),
        }
        dev = ccore.CDevice(cfg)
        ns = (C.c_uint64 * samples)()
        if lib.rip_bench_samples(C.byref(dev._cfg), ns, samples) != 0:
            raise RuntimeError("rip_bench_samples refused the configuration")
        runs["c_native"] = np.frombuffer(ns, dtype=np.uint64).astype(float) * 1e-3
        for k, v in runs.items():
            if k not in best or np.median(v) < np.median(best[k]):
                best[k] = v
    rows = [{"name": k, "median_us": float(np.median(v)), "p99_us": float(np.percentile(v, 99)), "n": len(v)}
            for k, v in best.items()]
    py = rows[0]
    for r in rows[1:]:
        r["ratio_median"] = py["median_us"] / r["median_us"]
        r["ratio_p99"] = py["p99_us"] / r["p99_us"]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    rows = run(a.samples, a.repeats)
    print(f"{'variant':<10} {'median µs':>10} {'p99 µs':>10} {'python/this (median)':>21} {'(p99)':>7}")
    for r in rows:
        ratio = f"{r['ratio_median']:>21.1f} {r['ratio_p99']:>7.1f}" if "ratio_median" in r else f"{'1.0':>21} {'1.0':>7}"
        print(f"{r['name']:<10} {r['median_us']:>10.3f} {r['p99_us']:>10.3f} {ratio}")


if __name__ == "__main__":
    main()
