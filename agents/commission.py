"""Commission an unknown rig: identify it hanging, swing it up, catch it, estimate it upright,
and write what was identified to a rig file.

``python -m agents.commission --port URL [--place emulator] --out rig.json``

The pipeline agent (``make_agent("self-tuning", task="swingup")``, ``agents.pipeline``) runs
on the hardware env with ``task="swingup"``: the reset waits until the pendulum hangs still (no
operator), then the agent identifies the hanging pendulum with regressor (21), designs the first
upright gain from that estimate, swings the pendulum up by energy control, catches it with that
gain and runs one upright estimation window. When that window has closed (or the time limit
``--seconds`` is reached, or a fault ends the run) the env is closed (zero current, DISABLE,
port closed) and, if the pendulum was caught, ``--out`` receives the rig file
(``agents.rig``): σ identified hanging and upright, the designed gain, fit figures, the device's
identity and limits, and how long each stage took. Use it afterwards with
``python -m agents.deploy --agent self-tuning --params rig.json`` or
``make_agent(name, rig_file="rig.json")``.

Exit status: 0 when the rig file was written, 1 when commissioning did not complete (the reason
is printed), 2 for a usage error.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any

from rip_env.hardware.errors import HardwareError

LINK_WARN = 0.01
"""Share of late commands and skipped frames above which the CLI warns that the estimate is suspect."""
WARM_UP_SECONDS = 12.0
"""Simulated time [s] the pipeline runs before the device is enabled: long enough on the nominal
plant to pass through identification, swing-up, catch and an upright window."""


@dataclass
class CommissionResult:
    """What a commissioning run did."""

    completed: bool = False
    reason: str = ""
    steps: int = 0
    device_s: float = 0.0
    wall_s: float = 0.0
    phases: list[tuple[float, str]] = field(default_factory=list)
    """(device time [s], phase) at every phase change."""
    rig: Any = None
    """The ``agents.rig.Rig`` written (None when not completed)."""
    link: dict[str, int] = field(default_factory=dict)
    """The link counters at the end (``info["link"]``)."""

    @property
    def link_quality(self) -> float:
        """Fraction of the run's samples with a late command or a skipped frame: the agents
        assume one control period between samples, so the identification is only as good as
        this is small."""
        return (self.link.get("late_commands", 0) + self.link.get("skipped", 0)) / max(self.steps, 1)


def _device_identity(backend: Any) -> dict[str, Any]:
    h = getattr(backend, "hello", None)
    if h is None:
        return {}
    return {
        "device_id": backend.device_id,
        "protocol": f"{h.version_major}.{h.version_minor}",
        "boot_id": int(h.boot_id),
        "arm_counts_per_rev": int(h.arm_counts_per_rev),
        "pendulum_counts_per_rev": int(h.pendulum_counts_per_rev),
        "current_limit": float(h.current_limit),
        "arm_travel": float(h.arm_travel),
        "stroke": float(h.stroke),
        "sample_rate": float(h.sample_rate),
        "watchdog_timeout": float(h.watchdog_timeout),
    }


def commission(
    port: str,
    *,
    seconds: float = 120.0,
    place: str = "operator",
    control_dt: float = 1e-3,
    log_path: str | None = "auto",
    backend_kwargs: dict[str, Any] | None = None,
    agent_kwargs: dict[str, Any] | None = None,
) -> CommissionResult:
    """Run the commissioning pipeline on the device at ``port`` (module docstring)."""
    import gymnasium as gym

    import rip_env
    from agents.deploy import warm_up
    from agents.registry import make_agent
    from agents.rig import Rig

    from agents.pipeline import PipelineConfig

    kw = {"pipeline": PipelineConfig(upright_window=True), **(agent_kwargs or {})}
    agent: Any = make_agent("self-tuning", task="swingup", obs_mode="sensors", control_dt=control_dt, **kw)
    # Every stage compiles its kernels (and the redesign its LQR) on first use: run the whole
    # path once on the simulated env, so that no compilation stalls the device's watchdog.
    warm_up(agent, "sensors", "swingup", control_dt, steps=int(round(WARM_UP_SECONDS / control_dt)))
    steps_max = int(math.ceil(seconds / control_dt)) + 1000
    env = gym.make(
        rip_env.ENV_ID, backend="hardware", port=port, obs_mode="sensors", task="swingup",
        control_dt=control_dt, place=place, log_path=log_path, max_episode_steps=steps_max,
        episode_seconds=None,  # the run lasts until commissioned or `seconds`, not 20 s
        **(backend_kwargs or {}),
    )
    backend: Any = env.unwrapped.backend
    res = CommissionResult()
    info: dict[str, Any] = {}
    t0 = time.perf_counter()
    try:
        obs, info = env.reset()
        agent.reset()
        t0 = time.perf_counter()
        phase = None
        while res.steps < steps_max and time.perf_counter() - t0 < seconds:
            action, _ = agent.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            res.steps += 1
            if agent.phase != phase:
                phase = agent.phase
                res.phases.append((float(info.get("time", 0.0)), phase))
            if agent.commissioned:
                res.completed = True
                break
            if terminated or truncated:
                res.reason = "the episode ended (arm travel exceeded)" if terminated else "step limit"
                break
        else:
            res.reason = f"time limit of {seconds:g} s reached in phase {agent.phase!r}"
    except KeyboardInterrupt:
        res.reason = "interrupted"
    except HardwareError as e:
        res.reason = f"{type(e).__name__}: {e}"
    finally:
        res.wall_s = time.perf_counter() - t0
        res.device_s = float(info.get("time", 0.0))
        device = _device_identity(backend)
        res.link = dict(info.get("link", {}))
        env.close()
    if res.completed:
        s = agent.summary()
        res.rig = Rig(
            sigma=tuple(s["sigma"]), extension=float(s["extension"]),
            sigma_hanging=tuple(s["sigma_hanging"]),
            sigma_upright=None if s["sigma_upright"] is None else tuple(s["sigma_upright"]),
            fixed=tuple(s["fixed"]), gain=tuple(s["gain"]), fit=s["fit"], device=device,
            durations={**s["durations"], "total": res.device_s},
            created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            base=asdict(agent.params),
        )
    return res


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m agents.commission``."""
    ap = argparse.ArgumentParser(prog="python -m agents.commission", description=__doc__.split("\n\n")[0])
    ap.add_argument("--port", required=True, help="serial_for_url URL: /dev/ttyACM0, socket://127.0.0.1:PORT")
    ap.add_argument("--out", required=True, help="rig file to write (JSON)")
    ap.add_argument("--place", default="operator", choices=("operator", "emulator"),
                    help="'emulator' only with an emulator started with --test-commands")
    ap.add_argument("--seconds", type=float, default=120.0, help="give up after this long [s] (default 120)")
    ap.add_argument("--control-dt", type=float, default=1e-3, help="control period [s] (default 1e-3)")
    ap.add_argument("--settle-time", type=float, default=None, help="reset hold time [s]")
    ap.add_argument("--timeout", type=float, default=None, help="telemetry read timeout [s]")
    ap.add_argument("--log", default="auto", help="step log CSV path ('auto', or 'none')")
    a = ap.parse_args(argv)
    if not (math.isfinite(a.seconds) and a.seconds > 0):
        ap.error(f"--seconds: expected a positive number, found {a.seconds}")
    backend_kwargs: dict[str, Any] = {}
    if a.settle_time is not None:
        backend_kwargs["settle_time"] = a.settle_time
    if a.timeout is not None:
        backend_kwargs["timeout"] = a.timeout
    res = commission(a.port, seconds=a.seconds, place=a.place, control_dt=a.control_dt,
                     log_path=None if a.log == "none" else a.log, backend_kwargs=backend_kwargs)
    for t, ph in res.phases:
        print(f"{t:8.3f} s  {ph}")
    if res.link_quality > LINK_WARN:
        print(f"warning: {100 * res.link_quality:.1f} % of the samples had a late command or a skipped frame; "
              "the identification assumes one control period between samples: rerun on a quieter host "
              "before trusting the rig file", file=sys.stderr)
    if not res.completed:
        print(f"commissioning did not complete: {res.reason}", file=sys.stderr)
        return 1
    res.rig.save(a.out)
    r = res.rig
    print(f"rig file written: {a.out}")
    print("σ (hanging) " + " ".join(f"{v:.5g}" for v in r.sigma_hanging))
    if r.sigma_upright is not None:
        print("σ (upright) " + " ".join(f"{v:.5g}" for v in r.sigma_upright))
    print("gain F      " + " ".join(f"{v:.5g}" for v in r.gain))
    print(f"device time {res.device_s:.2f} s, wall {res.wall_s:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
