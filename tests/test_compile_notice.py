"""A one-line notice while numba compiles our kernels with a cold cache, none with a warm one
(issue 13, point 5). Fresh interpreters with their own, initially empty NUMBA_CACHE_DIR."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from rip_env.jitcache import COMPILE_NOTICE

ROOT = Path(__file__).resolve().parents[1]
# Small cached kernels of the env and of the agents: compiling one cold takes about a second.
SCRIPT = "import numpy as np\nfrom rip_env.core import first_nonfinite\nprint(first_nonfinite(np.zeros((1, 3))))\n"
AGENT_SCRIPT = "from agents.excitation import multisine\nprint(round(multisine(0.0), 6))\n"


def _run(cache: Path, script: str = SCRIPT) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    env.pop("NUMBA_DISABLE_JIT", None)
    return subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)


def test_notice_once_with_a_cold_cache_and_none_with_a_warm_one(tmp_path: Path) -> None:
    cold = _run(tmp_path)
    assert cold.returncode == 0, cold.stderr
    assert cold.stdout.strip() == "-1"
    assert cold.stderr.count(COMPILE_NOTICE) == 1, cold.stderr
    assert len(cold.stderr.strip().splitlines()) == 1, cold.stderr  # one line, nothing else
    warm = _run(tmp_path)
    assert warm.returncode == 0 and warm.stdout.strip() == "-1"
    assert COMPILE_NOTICE not in warm.stderr, warm.stderr


def test_agents_kernels_give_the_notice_too(tmp_path: Path) -> None:
    # agents/ imports rip_env, whose import installs the notice before any kernel compiles.
    cold = _run(tmp_path, AGENT_SCRIPT)
    assert cold.returncode == 0 and cold.stdout.strip() == "0.0", cold.stderr
    assert cold.stderr.count(COMPILE_NOTICE) == 1, cold.stderr
    assert COMPILE_NOTICE not in _run(tmp_path, AGENT_SCRIPT).stderr
