"""Hardware loop at 1 kHz against the emulator over loopback: deadline misses and round trips.

``python benchmarks/hardware_loopback.py [--seconds 60] [--agent fixed-lqr] [--pty] [--realtime] [--pin]
[--watchdog-ms 20] [--spin-us US] [--compare-spin] [--port URL] [--json PATH]``
``python benchmarks/hardware_loopback.py --oversleep`` (how the default spin margin was chosen)

Starts the emulator (TCP on 127.0.0.1, or a pty with ``--pty``; ``--port`` uses one already
running with ``--test-commands``), runs the agent through ``agents.deploy`` for ``--seconds``
of wall time and reports:

- deadline misses: device samples flagged COMMAND_LATE (the host's command for a sample did not
  reach the device before the next one), as a fraction of the samples; target ≤ 0.1 %;
- the emulator's own deadline misses (a sample started more than half a period late);
- round trip through the host, measured by the device on one clock: telemetry frame sent →
  the command answering it received (transport both ways + bridge + agent); target
  p99 ≤ 500 µs, half the period;
- host command → acknowledging telemetry [µs]: the device is the clock, so this is the rest
  of the period after the command arrived (≈ period − round trip) and is reported for
  completeness, not against the target.

First, for ``--baseline-seconds`` (10) each, two bare 1 kHz timer loops with nothing else
measure the floor this machine's scheduler allows (periods started more than half a period
late), under the same scheduling policy: ``sleep`` (``select`` until the deadline: the bare
sleep timer) and ``sleep+spin`` (``select`` until 200 µs before it, then a spin: the emulator's
wait). The host loop waits with the bridge's sleep-then-poll wait (``--spin-us``, default the
bridge's ``SPIN_DEFAULT``); ``--compare-spin`` runs it a second time with ``--spin-us 0`` (sleep
only), so both are measured in the same run.

``--oversleep`` measures how late ``select`` with a 0.5 ms timeout returns (p50/p90/p99/max):
the wake-up latency that the spin margin has to cover.

``--realtime`` runs both processes under SCHED_FIFO (``rip_env.hardware.realtime``; needs root
or CAP_SYS_NICE). Without it a loaded machine's scheduler dominates the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import asdict
from typing import Any

if __package__ in (None, ""):
    # Run as a script: import this checkout (``benchmarks`` is not installed).
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

TARGET_MISS_FRACTION = 1e-3
TARGET_P99_US = 500.0


def oversleep(n: int = 5000, timeout: float = 5e-4) -> dict[str, float]:
    """How late ``select`` with ``timeout`` [s] returns [µs] (percentiles over ``n`` sleeps)."""
    import select
    import time

    import numpy as np

    r, w = os.pipe()
    late = np.empty(n)
    try:
        for k in range(n):
            t0 = time.perf_counter()
            select.select([r], [], [], timeout)
            late[k] = time.perf_counter() - t0 - timeout
    finally:
        os.close(r)
        os.close(w)
    p50, p90, p99 = np.percentile(late * 1e6, [50, 90, 99])
    return {"timeout_us": timeout * 1e6, "p50_us": round(float(p50), 1), "p90_us": round(float(p90), 1),
            "p99_us": round(float(p99), 1), "max_us": round(float(late.max() * 1e6), 1), "n": n}


def timer_baseline(seconds: float = 10.0, period: float = 1e-3, spin: float = 2e-4) -> dict[str, float]:
    """What this machine allows: a bare 1 kHz loop that waits for each period with ``select``
    until ``spin`` [s] before it and then spins (``spin=0``: the bare sleep timer), and does
    nothing else. Returns the fraction of periods started more than half a period late (the
    emulator's deadline-miss rule) and lateness percentiles [µs]."""
    import gc
    import select
    import time

    import numpy as np

    r, w = os.pipe()
    n = max(1, int(seconds / period))
    late = np.empty(n)
    gc.collect()
    deadline = time.perf_counter()
    try:
        for k in range(n):
            deadline += period
            while True:
                now = time.perf_counter()
                remaining = deadline - now
                if remaining <= 0.0:
                    break
                select.select([r], [], [], remaining - spin if remaining > spin else 0.0)
            late[k] = now - deadline
            if now - deadline > 5 * period:
                deadline = now
    finally:
        os.close(r)
        os.close(w)
    us = late * 1e6
    p50, p99, p999 = np.percentile(us, [50, 99, 99.9])
    return {"miss_fraction": float(np.mean(late > 0.5 * period)), "p50_us": round(float(p50), 1),
            "p99_us": round(float(p99), 1), "p99.9_us": round(float(p999), 1), "max_us": round(float(us.max()), 1)}


def run_loopback(
    seconds: float = 60.0,
    agent: str = "fixed-lqr",
    link: str = "tcp",
    realtime: bool = False,
    port: str | None = None,
    timeout: float = 1.0,
    baseline_seconds: float = 10.0,
    watchdog_ms: float = 20.0,
    spin: float | None = None,
    pin: bool = False,
    _device_cpu: int | None = None,
) -> dict[str, Any]:
    """Run the loop and return the figures (and the full deploy report under ``report``).

    ``timeout``: the bridge's read timeout [s]; longer than its 50 ms default so that a stall of
    a loaded machine is measured (as misses) rather than ending the run. ``spin``: the bridge's
    sleep-then-poll margin [s] (None: its default). ``pin``: the emulator on the last CPU this
    process may use, this process (baselines and host loop) on the others
    (``rip_env.hardware.realtime.pin_to_cpus``: a device has its own processor).
    """
    from rip_env.hardware.bridge import SPIN_DEFAULT

    from agents.deploy import deploy
    from rip_env.hardware.faults import emulator_process

    device_cpu = None
    if pin:
        from rip_env.hardware.realtime import pin_to_cpus

        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) < 2:
            raise ValueError(f"pin: expected at least 2 CPUs to keep apart, found {cpus}")
        device_cpu = cpus[-1]
        pin_to_cpus(set(cpus[:-1]))
        try:
            return run_loopback(seconds, agent, link, realtime, port, timeout, baseline_seconds,
                                watchdog_ms, spin, pin=False, _device_cpu=device_cpu)
        finally:
            os.sched_setaffinity(0, set(cpus))  # this process's CPUs as before
    device_cpu = _device_cpu
    if realtime:
        from rip_env.hardware.realtime import request_realtime

        request_realtime()
    baseline = {"sleep": timer_baseline(baseline_seconds, spin=0.0),
                "sleep+spin": timer_baseline(baseline_seconds, spin=2e-4)} if baseline_seconds > 0 else {}

    def once(url: str) -> Any:
        return deploy(agent, url, seconds, place="emulator", log_path=None, spin=spin,
                      backend_kwargs={"settle_time": 0.05, "timeout": timeout})

    if port is not None:
        r = once(port)
    else:
        args = ["--pty"] if link == "pty" else ["--tcp", "0"]
        args += ["--test-commands", "--seed", "0", "--watchdog-ms", str(watchdog_ms)]
        args += ["--realtime"] if realtime else []
        args += ["--cpu", str(device_cpu)] if device_cpu is not None else []
        with emulator_process(*args) as emu:
            r = once(emu.url)
    samples = max(1, round(r.device_s * 1e3))
    return {
        "link": "pty" if link == "pty" else "tcp", "realtime": realtime, "pinned": device_cpu is not None, "agent": agent,
        "watchdog_ms": watchdog_ms, "spin_us": round((SPIN_DEFAULT if spin is None else spin) * 1e6, 1),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "seconds": round(r.wall_s, 2), "steps": r.steps, "device_samples": samples,
        "ended_by": r.ended_by,
        "deadline_misses": r.late_commands,
        "deadline_miss_fraction": r.late_fraction,
        "device_deadline_misses": r.device_deadline_misses,
        "device_deadline_miss_fraction": r.device_deadline_misses / samples,
        "skipped_frames": r.skipped_frames,
        "timer_baseline": baseline,
        "round_trip_us": r.response_us,
        "host_command_to_telemetry_us": r.rtt_us,
        "host_compute_us": r.compute_us,
        "step_interval_us": r.interval_us,
        "report": asdict(r),
    }


def format_figures(f: dict[str, Any]) -> str:
    """Markdown table of the figures against the targets."""
    rt = f["round_trip_us"]
    ok_miss = f["deadline_miss_fraction"] <= TARGET_MISS_FRACTION
    ok_rt = bool(rt) and rt["p99"] <= TARGET_P99_US
    h = f["host_command_to_telemetry_us"]
    load = f.get("load_average")
    lines = [
        f"hardware loopback ({f['link']}, realtime={f['realtime']}, pinned={f.get('pinned', False)}, watchdog {f['watchdog_ms']} ms, agent {f['agent']}, "
        f"host spin {f['spin_us']} µs): "
        f"{f['steps']} steps, {f['device_samples']} device samples in {f['seconds']} s; ended by {f['ended_by']}"
        + (f"; load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}" if load else ""),
        "",
        "| figure | value | target | met |",
        "|---|---:|---:|:-:|",
        f"| deadline misses (late commands) | {f['deadline_misses']} = {100 * f['deadline_miss_fraction']:.3f} % "
        f"| ≤ 0.1 % | {'yes' if ok_miss else 'no'} |",
        f"| emulator deadline misses | {f['device_deadline_misses']} = "
        f"{100 * f['device_deadline_miss_fraction']:.3f} % | | |",
        f"| skipped frames (host behind) | {f['skipped_frames']} | | |",
    ]
    for name, b in (f.get("timer_baseline") or {}).items():
        lines.append(
            f"| bare 1 kHz timer loop ({name}), same policy: periods > 500 µs late | "
            f"{100 * b['miss_fraction']:.3f} % (p99 {b['p99_us']} µs, max {b['max_us']} µs) | floor | |"
        )
    floor = (f.get("timer_baseline") or {}).get("sleep")
    if floor:
        at = f["deadline_miss_fraction"] <= floor["miss_fraction"]
        lines.append(f"| late commands vs the bare sleep floor | {100 * f['deadline_miss_fraction']:.3f} % vs "
                     f"{100 * floor['miss_fraction']:.3f} % | at or below | {'yes' if at else 'no'} |")
    if rt:
        lines += [
            f"| round trip p50 / p99 / p99.9 / max µs (device-measured) | {rt['p50']} / {rt['p99']} / "
            f"{rt['p99.9']} / {rt['max']} | p99 ≤ 500 | {'yes' if ok_rt else 'no'} |",
        ]
    if h:
        lines.append(f"| host command → acknowledging telemetry p50 / p99 µs | {h['p50']} / {h['p99']} | (≈ period − round trip) | |")
    c = f["host_compute_us"]
    if c:
        lines.append(f"| agent compute p50 / p99 µs | {c['p50']} / {c['p99']} | | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point; exit status 0 whatever the figures (it is a measurement, not a test)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--agent", default="fixed-lqr")
    ap.add_argument("--pty", action="store_true", help="use a pty instead of TCP")
    ap.add_argument("--realtime", action="store_true", help="SCHED_FIFO for the emulator and this process")
    ap.add_argument("--port", default=None, help="an emulator already running with --test-commands")
    ap.add_argument("--pin", action="store_true",
                    help="the emulator on its own CPU (the last), this process on the others")
    ap.add_argument("--watchdog-ms", type=float, default=20.0,
                    help="the emulator's watchdog [ms] (default 20, the firmware default; a stall of "
                         "the machine longer than this ends the run with WatchdogTrippedError)")
    ap.add_argument("--baseline-seconds", type=float, default=10.0,
                    help="length of the bare timer-loop baseline run first (0 skips it)")
    ap.add_argument("--spin-us", type=float, default=None,
                    help="the host's sleep-then-poll margin [µs] (default: the bridge's SPIN_DEFAULT)")
    ap.add_argument("--compare-spin", action="store_true",
                    help="run the loop a second time with --spin-us 0 (sleep only), same baselines")
    ap.add_argument("--oversleep", action="store_true",
                    help="only measure how late select() with a 0.5 ms timeout returns, and exit")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    if a.oversleep:
        print(json.dumps(oversleep()), flush=True)
        return 0
    spin = None if a.spin_us is None else a.spin_us * 1e-6
    f = run_loopback(a.seconds, a.agent, "pty" if a.pty else "tcp", a.realtime, a.port,
                     baseline_seconds=a.baseline_seconds, watchdog_ms=a.watchdog_ms, spin=spin,
                     pin=a.pin)
    print(format_figures(f), flush=True)
    out: Any = f
    if a.compare_spin:
        f0 = run_loopback(a.seconds, a.agent, "pty" if a.pty else "tcp", a.realtime, a.port,
                          baseline_seconds=0.0, watchdog_ms=a.watchdog_ms, spin=0.0, pin=a.pin)
        f0["timer_baseline"] = f["timer_baseline"]
        print("\n" + format_figures(f0), flush=True)
        out = {"spin": f, "sleep_only": f0}
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
