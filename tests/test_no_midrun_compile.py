"""No compiled kernel is first called inside a running control loop (hardware safety): not the
agents' (below) and not the task kernel of the env's step, which every backend runs.

With a cold numba cache a kernel's first call compiles it (a second or more), and even a warm
cache loads it from disk: on the device that outlasts the 20 ms watchdog. Every kernel an agent
calls from Python must therefore be compiled (or loaded) when the agent is built, not at the
first swing-up sample or the first redesign. Each case runs in a fresh interpreter (the test
session's own kernels would hide a late first call) and counts, for every dispatcher of
``agents``, the signatures it holds after construction and the first ``predict``, and again
after an episode through every phase the agent has; none may be added.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_SCRIPT = """
import json, sys
import numpy as np, gymnasium as gym
from numba.core.registry import CPUDispatcher
import rip_env
from agents.registry import make_agent

name, task, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
env = gym.make(rip_env.ENV_ID, obs_mode="sensors", task=task)
ext = {"profile": "step", "start": 0.0, "end": 0.45, "at": 6.0 if task == "swingup" else 1.0}
obs, _ = env.reset(seed=3, options={"extension": ext})
agent = make_agent(name, obs_mode="sensors", task=task)
agent.predict(obs)

def counts():
    out = {}
    for mod_name, mod in sorted(sys.modules.items()):
        if mod_name.split(".")[0] != "agents":
            continue
        for value in list(vars(mod).values()):
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == mod_name:
                out[mod_name + "." + value.py_func.__qualname__] = len(value.overloads)
    return out

before = counts()
phases = set()
for _ in range(int(seconds / 1e-3)):
    action, _ = agent.predict(obs)
    phases.add(str(getattr(agent, "phase", "")))
    obs, _, term, trunc, _ = env.step(action)
    if term or trunc:
        break
after = counts()
added = {k: (before.get(k, 0), v) for k, v in after.items() if v > before.get(k, 0)}
print(json.dumps({"added": added, "phases": sorted(phases), "redesigns": int(getattr(agent, "n_redesigns", -1))}))
"""


@pytest.mark.parametrize("name,task,seconds,phases", [
    ("self-tuning", "balance", 12.0, {"balance", "estimate"}),
    ("self-tuning", "swingup", 16.0, {"identify", "swing_up", "balance"}),
    ("swingup-fixed-lqr", "swingup", 8.0, set()),
])
def test_agents_compile_every_kernel_before_the_loop(name: str, task: str, seconds: float, phases: set[str]) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _SCRIPT, name, task, str(seconds)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    fig = json.loads(out.stdout.strip().splitlines()[-1])
    assert phases <= set(fig["phases"]), fig  # the episode went through the phases it is meant to test
    assert fig["added"] == {}, fig


_ENV_SCRIPT = """
import json, numpy as np, gymnasium as gym
import rip_env
from rip_env import task
env = gym.make(rip_env.ENV_ID, obs_mode="sensors")
env.reset(seed=0)
print(json.dumps({"evaluate": len(task.evaluate.overloads)}))
"""


def test_env_reset_compiles_the_step_kernel_every_backend_shares() -> None:
    # rip_env.task.evaluate runs in every backend's step, the hardware one's included: it must
    # be compiled (or loaded) by reset, before the device is commanded at 1 kHz
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _ENV_SCRIPT], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout.strip().splitlines()[-1])["evaluate"] >= 1
