"""Benchmark presets: which agents, scenarios, seeds and horizon a run covers.

=========  ===========================================  =====  =======  ==================
preset     scenarios                                    seeds  horizon  purpose
=========  ===========================================  =====  =======  ==================
default    the eight of the README                      10     20 s     the README table,
                                                                        < 5 min on 2 cores
full       the eight                                    30     20 s     the complete grid
tiny       the eight                                    1      6 s      tests, smoke runs:
                                                                        every scenario's
                                                                        first event (≤ 5 s)
                                                                        happens
=========  ===========================================  =====  =======  ==================

Every preset compares the same agents: the fixed nominal LQR, the self-tuning LQR, the PPO
and SAC policies, and the oracle LQR (redesigned from the true σ at every sample: an upper
bound, not a competitor). Command-line flags override any field.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from rip_env.errors import InvalidOptionError

AGENTS_COMPARED: tuple[str, ...] = ("fixed-lqr", "self-tuning", "ppo", "sac", "oracle-lqr")
"""Agents of every preset, in table order."""
BOUND_AGENTS: frozenset[str] = frozenset({"oracle-lqr"})
"""Agents that know the true σ: shown as an upper bound, not a competitor."""
README_SCENARIOS: tuple[str, ...] = (
    "nominal", "long", "ramp", "step", "periodic", "random-steps", "step-push", "sensor-stress",
)


@dataclass(frozen=True)
class Preset:
    """A benchmark grid: agents × scenarios × seeds, each episode ``duration`` [s] long."""

    name: str
    agents: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    duration: float
    """Episode horizon [s]."""
    record_period: float = 0.005
    """Sample period of the plotted trajectories [s]."""

    def with_overrides(
        self,
        agents: tuple[str, ...] | None = None,
        scenarios: tuple[str, ...] | None = None,
        seeds: tuple[int, ...] | None = None,
        duration: float | None = None,
    ) -> Preset:
        """A copy with the given fields replaced (``None`` keeps the preset's)."""
        changes: dict[str, object] = {}
        if agents is not None:
            changes["agents"] = agents
        if scenarios is not None:
            changes["scenarios"] = scenarios
        if seeds is not None:
            changes["seeds"] = seeds
        if duration is not None:
            changes["duration"] = duration
        return replace(self, **changes)


PRESETS: dict[str, Preset] = {
    "default": Preset("default", AGENTS_COMPARED, README_SCENARIOS, tuple(range(10)), 20.0),
    "full": Preset("full", AGENTS_COMPARED, README_SCENARIOS, tuple(range(30)), 20.0),
    # 6 s: one second past the latest first event of the README scenarios (the steps at 5 s,
    # benchmarks.scenarios.first_event), so no tiny row is an episode where nothing happened.
    "tiny": Preset("tiny", AGENTS_COMPARED, README_SCENARIOS, (0,), 6.0),
}


def get_preset(name: str) -> Preset:
    """The preset called ``name``; raises ``InvalidOptionError`` for an unknown one."""
    if name not in PRESETS:
        raise InvalidOptionError(f"preset: expected one of {list(PRESETS)}, found {name!r}")
    return PRESETS[name]
