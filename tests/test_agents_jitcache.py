"""The agents' compiled entry points are keyed by the sources they compile in (rip_env.jitcache).

numba's on-disk cache checks only the file a kernel is defined in; a cached ``st_step`` carries
the machine code of the RLS, the gate, the filters, the excitation and the state estimator, so
without a stamp an edit of ``agents/rls.py`` would leave a stale ``st_step`` running.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rip_env.jitcache import source_stamp


def _closure(kernel: object) -> list[object]:
    cells = getattr(kernel, "py_func").__closure__ or ()
    return [cell.cell_contents for cell in cells]


def test_entry_points_carry_the_stamp_of_every_module_they_compile_in() -> None:
    from agents import (
        balance_stage, credibility, excitation, filters, fixed_lqr, gate, observer, rls, self_tuning, state_estimator,
    )

    assert _closure(state_estimator.estimator_step) == [source_stamp(filters)]
    assert _closure(fixed_lqr.feedback_step) == [source_stamp(filters, state_estimator)]
    assert _closure(self_tuning.st_step) == [
        source_stamp(credibility, excitation, filters, gate, observer, rls, state_estimator)
    ]
    assert _closure(balance_stage.kalman_balance_step) == [source_stamp(observer, state_estimator, filters)]


def test_stamp_follows_an_edit_of_a_compiled_in_module(tmp_path: Path) -> None:
    # the stamp of st_step's modules changes when one of them (here a copy of rls.py) changes
    import importlib.util

    from agents import rls

    copy = tmp_path / "rls_copy.py"
    copy.write_text(Path(rls.__file__).read_text(encoding="utf-8"), encoding="utf-8")
    spec = importlib.util.spec_from_file_location("rls_copy", copy)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    before = source_stamp(module)
    copy.write_text(copy.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    assert source_stamp(module) != before


@pytest.mark.parametrize("name", ["st_step", "estimator_step", "feedback_step"])
def test_stamped_kernels_still_run_uncompiled(name: str) -> None:
    # the stamp is a plain string in the closure: py_func stays callable (JIT-off equality)
    from agents import fixed_lqr, self_tuning, state_estimator

    kernel = {"st_step": self_tuning.st_step, "estimator_step": state_estimator.estimator_step,
              "feedback_step": fixed_lqr.feedback_step}[name]
    assert callable(kernel.py_func)
