#!/usr/bin/env python
"""First-use times: the first call of the single env, the vector env and the self-tuning agent,
each in a fresh interpreter, with an empty ``NUMBA_CACHE_DIR`` (cold: numba compiles) and then
the same directory again (warm: numba loads its cache). Prints one line per case and whether
the first-use notice (``rip_env.jitcache.COMPILE_NOTICE``) appeared.

    python benchmarks/cold_start.py          # from the checkout root; several minutes when cold
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = {
    "gym.make(ID), reset, first step": (
        "import gymnasium as gym, numpy as np, rip_env\n"
        "e = gym.make(rip_env.ENV_ID); e.reset(seed=0)\n"
        "t0 = time.perf_counter(); e.step(np.zeros(1, np.float32))\n"),
    "gym.make_vec(ID, 64, 'vector_entry_point'), first step": (
        "import gymnasium as gym, numpy as np, rip_env\n"
        "v = gym.make_vec(rip_env.ENV_ID, num_envs=64, vectorization_mode='vector_entry_point'); v.reset(seed=0)\n"
        "t0 = time.perf_counter(); v.step(np.zeros((64, 1), np.float32))\n"),
    "make_agent('self-tuning'), first predict": (
        "import numpy as np\nfrom agents.registry import make_agent\n"
        "a = make_agent('self-tuning')\n"
        "t0 = time.perf_counter(); a.predict(np.zeros(4, np.float32))\n"),
}


def main() -> int:
    out = {}
    for name, body in CASES.items():
        with tempfile.TemporaryDirectory() as cache:
            for label in ("cold", "warm"):
                code = ("import time\nT = time.perf_counter()\n" + body
                        + "print(time.perf_counter() - t0, time.perf_counter() - T)\n")
                r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                                   env={**os.environ, "NUMBA_CACHE_DIR": cache})
                if r.returncode:
                    print(r.stderr, file=sys.stderr)
                    return 1
                first, total = (float(x) for x in r.stdout.split())
                row = {"first_call_s": round(first, 2), "process_s": round(total, 2),
                       "notice": "compiling numba kernels" in r.stderr}
                out[f"{name} [{label}]"] = row
                print(f"{name} [{label}]: {row}", flush=True)
    print(json.dumps({"load_average": os.getloadavg(), "cpus": os.cpu_count(), "results": out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
