"""benchmarks/cold_start.py: a cold case compiles and reports its LLVM time; the same case
with the cache it filled compiles nothing (every kernel on the single env's path is cached)."""

from __future__ import annotations

from pathlib import Path

from benchmarks import cold_start


def test_cold_then_warm_single(tmp_path: Path) -> None:
    cold = cold_start.measure("single", str(tmp_path), record=True, llvm=True)
    assert cold["call_s"] > 0 and cold["n_compiled"] >= 5
    assert {name for name, _ in cold["compiled"]} >= {"_entry_points.<locals>.sim_step"}
    assert cold["llvm_s"] > 0 and "LLVMPY_FinalizeObject" in cold["llvm_top"]
    # the tree: every compilation once, each caller before its callees (a depth grows by at
    # most one from a row to the next), and a caller's time includes its callees'
    tree = cold["tree"]
    assert len(tree) == cold["n_compiled"] and tree[0][0] == 0
    assert any(depth > 0 for depth, _, _, _ in tree)
    assert all(b[0] <= a[0] + 1 for a, b in zip(tree, tree[1:]))
    assert all(0.0 <= own <= total for _, _, total, own in tree)
    warm = cold_start.measure("single", str(tmp_path), record=True)
    assert warm["n_compiled"] == 0, warm["compiled"]
    assert "llvm_s" not in warm
