"""How the vector env's loops over envs compile to SIMD code.

The batch kernels (``rip_env.core.batch_step``, with ``rip_env.dynamics.advance_columns``
inlined) loop over envs through some twenty arrays, one env per column. LLVM vectorizes such a
loop (several envs per instruction, each lane computing exactly what the scalar code computes)
only when

- the loop body makes no calls: no C library functions (``rip_env.trig`` replaces sin, cos
  and the float modulo), no exception branches (error_model "numpy": a division by zero gives
  inf or NaN), no reference counting of arrays passed to helpers that write into them;
- every address is an affine function of the loop counter: loops run from 0 with a
  non-negative offset, which lets LLVM drop numba's negative-index wraparound;
- no two arrays can overlap. numba cannot know that its array arguments are distinct, so
  LLVM would need a runtime check per pair of a written and an accessed array, and with twenty
  arrays it gives up. ``NoAliasCompiler`` compiles a kernel with numba's ``noalias`` flag,
  which marks every pointer argument ``noalias``: a promise, kept by the vector env, that the
  arrays it passes are distinct allocations.

tests/test_simd.py checks that the compiled batch step contains vector instructions.
"""

from __future__ import annotations

from typing import Any

from numba.core.compiler import Compiler


class NoAliasCompiler(Compiler):
    """numba's default compiler with its ``noalias`` flag set (module docstring).

    Use as ``numba.njit(..., pipeline_class=NoAliasCompiler)`` only for kernels whose array
    arguments never share memory: a write through one array that another argument aliases is
    undefined behaviour under this flag.
    """

    def define_pipelines(self) -> list[Any]:
        self.state.flags.noalias = True
        return super().define_pipelines()  # type: ignore[no-any-return]
