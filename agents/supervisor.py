"""The phase graph of a switching agent, as data: ``(stage, event) → next stage``.

A stage does one thing per sample and never chooses what comes next; it raises an event
(``"identified"``, ``"caught"``, ``"fell"``, ...). The ``Supervisor`` is the only place that
knows the active stage: it looks the event up in its table and switches. The table is checked
when the supervisor is built:

- every target names a stage, and every stage's events are the ones it declares;
- every stage is reachable from the initial one;
- no (stage, event) pair is listed twice.

``agents.pipeline`` holds the commissioning graph; ``docs/agents.md`` prints it, and a test
compares the two.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from rip_env.errors import InvalidOptionError


@dataclass(frozen=True)
class PhaseGraph:
    """A validated transition table.

    Parameters
    ----------
    initial
        The stage an episode starts in.
    events
        Stage name → the events that stage may raise.
    transitions
        (stage, event) → next stage.
    """

    initial: str
    events: Mapping[str, tuple[str, ...]]
    transitions: Mapping[tuple[str, str], str]

    def __post_init__(self) -> None:
        stages = set(self.events)
        if self.initial not in stages:
            raise InvalidOptionError(f"phase graph: initial stage {self.initial!r} is not one of {sorted(stages)}")
        for (stage, event), target in self.transitions.items():
            if stage not in stages:
                raise InvalidOptionError(f"phase graph: ({stage!r}, {event!r}): unknown stage {stage!r}")
            if event not in self.events[stage]:
                raise InvalidOptionError(
                    f"phase graph: ({stage!r}, {event!r}): stage {stage!r} raises only {list(self.events[stage])}"
                )
            if target not in stages:
                raise InvalidOptionError(
                    f"phase graph: ({stage!r}, {event!r}) → {target!r}: expected one of {sorted(stages)}"
                )
        reached = {self.initial}
        frontier = [self.initial]
        while frontier:
            s = frontier.pop()
            for (src, _), dst in self.transitions.items():
                if src == s and dst not in reached:
                    reached.add(dst)
                    frontier.append(dst)
        unreachable = sorted(stages - reached)
        if unreachable:
            raise InvalidOptionError(f"phase graph: stage(s) {unreachable} cannot be reached from {self.initial!r}")

    def next(self, stage: str, event: str) -> str | None:
        """The stage ``event`` leads to from ``stage``, or None if the table has no such row
        (the event is then only logged)."""
        return self.transitions.get((stage, event))

    def rows(self) -> list[tuple[str, str, str]]:
        """The table as (stage, event, next stage) rows, in insertion order."""
        return [(s, e, t) for (s, e), t in self.transitions.items()]


@dataclass
class Supervisor:
    """Holds the active stage of one episode and applies the graph to raised events."""

    graph: PhaseGraph
    stage: str = ""
    log: list[tuple[float, str, str, str]] = field(default_factory=list)
    """(time [s], stage, event, next stage or "") of every event raised."""

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Back to the initial stage; clears the log."""
        self.stage = self.graph.initial
        self.log = []

    def raise_event(self, t: float, event: str) -> str | None:
        """Apply ``event`` raised at time ``t`` by the active stage; returns the new stage if
        the table switches, else None."""
        if event not in self.graph.events[self.stage]:
            raise InvalidOptionError(
                f"stage {self.stage!r} raised {event!r}; it declares only {list(self.graph.events[self.stage])}"
            )
        target = self.graph.next(self.stage, event)
        self.log.append((t, self.stage, event, target or ""))
        if target is not None:
            self.stage = target
        return target
