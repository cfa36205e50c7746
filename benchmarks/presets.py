"""Benchmark presets: which agents, severity families, scenarios, seeds and horizon a run covers.

=========  ==================  ================  =====  ==========  ==========================
preset     families            scenarios         seeds  horizon     purpose
=========  ==================  ================  =====  ==========  ==========================
default    the five, every     none              10     the         the README table (v2),
           level                                        family's    ≤ 5 min on 2 cores
scenarios  none                the eight of the  10     20 s        the v1 table (fixed
                               README                               scenarios)
full       the five            the eight         30     as above    the complete grid
tiny       the five, mildest   the eight         1      6 s; fam.   tests, smoke runs: every
           and hardest level                            ≤ 2 s       scenario's first event
                                                                    (≤ 5 s) happens
=========  ==================  ================  =====  ==========  ==========================

Every preset compares the same agents: the fixed nominal LQR, the self-tuning LQR, the PPO
and SAC policies, and the oracle LQR (redesigned from σ at the measured extension; told the
episode's true plant in the families that change it: an upper bound, not a competitor), plus
``swingup-fixed-lqr`` in the swing-up family only (``TASK_AGENTS``: the swing-up counterpart of
fixed-lqr, so that the family compares two agents). Command-line flags override any field.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from rip_env.errors import InvalidOptionError

AGENTS_COMPARED: tuple[str, ...] = ("fixed-lqr", "self-tuning", "ppo", "sac", "oracle-lqr")
"""Agents of every preset, in table order."""
BOUND_AGENTS: frozenset[str] = frozenset({"oracle-lqr"})
"""Agents that know the true σ: shown as an upper bound, not a competitor."""
TASK_AGENTS: tuple[str, ...] = ("swingup-fixed-lqr",)
"""Agents run only in the families whose task is not ``"balance"`` (``swingup``)."""
ALL_FAMILIES: tuple[str, ...] = ("mismatch", "extension-speed", "sensors", "swingup", "taps")
"""The severity families (``benchmarks.severity``), in table order."""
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
    """Episode horizon of the scenarios [s] (each family has its own)."""
    record_period: float = 0.005
    """Sample period of the plotted trajectories [s]."""
    families: tuple[str, ...] = ()
    """Severity families (``benchmarks.severity``)."""
    task_agents: tuple[str, ...] = TASK_AGENTS
    """Agents added in the families of another task than balance (``TASK_AGENTS``)."""
    family_ends_only: bool = False
    """Run only the mildest and the hardest level of each family."""
    family_horizon: float | None = None
    """Cap on the families' episode horizons [s] (``None``: each family's own)."""

    def with_overrides(
        self,
        agents: tuple[str, ...] | None = None,
        scenarios: tuple[str, ...] | None = None,
        seeds: tuple[int, ...] | None = None,
        duration: float | None = None,
        families: tuple[str, ...] | None = None,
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
        if families is not None:
            changes["families"] = families
        return replace(self, **changes)


PRESETS: dict[str, Preset] = {
    "default": Preset("default", AGENTS_COMPARED, (), tuple(range(10)), 20.0, families=ALL_FAMILIES),
    "scenarios": Preset("scenarios", AGENTS_COMPARED, README_SCENARIOS, tuple(range(10)), 20.0),
    "full": Preset("full", AGENTS_COMPARED, README_SCENARIOS, tuple(range(30)), 20.0, families=ALL_FAMILIES),
    # 6 s: one second past the latest first event of the README scenarios (the steps at 5 s,
    # benchmarks.scenarios.first_event), so no tiny row is an episode where nothing happened;
    # the families' first events are at ≤ 1 s.
    "tiny": Preset("tiny", AGENTS_COMPARED, README_SCENARIOS, (0,), 6.0, families=ALL_FAMILIES,
                   family_ends_only=True, family_horizon=2.0),
}


def get_preset(name: str) -> Preset:
    """The preset called ``name``; raises ``InvalidOptionError`` for an unknown one."""
    if name not in PRESETS:
        raise InvalidOptionError(f"preset: expected one of {list(PRESETS)}, found {name!r}")
    return PRESETS[name]
