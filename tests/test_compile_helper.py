"""``rip_env.jitcache.CompileHelper``: on a cold numba cache the self-tuning agent's design kernels
(``FixedLQR``'s observer design) compile in a second process while the agent compiles its
per-sample kernel (and its gain design) (issue 15, cold start).

Fresh interpreters with their own, initially empty NUMBA_CACHE_DIR (the test session's own
kernels are in memory, so nothing would start in it).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_COLD = """
import json, sys, time
import numpy as np
from agents.lqr import _lqr_kernel
from agents.observer import _kalman_kernel
from rip_env.jitcache import CompileHelper, compile_log, on_disk

kernels = (_lqr_kernel, _kalman_kernel)
out = {"on_disk_before": [on_disk(k) for k in kernels]}
if sys.argv[1] == "failures":
    # a helper that fails, and one that outlasts its wait: this process goes on, nothing is cached
    failing = CompileHelper(kernels, "raise SystemExit(3)")
    out["failing"] = [failing.started, failing.finish(), failing.finish()]
    slow = CompileHelper(kernels, "import time; time.sleep(60)")
    t = time.perf_counter()
    out["slow"] = [slow.started, slow.finish(timeout=0.5), round(time.perf_counter() - t, 1)]
    # a block that raises stops its helper at once
    t = time.perf_counter()
    try:
        with CompileHelper(kernels, "import time; time.sleep(60)") as h:
            started = h.started
            raise KeyError("in the block")
    except KeyError:
        out["raised"] = [started, h.started, round(time.perf_counter() - t, 1)]
    out["on_disk_after_failures"] = [on_disk(k) for k in kernels]

compiled = compile_log()
from agents.self_tuning import SelfTuningLQR
agent = SelfTuningLQR()
out["compiled_here"] = list(compiled)
agent.predict(np.zeros(agent.obs_dim, dtype=np.float32))  # what an env's observation is
out["compiled_at_predict"] = compiled[len(out["compiled_here"]):]
out["on_disk_after"] = [on_disk(k) for k in kernels]
out["again"] = CompileHelper(kernels, "raise SystemExit(3)").started
out["gain"] = [float(x).hex() for x in agent.nominal_gain]
out["od"] = [float(x).hex() for x in agent.nominal_od]
print(json.dumps(out))
"""


def _run(cache: Path, script: str, *args: str, jit: bool = True, helper: bool = True) -> object:
    """``script`` in a fresh interpreter with the cache folder ``cache``; its last line of output, parsed."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    env.pop("NUMBA_DISABLE_JIT", None)
    env.pop("RIP_ENV_COMPILE_HELPER", None)
    if not jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    if not helper:
        env["RIP_ENV_COMPILE_HELPER"] = "0"
    proc = subprocess.run([sys.executable, "-c", script, *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_the_helper_compiles_the_agents_design_kernels_for_the_agents_own_argument_types(tmp_path: Path) -> None:
    if len(os.sched_getaffinity(0)) < 2:  # pragma: no cover - the helper stays off on one CPU
        return
    out = _run(tmp_path / "helper", _COLD, "failures")
    assert out["on_disk_before"] == [False, False]
    assert out["failing"] == [True, 3, None]  # its exit status, then nothing (idempotent)
    started, status, waited = out["slow"]
    assert started and status is None and waited < 10  # stopped after its timeout
    started, running, waited = out["raised"]
    assert started and not running and waited < 10
    assert out["on_disk_after_failures"] == [False, False]
    # the agent's helper compiled both design kernels; this process only loaded them
    assert out["on_disk_after"] == [True, True]
    assert "_lqr_kernel" not in out["compiled_here"], out["compiled_here"]
    assert "_design_kernels.<locals>._kalman_kernel" not in out["compiled_here"], out["compiled_here"]
    assert "_entry_points.<locals>.st_step" in out["compiled_here"]
    # compiled ahead for the types a predict passes: the first predict compiles nothing
    assert out["compiled_at_predict"] == [], out["compiled_at_predict"]
    assert out["again"] is False  # on disk now: no second helper
    # the same designs, bit for bit, as an agent that compiled everything itself
    alone = _run(tmp_path / "alone", _COLD, "agent", helper=False)
    assert "_lqr_kernel" in alone["compiled_here"]
    assert "_design_kernels.<locals>._kalman_kernel" in alone["compiled_here"]
    assert alone["gain"] == out["gain"] and alone["od"] == out["od"]


_FIXED = """
import json
import numpy as np
from rip_env.jitcache import compile_log
compiled = compile_log()
from agents.fixed_lqr import FixedLQR
agent = FixedLQR()
built = list(compiled)
agent.predict(np.zeros(agent.obs_dim, dtype=np.float32))
print(json.dumps({"built": built, "at_predict": compiled[len(built):],
                  "gain": [float(x).hex() for x in agent.gain], "od": [float(x).hex() for x in agent.od]}))
"""


def test_fixed_lqr_hands_its_observer_design_to_the_helper(tmp_path: Path) -> None:
    if len(os.sched_getaffinity(0)) < 2:  # pragma: no cover - the helper stays off on one CPU
        return
    out = _run(tmp_path / "helper", _FIXED)
    alone = _run(tmp_path / "alone", _FIXED, helper=False)
    kalman = "_design_kernels.<locals>._kalman_kernel"
    assert kalman not in out["built"] and kalman in alone["built"], (out["built"], alone["built"])
    for fig in (out, alone):
        assert "_lqr_kernel" in fig["built"]
        assert "_entry_points.<locals>.kalman_feedback_step" in fig["built"]  # ahead of the first predict
        assert fig["at_predict"] == [], fig["at_predict"]
    assert out["gain"] == alone["gain"] and out["od"] == alone["od"]


_STARTS = ("import json\nfrom agents.lqr import _lqr_kernel\nfrom rip_env.jitcache import CompileHelper\n"
           "print(json.dumps(CompileHelper((_lqr_kernel,), 'raise SystemExit(3)').started))\n")


def test_no_helper_without_the_jit_or_when_turned_off(tmp_path: Path) -> None:
    assert _run(tmp_path / "nojit", _STARTS, jit=False) is False
    assert _run(tmp_path / "off", _STARTS, helper=False) is False
    if len(os.sched_getaffinity(0)) >= 2:
        assert _run(tmp_path / "on", _STARTS) is True  # the same cold cache with both on


def test_the_agent_builds_and_runs_without_the_jit(tmp_path: Path) -> None:
    # st_step is a plain function then: the agent neither compiles it ahead nor starts a helper
    script = ("import json, numpy as np\nfrom agents.self_tuning import SelfTuningLQR\n"
              "a = SelfTuningLQR()\nu, _ = a.predict(np.zeros(a.obs_dim))\n"
              "print(json.dumps([float(u[0]), [float(x) for x in a.nominal_gain]]))\n")
    u, gain = _run(tmp_path, script, jit=False)
    assert u == 0.0 and len(gain) == 4 and all(g != 0.0 for g in gain)


def test_a_bad_switch_value_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from rip_env.errors import InvalidOptionError
    from rip_env.jitcache import HELPER_ENV, CompileHelper

    for bad in ("false", "off", "", " 0", "2"):
        monkeypatch.setenv(HELPER_ENV, bad)
        with pytest.raises(InvalidOptionError, match=f"{HELPER_ENV}: expected '0' .* found {bad!r}"):
            CompileHelper((), "raise SystemExit(3)")
    for good in ("0", "1"):
        monkeypatch.setenv(HELPER_ENV, good)
        assert CompileHelper((), "raise SystemExit(3)").started is False  # nothing to compile
