"""``rip_env.faster_of.FasterOf``: which kernel it runs, on a clock the test drives.

Each fake kernel advances the clock by its current cost and records that it ran, so the test
sets which one is faster and checks the choice, the alternation while probing, the re-probe
after ``every`` calls and the margin.
"""

from __future__ import annotations

import pytest

from rip_env.faster_of import FasterOf


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _pair(clock: _Clock, costs: list[float], log: list[int]):  # type: ignore[no-untyped-def]
    def make(i: int):  # type: ignore[no-untyped-def]
        def kernel(x: int) -> int:
            clock.t += costs[i]
            log.append(i)
            return x + 1

        return kernel

    return make(0), make(1)


def test_probes_alternately_then_runs_the_faster() -> None:
    clock, log = _Clock(), []
    costs = [2.0, 1.0]
    f = FasterOf(*_pair(clock, costs, log), probe=3, every=4, clock=clock)
    assert [f(k) for k in range(6)] == [1, 2, 3, 4, 5, 6]  # results pass through
    assert log == [0, 1, 0, 1, 0, 1] and f.chosen == 1 and f.probes == 1
    log.clear()
    for k in range(4):
        f(k)
    assert log == [1, 1, 1, 1]
    # the load changes: the second kernel becomes the slower one; the next probe sees it
    costs[1] = 3.0
    log.clear()
    for k in range(6 + 4):
        f(k)
    assert log == [0, 1, 0, 1, 0, 1, 0, 0, 0, 0] and f.chosen == 0 and f.probes == 2


def test_a_slowdown_of_the_chosen_kernel_probes_at_once() -> None:
    clock, log = _Clock(), []
    costs = [2.0, 1.0]
    f = FasterOf(*_pair(clock, costs, log), probe=2, every=100, slowdown=1.5, slow_calls=3,
                 clock=clock)
    for k in range(4 + 5):
        f(k)
    assert f.chosen == 1 and f.probes == 1
    costs[1] = 1.4  # slower, but within the slowdown: no probe
    for k in range(5):
        f(k)
    assert f.probes == 1
    costs[1] = 5.0  # another process took the cores: three slow calls, then a probe
    log.clear()
    for k in range(3 + 4 + 2):
        f(k)
    assert log == [1, 1, 1, 0, 1, 0, 1, 0, 0] and f.chosen == 0 and f.probes == 2
    # the first kernel, chosen, is not watched: no probe however slow it gets
    costs[0] = 50.0
    log.clear()
    for k in range(10):
        f(k)
    assert log == [0] * 10 and f.probes == 2


def test_a_hopeless_second_kernel_ends_the_probe_early() -> None:
    clock, log = _Clock(), []
    costs = [1.0, 1.6]  # more than slowdown × the first's median
    f = FasterOf(*_pair(clock, costs, log), probe=8, every=5, slowdown=1.5, clock=clock)
    for k in range(4 + 5):
        f(k)
    assert log == [0, 1, 0, 1] + [0] * 5 and f.chosen == 0 and f.probes == 1
    costs[1] = 1.4  # slower, but not hopeless: the probe goes to its end
    log.clear()
    for k in range(16):
        f(k)
    assert log == [0, 1] * 8 and f.chosen == 0 and f.probes == 2


def test_slow_calls_must_be_in_a_row() -> None:
    clock, log = _Clock(), []
    costs = [2.0, 1.0]
    f = FasterOf(*_pair(clock, costs, log), probe=2, every=100, slowdown=1.5, slow_calls=3,
                 clock=clock)
    for k in range(4):
        f(k)
    assert f.chosen == 1
    log.clear()
    for cost in (2.0, 2.0, 1.0, 2.0, 2.0, 1.0, 1.0, 1.0, 1.0):
        costs[1] = cost
        f(0)
    assert log == [1] * 9 and f.probes == 1  # a probe would have run the other kernel


def test_probes_grow_rarer_while_the_choice_holds() -> None:
    from rip_env.faster_of import BACKOFF

    clock, log = _Clock(), []
    costs = [2.0, 1.0]
    f = FasterOf(*_pair(clock, costs, log), probe=1, every=2, clock=clock)
    intervals = []
    for _ in range(8):
        probes = f.probes
        while f.probes == probes:
            f(0)
        intervals.append(f.interval)
        for _ in range(f.interval):
            f(0)
    assert intervals == [2, 4, 8, 16, 32, 64, 2 * BACKOFF, 2 * BACKOFF]
    costs[1] = 3.0  # the choice changes: back to every
    while f.probes == 8:
        f(0)
    assert f.chosen == 0 and f.interval == 2


def test_the_second_kernel_must_beat_the_margin() -> None:
    clock, log = _Clock(), []
    f = FasterOf(*_pair(clock, [1.0, 0.97], log), probe=2, every=3, margin=0.05, clock=clock)
    for k in range(4 + 3):
        f(k)
    assert f.chosen == 0 and log[4:] == [0, 0, 0]
    clock2, log2 = _Clock(), []
    g = FasterOf(*_pair(clock2, [1.0, 0.9], log2), probe=2, every=3, margin=0.05, clock=clock2)
    for k in range(4 + 3):
        g(k)
    assert g.chosen == 1 and log2[4:] == [1, 1, 1]


def test_median_ignores_one_slow_call() -> None:
    # the first call of a threaded kernel starts numba's thread pool: one outlier must not decide
    clock, log = _Clock(), []
    costs = [2.0, 1.0]
    a, b = _pair(clock, costs, log)
    first_b = [True]

    def b_with_start(x: int) -> int:
        if first_b[0]:
            clock.t += 100.0
            first_b[0] = False
        return b(x)

    f = FasterOf(a, b_with_start, probe=5, every=1, clock=clock)
    for k in range(10):
        f(k)
    assert f.chosen == 1


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"probe": 0}, "expected probe >= 1"),
    ({"every": -1}, "every >= 0"),
    ({"margin": 1.0}, "0 <= margin < 1"),
    ({"slowdown": 1.0}, "slowdown > 1"),
    ({"slow_calls": 0}, "slow_calls >= 1"),
])
def test_bad_settings_raise(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        FasterOf(abs, abs, **kwargs)  # type: ignore[arg-type]
