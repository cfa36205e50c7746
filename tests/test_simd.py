"""The vector env's batch step compiles to SIMD code (``rip_env.simd``).

Without vectorization the step is about 4× slower and nothing else would notice: results stay
the same. This compiles the batch kernel afresh (cached code cannot be inspected) and looks
for packed floating-point instructions that only the vectorized loops produce: packed floor
(``rip_env.vecmath.sincos`` and the encoders, in the plant and sensor loops) and packed square
root (the extension drive, in the plant loop).
"""

from __future__ import annotations

import platform
import re

import gymnasium as gym
import numba
import numpy as np
import pytest

import rip_env  # noqa: F401
from rip_env import core
from rip_env.simd import NoAliasCompiler

pytestmark = pytest.mark.skipif(
    platform.machine().lower() not in ("x86_64", "amd64"), reason="checks x86 instructions"
)


def test_batch_step_is_vectorized() -> None:
    fresh = numba.njit(nogil=True, error_model="numpy", pipeline_class=NoAliasCompiler)(
        core.batch_step.py_func
    )
    env = gym.make_vec(
        "RotaryPendulumExtensible-v0", num_envs=8, vectorization_mode="vector_entry_point"
    ).unwrapped
    env._kernel = fresh
    env._kernels = (fresh,)
    env.reset(seed=0)
    env.step(np.zeros((8, 1), dtype=np.float32))
    asm = fresh.inspect_asm(fresh.signatures[0])
    packed_floor = re.findall(r"\bv?(?:rndscale|round)pd\b", asm)
    packed_sqrt = re.findall(r"\bv?sqrtpd\b", asm)
    packed_mul = re.findall(r"\bv?mulpd\b", asm)
    assert packed_floor and packed_sqrt and len(packed_mul) > 100, (
        len(packed_floor), len(packed_sqrt), len(packed_mul)
    )


def test_small_kernels_are_left_to_llvm_to_inline() -> None:
    # numba's IR-level inline="always" gives the same machine code but deep-copies and
    # re-types the whole call tree at every call site, which made a cold first step cost
    # tens of seconds (benchmarks/cold_start.py); LLVM inlines plain callees instead
    # (rip_env.simd.compile_wide). Guards that choice without timing anything.
    from numba.core.registry import CPUDispatcher

    from rip_env import dynamics, sensors, task, vecmath

    inlined = [
        f"{module.__name__}.{name}"
        for module in (core, dynamics, sensors, task, vecmath)
        for name, obj in vars(module).items()
        if isinstance(obj, CPUDispatcher) and obj.targetoptions.get("inline") == "always"
    ]
    assert inlined == [], inlined
