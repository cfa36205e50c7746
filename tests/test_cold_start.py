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
    # the tree: every compilation once; the top-level ones (depth 0) are the "compiled" list,
    # and a caller's time includes its callees'
    tree = cold["tree"]
    assert len(tree) == cold["n_compiled"]
    assert [(n, round(t, 3)) for d, n, t, _ in tree if d == 0] == [(n, round(t, 3)) for n, t in cold["compiled"]]
    assert all(0.0 <= own <= total for _, _, total, own in tree)
    warm = cold_start.measure("single", str(tmp_path), record=True)
    assert warm["n_compiled"] == 0, warm["compiled"]
    assert "llvm_s" not in warm
