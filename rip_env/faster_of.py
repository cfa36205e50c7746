"""Run the faster of two kernels that compute the same thing, chosen by timing them in turn.

The vector env's batch step exists twice (``rip_env.core.batch_step`` on one thread,
``batch_step_parallel`` on numba's threads) with bit-identical results, and which of them is
faster depends on what else the machine is doing, which no rule fixed in advance can know.
Measured on a 2-core VM (``benchmarks/perf_env.py``, ``threads`` and ``contention`` rows,
2026-12-24): with the machine to itself the threads made a step at 4096 and 16384 envs 1.1-1.9×
faster; two processes stepping a vector env each on threads at the same time made 0.02-0.37
of the steps of two on one thread, because each process's threads wait at the end of every
step for a thread the other process has taken the core from.

``FasterOf`` calls the two kernels alternately for ``probe`` calls each (fewer where the
second one's first two calls both took more than ``slowdown`` times the first one's median),
keeps the one whose median call took less (the second one only if it is faster by more than
``margin``) and runs it. It times both again after ``every`` calls (twice as many after each
probe that kept the same kernel, up to ``BACKOFF`` × ``every``: probing the slower kernel
costs too, most of all where the threads compete with another process), or at once when
``slow_calls`` calls in a row of the second kernel, once chosen, took more than ``slowdown``
times its probe median (another process has started competing for the cores: the cost of a
wrong choice stays a few calls). The first kernel is the safe one and is not watched: one
thread slows down a little when another process competes, and a probe then would only slow
that process down in turn (two processes watching both kernels set off each other's probes).
Timing a call costs two clock reads, well under a microsecond against the hundreds a batch
step takes at the sizes where this is used. Since the kernels give the same results, which one
ran never shows in them.

With it (``parallel="auto"``), the same rows gave: alone, the threads (1.2-2.0× one thread);
two processes, 0.87-1.05 of the steps of two on one thread.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

PROBE = 8
"""Calls of each kernel per probe."""

EVERY = 1000
"""Calls of the chosen kernel before the first re-probe (about 0.15-0.6 s of stepping at
4096-16384 envs)."""

BACKOFF = 32
"""The longest interval between probes, in units of ``every``."""

MARGIN = 0.1
"""How much faster [fraction of the first kernel's median] the second kernel must be to be
chosen: the first is the safer one (one thread loses little where threads would have won,
threads on shared cores lose much more, module docstring)."""

SLOWDOWN = 1.5
"""A call of the second kernel, chosen, slower than this × its probe median counts as slow."""

SLOW_CALLS = 4
"""Slow calls in a row that start a probe at once."""


class FasterOf:
    """The faster of ``first`` and ``second`` (module docstring), called as either.

    Parameters
    ----------
    first, second
        Callables with the same arguments and results; ``first`` is the default (kept on a tie).
    probe, every, margin, slowdown, slow_calls
        See ``PROBE``, ``EVERY``, ``MARGIN``, ``SLOWDOWN``, ``SLOW_CALLS``.
    clock
        A monotonic clock [s]; ``time.perf_counter`` unless a test injects one.

    ``chosen`` is 0 or 1: the kernel used outside probes, 0 until the first probe has ended;
    ``probes`` counts the probes completed; ``interval`` is the calls between the last probe
    and the next (unless a slowdown starts it sooner).
    """

    def __init__(
        self,
        first: Callable[..., Any],
        second: Callable[..., Any],
        probe: int = PROBE,
        every: int = EVERY,
        margin: float = MARGIN,
        slowdown: float = SLOWDOWN,
        slow_calls: int = SLOW_CALLS,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        if probe < 1 or every < 0 or not 0.0 <= margin < 1.0 or slowdown <= 1.0 or slow_calls < 1:
            raise ValueError(
                f"FasterOf: expected probe >= 1, every >= 0, 0 <= margin < 1, slowdown > 1, "
                f"slow_calls >= 1, found {probe}, {every}, {margin}, {slowdown}, {slow_calls}"
            )
        self.kernels = (first, second)
        self.probe = probe
        self.every = every
        self.margin = margin
        self.slowdown = slowdown
        self.slow_calls = slow_calls
        self._clock = clock
        self.chosen = 0
        self.probes = 0
        self._times: tuple[list[float], list[float]] = ([], [])
        self._left = 0  # calls of the chosen kernel before the next probe
        self.interval = every
        self._limit = 0.0  # a call of the chosen second kernel slower than this [s] is slow
        self._slow = 0  # slow calls in a row
        self._restart = False  # the probe under way was started by slow calls

    def __call__(self, *args: Any) -> Any:
        if self._left > 0:
            self._left -= 1
            if self.chosen == 0:
                return self.kernels[0](*args)
            start = self._clock()
            result = self.kernels[self.chosen](*args)
            if self._clock() - start > self._limit:
                self._slow += 1
                if self._slow >= self.slow_calls:
                    self._left = 0
                    self._restart = True
            else:
                self._slow = 0
            return result
        t0, t1 = self._times
        which = 0 if len(t0) <= len(t1) else 1
        start = self._clock()
        result = self.kernels[which](*args)
        self._times[which].append(self._clock() - start)
        # A second kernel whose every call so far took more than slowdown × the first's median
        # will not be chosen: the probe ends early (where threads compete with another process,
        # each of their calls costs that process too).
        hopeless = (
            which == 1 and len(t1) >= 2 and min(t1) > self.slowdown * sorted(t0)[len(t0) // 2]
        )
        if hopeless or len(t0) == len(t1) == self.probe:
            m0, m1 = sorted(t0)[len(t0) // 2], sorted(t1)[len(t1) // 2]
            chosen = 1 if m1 < (1.0 - self.margin) * m0 else 0
            if self.probes == 0 or chosen != self.chosen or self._restart:
                self.interval = self.every
            else:
                self.interval = min(2 * self.interval, BACKOFF * self.every)
            self.chosen = chosen
            self._limit = self.slowdown * m1
            self._slow = 0
            self._restart = False
            self.probes += 1
            t0.clear()
            t1.clear()
            self._left = self.interval
        return result
