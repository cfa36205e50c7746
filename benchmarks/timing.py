"""Per-call latency measurement shared by the perf modules (``benchmarks/perf_*.py``)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

BUDGET_US = 1000.0
"""The 1 kHz control period [µs]: the budget every per-step path is compared with."""


def call_times_us(fn: Callable[[Any], Any], inputs: Sequence[Any], repeats: int) -> np.ndarray:
    """Wall time [µs] of each call ``fn(x)``, ``repeats`` passes over ``inputs``.

    The first (up to 200) inputs are run once beforehand as a warm-up (JIT, caches).
    """
    for x in inputs[: min(len(inputs), 200)]:
        fn(x)
    out = np.empty(repeats * len(inputs))
    clock = time.perf_counter_ns
    k = 0
    for _ in range(repeats):
        for x in inputs:
            t0 = clock()
            fn(x)
            out[k] = clock() - t0
            k += 1
    return out / 1e3


def latency_fields(t_us: np.ndarray, digits: int = 3) -> dict[str, Any]:
    """``median_us``, ``p99_us``, ``calls`` and ``budget_fraction`` (median / 1 ms) of ``t_us``."""
    med = float(np.median(t_us))
    return {
        "median_us": round(med, digits),
        "p99_us": round(float(np.percentile(t_us, 99)), digits),
        "calls": int(t_us.size),
        "budget_fraction": round(med / BUDGET_US, digits + 2),
    }
