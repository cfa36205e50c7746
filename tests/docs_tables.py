"""Read the phase tables of docs/agents.md, for the tests that hold the code to them."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "agents.md"


def phase_table(heading: str) -> dict[tuple[str, str], str]:
    """The (phase, event) → next phase rows (| `a` | `b` | `c` |) of the section ``## heading``
    of docs/agents.md, up to the next heading of the same or a higher level."""
    text = DOC.read_text(encoding="utf-8")
    m = re.search(rf"^(#+) {re.escape(heading)}\s*$", text, flags=re.M)
    if m is None:
        raise AssertionError(f"docs/agents.md: no section {heading!r}")
    level = len(m.group(1))
    rest = text[m.end():]
    stop = re.search(rf"^#{{1,{level}}} ", rest, flags=re.M)
    body = rest[: stop.start()] if stop else rest
    rows = re.findall(r"^\| `(\w+)` \| `(\w+)` \| `(\w+)` \|$", body, flags=re.M)
    return {(p, e): t for p, e, t in rows}
