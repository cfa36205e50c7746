"""Cold start: the first calls of a fresh process with an empty numba cache.

Each figure comes from its own fresh interpreter whose ``NUMBA_CACHE_DIR`` is a new empty
temporary folder, so every compiled kernel the call needs compiles (nothing is loaded from an
earlier run). Rows:

- ``single``: ``gym.make("RotaryPendulumExtensible-v0")`` + ``reset`` + one ``step``;
- ``vector``: ``gym.make_vec(..., num_envs=4, vectorization_mode="vector_entry_point")`` +
  ``reset`` + one ``step`` (which also builds its private single envs);
- ``self_tuning``: ``from agents.self_tuning import SelfTuningLQR`` (kernels with explicit
  signatures compile at import) + ``SelfTuningLQR()`` + one ``predict`` on the reset observation
  of a single env (``obs_mode="sensors"``, the agent's default; the env's own compilation is not
  counted);
- ``fixed_lqr``: the same with ``FixedLQR`` (no target in issue 15; its observer design
  compiles in a compile helper too);

each once more with the cache the cold run filled (``warm``: the kernels load from disk).
Every figure is the wall time of the calls after the imports (``import_s`` is given apart;
``cpu_s`` is the same calls' CPU time, which a busy machine inflates less than the wall time;
``helper_cpu_s`` that of the process's children: an agent's compile helper,
``rip_env.jitcache.CompileHelper``, which compiles its design kernels meanwhile), and
``compiled`` lists the kernels numba compiled in that process with the seconds each took
(numba's ``numba:compile`` events, nested compilations counted in their caller).

Run ``python benchmarks/cold_start.py [--repeats R]``; ``--case C [--no-helper] [--llvm] [--tree S]`` for one
case's figures, its LLVM time and its compilations as a tree (each callee indented under its
caller). ``benchmarks/perf_env.py`` imports ``run`` for its cold-start rows.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

TARGETS_S = {"single": 5.0, "vector": 10.0, "self_tuning": 5.0}
"""The issue's cold-start targets [s] per case."""

_PRELUDE = """
import json, os, sys, time
t0 = time.perf_counter()
c0 = time.process_time()
from numba.core import event
import numpy as np, gymnasium as gym
import rip_env
"""

_CASES = {
    "single": """
t1 = time.perf_counter()
c1 = time.process_time()
env = gym.make("RotaryPendulumExtensible-v0")
env.reset(seed=0)
env.step(np.zeros(1, dtype=np.float32))
""",
    "vector": """
t1 = time.perf_counter()
c1 = time.process_time()
vec = gym.make_vec("RotaryPendulumExtensible-v0", num_envs=4, vectorization_mode="vector_entry_point")
vec.reset(seed=0)
vec.step(np.zeros((4, 1), dtype=np.float32))
""",
}

# The agent cases: first predict on the observation of a reset env whose compilation is not counted.
_AGENT_CASE = """
t1 = time.perf_counter()
c1 = time.process_time()
env = gym.make("RotaryPendulumExtensible-v0", obs_mode="sensors")
obs, _ = env.reset(seed=0)
t_env = time.perf_counter()
c_env = time.process_time()
from {module} import {agent}
agent = {agent}()
agent.predict(obs)
"""
_CASES["self_tuning"] = _AGENT_CASE.format(module="agents.self_tuning", agent="SelfTuningLQR")
_CASES["fixed_lqr"] = _AGENT_CASE.format(module="agents.fixed_lqr", agent="FixedLQR")

_EPILOGUE = """
t2 = time.perf_counter()
c2 = time.process_time()
ch = os.times()
out = {"import_s": t1 - t0, "call_s": t2 - t1, "call_cpu_s": c2 - c1,
       "helper_cpu_s": ch.children_user + ch.children_system}
if "t_env" in globals():
    out["env_s"] = t_env - t1
    out["call_s"] = t2 - t_env
    out["call_cpu_s"] = c2 - c_env
print(json.dumps(out))
"""

_RECORD = """
_n_compiled = [0]
_tree = []
class _Rec(event.Listener):
    def __init__(self):
        self.stack = []
    def on_start(self, ev):
        _n_compiled[0] += 1
        # (depth, name, seconds with the nested compilations, seconds without), in the order
        # the compilations started: a caller is listed before its callees
        self.stack.append([time.perf_counter(), 0.0, len(_tree)])
        _tree.append(None)
    def on_end(self, ev):
        t0, inner, slot = self.stack.pop()
        total = time.perf_counter() - t0
        if self.stack:
            self.stack[-1][1] += total
        name = ev.data["dispatcher"].py_func.__qualname__
        _tree[slot] = (len(self.stack), name, round(total, 3), round(total - inner, 3))
event.register("numba:compile", _Rec())
"""


_LLVM = """
import llvmlite.binding.ffi as _ffi
_llvm = {}
_ffi_call = _ffi._lib_fn_wrapper.__call__
def _ffi_timed(self, *args, **kwargs):
    t = time.perf_counter()
    try:
        return _ffi_call(self, *args, **kwargs)
    finally:
        name = getattr(self._cfn, "__name__", "?")
        _llvm[name] = _llvm.get(name, 0.0) + time.perf_counter() - t
_ffi._lib_fn_wrapper.__call__ = _ffi_timed
"""


def _script(case: str, record: bool, llvm: bool = False) -> str:
    epilogue = _EPILOGUE
    if record:
        epilogue += "print(json.dumps({'n_compiled': _n_compiled[0], 'tree': _tree}))\n"
    if llvm:
        epilogue += ("print(json.dumps({'llvm_s': round(sum(_llvm.values()), 2), 'llvm_top': "
                     "{k: round(v, 2) for k, v in sorted(_llvm.items(), key=lambda kv: -kv[1])[:4]}}))\n")
    return _PRELUDE + (_RECORD if record else "") + (_LLVM if llvm else "") + _CASES[case] + epilogue


def measure(case: str, cache_dir: str, record: bool = False, llvm: bool = False,
            helper: bool = True) -> dict[str, Any]:
    """Run ``case`` in a fresh interpreter with ``NUMBA_CACHE_DIR=cache_dir``; its figures.

    ``record``: also the kernels compiled (``compiled``: the top-level ones with their seconds;
    ``n_compiled``: every compilation, nested ones and numba's own library code included;
    ``tree``: every compilation as (depth, name, seconds with its nested ones, seconds
    without), each caller before its callees).
    ``llvm``: also the seconds spent in LLVM (``llvm_s``, and ``llvm_top`` by LLVM entry point:
    code generation is ``LLVMPY_FinalizeObject``, optimization the pass managers), timed
    around every llvmlite call, which adds a little to the other figures.
    ``helper``: False runs the case with ``RIP_ENV_COMPILE_HELPER=0`` (everything compiles in the
    one process; ``rip_env.jitcache.CompileHelper``); ``helper_cpu_s`` is the CPU time of the
    case's child processes (its compile helper)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, OPENBLAS_NUM_THREADS="1")
    env.pop("RIP_ENV_COMPILE_HELPER", None)
    if not helper:
        env["RIP_ENV_COMPILE_HELPER"] = "0"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("NUMBA_DISABLE_JIT", None)
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", _script(case, record, llvm)], env=env, capture_output=True, text=True,
        timeout=900, cwd=ROOT,
    )
    if out.returncode != 0:
        raise RuntimeError(f"cold start {case!r} failed:\n{out.stderr[-2000:]}")
    figures: dict[str, Any] = {"process_s": time.perf_counter() - t0}
    for line in out.stdout.strip().splitlines():
        if line.startswith("{"):
            figures.update(json.loads(line))
    if "tree" in figures:
        figures["compiled"] = [(name, total) for depth, name, total, _ in figures["tree"] if depth == 0]
    return figures


def run(repeats: int = 1, quick: bool = False, record: bool = True) -> list[dict[str, Any]]:
    """Rows (``benchmarks/perf.py`` format) of each case, cold and warm: medians of
    ``repeats`` fresh processes, each cold one with its own empty cache (``quick`` is
    accepted for ``perf.py`` and changes nothing: a cold start has one length)."""
    rows: list[dict[str, Any]] = []
    for case in _CASES:
        target = TARGETS_S.get(case)
        cold, warm = [], []
        compiled: list[tuple[str, float]] = []
        for r in range(repeats):
            with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
                fig = measure(case, cache, record=record and r == 0)
                cold.append(fig)
                compiled = fig.get("compiled", compiled)
                warm.append(measure(case, cache))
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        c = float(np.median([f["call_s"] for f in cold]))
        cpu = float(np.median([f["call_cpu_s"] for f in cold]))
        helper_cpu = float(np.median([f["helper_cpu_s"] for f in cold]))
        w = float(np.median([f["call_s"] for f in warm]))
        top = sorted(compiled, key=lambda kv: -kv[1])[:6]
        rows.append({
            "name": f"cold start: {case} (empty numba cache, fresh process)",
            "value": c, "unit": "s", "target": "" if target is None else f"<= {target:g}",
            "met": None if target is None else c <= target,
            "cpu_s": round(cpu, 2), "helper_cpu_s": round(helper_cpu, 2), "warm_cache_s": round(w, 3),
            "import_s": round(float(np.median([f["import_s"] for f in cold])), 2),
            "compiled": ", ".join(f"{n} {t:.1f}s" for n, t in top),
            "load_avg": round(load, 1),
        })
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1, help="fresh processes per figure (median)")
    parser.add_argument("--case", choices=tuple(_CASES), default=None, help="only this case")
    parser.add_argument("--no-helper", action="store_true",
                        help="with --case: RIP_ENV_COMPILE_HELPER=0 (no second compiling process)")
    parser.add_argument("--llvm", action="store_true",
                        help="with --case: also the time spent in LLVM, by entry point")
    parser.add_argument("--tree", type=float, default=None, metavar="S",
                        help="with --case: print every compilation that took at least S seconds "
                             "with its nested ones, indented under its caller (total / self)")
    args = parser.parse_args()
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    if args.case is not None:
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
            fig = measure(args.case, cache, record=True, llvm=args.llvm, helper=not args.no_helper)
        if args.tree is None:
            print(json.dumps(fig, indent=1))
            return
        print(f"{args.case}: {fig['call_s']:.2f} s of calls, {fig['n_compiled']} compilations")
        for depth, name, total, own in fig["tree"]:
            if total >= args.tree:
                print(f"{'  ' * depth}{name}: {total:.2f} s ({own:.2f} s without its nested ones)")
        return
    from benchmarks.perf import markdown_table

    print(markdown_table({"cold_start": run(repeats=args.repeats)}))


if __name__ == "__main__":
    main()
