"""Run an agent on the hardware env in real time and report deadline statistics.

``python -m agents.deploy --agent self-tuning --port socket://127.0.0.1:PORT --seconds 30``

Any agent of ``agents.registry`` runs on ``RotaryPendulumExtensible-v0`` with
``backend="hardware"``: the device is the clock (each ``env.step`` blocks until its next
sample), so the loop is ``predict`` → ``step`` as fast as the samples come. At the end (time
up, the episode terminated, Ctrl-C or a device fault) the env is closed, which commands zero
current and closes the port, and a report is printed:

- steps, device time and wall time;
- late commands: samples the device flagged COMMAND_LATE (our command missed its tick, so the
  device held the previous one): the deadline misses of the loop, also as a fraction;
- skipped frames: samples that arrived while we were still busy and were superseded;
- host compute time per step (``agent.predict``) and the interval between steps [µs];
- device response time (telemetry sent → answering command received, measured by the device)
  and host round trip (command sent → first telemetry acknowledging it) percentiles [µs];
- the link fault counters of ``info["link"]``.

``--place emulator`` is for the emulator started with ``--test-commands`` (tests, CI); on a real
rig keep the default ``operator``: reset waits until the pendulum is held upright and still.

Pacing: the device is the clock, and the loop waits for each sample in the bridge with the
hybrid sleep-then-poll wait (``HardwareBackend(spin=...)``): asleep in ``select`` until
``--spin-us`` before the sample is due, then polling until it arrives, so the agent starts on
a sample as it arrives rather than a scheduler wake-up (tens of µs, more on a loaded machine)
later. ``--spin-us 0`` sleeps throughout. The default margin is the bridge's ``SPIN_DEFAULT``
(``docs/hardware.md``: how it was measured).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from rip_env.hardware.errors import HardwareError


@dataclass
class DeployReport:
    """What ``deploy`` measured. Times in µs unless named otherwise."""

    agent: str
    steps: int = 0
    wall_s: float = 0.0
    device_s: float = 0.0
    ended_by: str = "time"
    """``time``, ``terminated``, ``interrupted`` or the exception's class name."""
    error: str = ""
    late_commands: int = 0
    """Device samples flagged COMMAND_LATE during the run (the loop's deadline misses)."""
    late_fraction: float = 0.0
    """late_commands / device samples of the run."""
    skipped_frames: int = 0
    device_deadline_misses: int = 0
    compute_us: dict[str, float] = field(default_factory=dict)
    interval_us: dict[str, float] = field(default_factory=dict)
    response_us: dict[str, float] = field(default_factory=dict)
    rtt_us: dict[str, float] = field(default_factory=dict)
    max_abs_theta2: float = 0.0
    """Largest |θ2| measured [rad]."""
    link: dict[str, int] = field(default_factory=dict)
    log_path: str | None = None


def _percentiles(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {}
    p50, p99, p999 = np.percentile(x, [50, 99, 99.9])
    return {"p50": round(float(p50), 1), "p99": round(float(p99), 1), "p99.9": round(float(p999), 1),
            "max": round(float(x.max()), 1), "n": int(x.size)}


def warm_up(agent: Any, obs_mode: str, task: str, control_dt: float, steps: int = 50) -> None:
    """Run ``agent`` for a few steps on the simulated env before the device is enabled.

    The first calls of the agent and of the env's step load compiled kernels (hundreds of
    milliseconds), which on the device would outlast the watchdog right after reset.
    """
    import gymnasium as gym

    import rip_env

    sim = gym.make(rip_env.ENV_ID, obs_mode=obs_mode, task=task, control_dt=control_dt)
    obs, _ = sim.reset(seed=0)
    for _ in range(steps):
        obs, _, terminated, truncated, _ = sim.step(agent.predict(obs)[0])
        if terminated or truncated:
            obs, _ = sim.reset()
    sim.close()
    agent.reset()


def deploy(
    agent_name: str,
    port: str,
    seconds: float,
    *,
    obs_mode: str = "sensors",
    task: str = "balance",
    control_dt: float = 1e-3,
    place: str = "operator",
    log_path: str | None = "auto",
    agent_kwargs: dict[str, Any] | None = None,
    backend_kwargs: dict[str, Any] | None = None,
    spin: float | None = None,
) -> DeployReport:
    """Run ``agent_name`` on the device at ``port`` for ``seconds`` of wall time.

    ``spin``: margin [s] of the bridge's sleep-then-poll wait for each sample (``None``: the
    bridge's default ``SPIN_DEFAULT``; 0: sleep throughout). Returns the report; a device fault or Ctrl-C ends the run early (``ended_by``) after the
    env has commanded zero current and closed the port.
    """
    import gymnasium as gym

    import rip_env
    from agents.registry import make_agent
    from rip_env.hardware import protocol as P

    # the task goes to the agent too: make_agent("self-tuning", task="swingup") is the pipeline,
    # without it the balance agent would meet a hanging pendulum
    agent = make_agent(agent_name, obs_mode=obs_mode, control_dt=control_dt, task=task, **(agent_kwargs or {}))
    warm_up(agent, obs_mode, task, control_dt)
    steps_max = int(math.ceil(seconds / control_dt)) + 1000
    kwargs = dict(backend_kwargs or {})
    if spin is not None:
        kwargs["spin"] = spin
    env = gym.make(
        rip_env.ENV_ID, backend="hardware", port=port, obs_mode=obs_mode, task=task,
        control_dt=control_dt, place=place, log_path=log_path, max_episode_steps=steps_max,
        episode_seconds=None,  # the run lasts `seconds`, not the env's default 20 s
        **kwargs,
    )
    backend: Any = env.unwrapped.backend  # the HardwareBackend, for its timing histories
    report = DeployReport(agent=agent_name, log_path=backend.log_path)
    compute = np.empty(steps_max)
    interval = np.empty(steps_max)
    th2_index = 1 if obs_mode == "sensors" else 2
    n = 0
    late = 0
    command_late = int(P.Flag.COMMAND_LATE)  # an int: IntFlag operations are slow in the loop
    info: dict[str, Any] = {}
    link0: dict[str, int] = {}
    t_start = time.perf_counter()
    # Everything imported and built so far (numba, scipy, gymnasium: hundreds of thousands of
    # objects) goes to the permanent generation, so that a full collection during the run
    # scans only what the run allocates instead of stalling the loop for tens of ms.
    gc.collect()
    gc.freeze()
    try:
        obs, info = env.reset()
        agent.reset()
        link0 = dict(info.get("link", {}))
        t_start = t_prev = time.perf_counter()
        end = t_start + seconds
        while t_prev < end and n < steps_max:
            action, _ = agent.predict(obs)
            t_act = time.perf_counter()
            obs, _, terminated, truncated, info = env.step(action)
            t_now = time.perf_counter()
            compute[n] = (t_act - t_prev) * 1e6
            interval[n] = (t_now - t_prev) * 1e6
            t_prev = t_now
            n += 1
            if info["flags"] & command_late:
                late += 1
            report.max_abs_theta2 = max(report.max_abs_theta2, abs(float(obs[th2_index])))
            if terminated or truncated:
                report.ended_by = "terminated" if terminated else "truncated"
                break
    except KeyboardInterrupt:
        report.ended_by = "interrupted"
    except HardwareError as e:
        report.ended_by = type(e).__name__
        report.error = str(e)
    finally:
        report.wall_s = time.perf_counter() - t_start
        env.close()
    report.steps = n
    report.device_s = float(info.get("time", 0.0))
    link = dict(info.get("link", backend.counters.snapshot()))
    report.link = link
    samples = max(1, round(report.device_s / control_dt))
    # The device counts every late sample, including those whose frame we skipped; fall back
    # on the flags we saw if the counters are missing.
    late_dev = link.get("late_commands", 0) - link0.get("late_commands", 0)
    report.late_commands = late_dev if link0 else late
    report.late_fraction = report.late_commands / samples if n else 0.0
    report.skipped_frames = link.get("skipped", 0) - link0.get("skipped", 0) if link0 else 0
    report.device_deadline_misses = (
        link.get("device_deadline_misses", 0) - link0.get("device_deadline_misses", 0) if link0 else 0
    )
    report.compute_us = _percentiles(compute[:n])
    report.interval_us = _percentiles(interval[:n])
    report.response_us = _percentiles(np.asarray(backend.response_us, dtype=float))
    report.rtt_us = _percentiles(np.asarray(backend.rtt_us, dtype=float))
    return report


def format_report(r: DeployReport) -> str:
    """The report as text."""
    lines = [
        f"agent {r.agent}: {r.steps} steps in {r.wall_s:.2f} s wall, {r.device_s:.3f} s device time; ended by {r.ended_by}"
        + (f" ({r.error})" if r.error else ""),
        f"deadline misses (late commands): {r.late_commands} = {100 * r.late_fraction:.3f} % of device samples; "
        f"skipped frames {r.skipped_frames}; device deadline misses {r.device_deadline_misses}",
        f"max |θ2| {r.max_abs_theta2:.4f} rad",
    ]
    for name, d in (("host compute", r.compute_us), ("step interval", r.interval_us),
                    ("device response", r.response_us), ("host round trip", r.rtt_us)):
        if d:
            lines.append(f"{name:16s} µs: p50 {d['p50']}  p99 {d['p99']}  p99.9 {d['p99.9']}  max {d['max']}")
    faults = {k: v for k, v in r.link.items() if v and k not in ("frames",)}
    lines.append(f"link: {r.link.get('frames', 0)} frames; " + ", ".join(f"{k} {v}" for k, v in faults.items()))
    if r.log_path:
        lines.append(f"step log: {r.log_path}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m agents.deploy``; exit status 0 unless a device fault ended the run."""
    ap = argparse.ArgumentParser(prog="python -m agents.deploy", description=__doc__.split("\n\n")[0])
    ap.add_argument("--agent", required=True, help="agent name (agents.registry.AGENTS)")
    ap.add_argument("--params", default=None, metavar="RIG.json",
                    help="rig file from python -m agents.commission: the agent's model of this rig")
    ap.add_argument("--port", required=True, help="serial_for_url URL: /dev/ttyACM0, /dev/pts/N, socket://127.0.0.1:PORT")
    ap.add_argument("--seconds", type=float, default=30.0, help="how long to run [s] (default 30)")
    ap.add_argument("--obs-mode", default="sensors", choices=("sensors", "state"))
    ap.add_argument("--task", default="balance", choices=("balance", "hanging", "swingup"))
    ap.add_argument("--control-dt", type=float, default=1e-3, help="control period [s] (default 1e-3)")
    ap.add_argument("--place", default="operator", choices=("operator", "emulator"),
                    help="how reset gets the pendulum upright ('emulator' only with --test-commands)")
    ap.add_argument("--settle-time", type=float, default=None, help="reset hold time [s]")
    ap.add_argument("--timeout", type=float, default=None,
                    help="telemetry read timeout [s] (the bridge's default is 0.05)")
    ap.add_argument("--log", default="auto", help="step log CSV path ('auto', or 'none')")
    ap.add_argument("--realtime", action="store_true", help="run the host loop under SCHED_FIFO")
    ap.add_argument("--spin-us", type=float, default=None,
                    help="poll for each sample from this long before it is due [µs] "
                         "(default: the bridge's SPIN_DEFAULT, 200; 0 sleeps throughout)")
    ap.add_argument("--json", default=None, help="also write the report as JSON to this path")
    a = ap.parse_args(argv)
    agent_kwargs: dict[str, Any] = {}
    if a.params is not None:
        from agents.rig import RigFileError, load_rig

        try:
            load_rig(a.params)
        except RigFileError as e:
            ap.error(f"--params: {e}")
        agent_kwargs["rig_file"] = a.params
    if a.realtime:
        from rip_env.hardware.realtime import request_realtime

        request_realtime()
    backend_kwargs: dict[str, Any] = {}
    if a.settle_time is not None:
        backend_kwargs["settle_time"] = a.settle_time
    if a.timeout is not None:
        backend_kwargs["timeout"] = a.timeout
    report = deploy(
        a.agent, a.port, a.seconds, obs_mode=a.obs_mode, task=a.task, control_dt=a.control_dt,
        place=a.place, log_path=None if a.log == "none" else a.log, agent_kwargs=agent_kwargs,
        backend_kwargs=backend_kwargs, spin=None if a.spin_us is None else a.spin_us * 1e-6,
    )
    print(format_report(report), flush=True)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump(asdict(report), f, indent=2)
    return 0 if report.ended_by in ("time", "terminated", "truncated", "interrupted") else 1


if __name__ == "__main__":
    sys.exit(main())
