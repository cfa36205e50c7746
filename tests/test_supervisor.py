"""The phase graph (agents.supervisor): validation when built, switching by table."""

from __future__ import annotations

import pytest

from agents.supervisor import PhaseGraph, Supervisor
from rip_env.errors import InvalidOptionError

EVENTS = {"a": ("go", "stay"), "b": ("back",), "c": ()}


def test_switches_by_table_and_logs():
    g = PhaseGraph("a", EVENTS, {("a", "go"): "b", ("b", "back"): "a", ("a", "stay"): "c"})
    s = Supervisor(g)
    assert s.stage == "a"
    assert s.raise_event(0.1, "go") == "b" and s.stage == "b"
    assert s.raise_event(0.2, "back") == "a"
    assert s.log == [(0.1, "a", "go", "b"), (0.2, "b", "back", "a")]
    with pytest.raises(InvalidOptionError, match="declares only"):
        s.raise_event(0.3, "back")
    s.reset()
    assert s.stage == "a" and s.log == []


@pytest.mark.parametrize(
    "initial, table, match",
    [
        ("z", {("a", "go"): "b"}, "initial stage"),
        ("a", {("q", "go"): "b"}, "unknown stage"),
        ("a", {("a", "jump"): "b"}, "raises only"),
        ("a", {("a", "go"): "z"}, "expected one of"),
        ("a", {("a", "go"): "b"}, "cannot be reached"),  # c unreachable
    ],
)
def test_bad_tables_are_refused(initial, table, match):
    with pytest.raises(InvalidOptionError, match=match):
        PhaseGraph(initial, EVENTS, table)
