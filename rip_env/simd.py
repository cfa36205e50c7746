"""How the vector env's loops over envs compile to SIMD code.

The batch kernels (``rip_env.core.batch_step``, with ``rip_env.dynamics.advance_columns``
inlined) loop over envs through some twenty arrays, one env per column. LLVM vectorizes such a
loop (several envs per instruction, each lane computing exactly what the scalar code computes)
only when

- the loop body makes no calls: no C library functions (``rip_env.vecmath`` replaces sin, cos
  and the float modulo), no exception branches (error_model "numpy": a division by zero gives
  inf or NaN), no reference counting of arrays passed to helpers that write into them;
- every kernel the loop body calls is inlined into it. The small kernels (``rip_env.dynamics``,
  ``sensors``, ``task``, ``vecmath``) are ordinary numba functions, each compiled on its own
  and linked into its callers as LLVM code; ``compile_wide`` raises LLVM's inlining threshold
  while the batch kernel compiles, so LLVM inlines all of them into its loops. (numba's own
  IR-level ``inline="always"`` gives the same machine code but copies and re-types the whole
  call tree in Python: with it a cold first vector step took 89 s of CPU time against 25.5 s
  without, the first single step 28.5 s against 13.7 s, in one run of
  benchmarks/cold_start.py on a busy 2-core VM);
- every address is an affine function of the loop counter: loops run from 0 with a
  non-negative offset, which lets LLVM drop numba's negative-index wraparound;
- no two arrays can overlap. numba cannot know that its array arguments are distinct, so
  LLVM would need a runtime check per pair of a written and an accessed array, and with twenty
  arrays it gives up. ``NoAliasCompiler`` compiles a kernel with numba's ``noalias`` flag,
  which marks every pointer argument ``noalias``: a promise, kept by the vector env, that the
  arrays it passes are distinct allocations.

``compile_wide`` compiles a kernel with that inlining threshold and with LLVM told to use 8 lanes per vector (512-bit AVX-512
registers on CPUs that have them, two 256-bit ones on AVX2 CPUs): LLVM's cost model otherwise
picks 4 lanes on AVX-512 CPUs, and the batch step is compute-bound (the plant loop takes about
20 % less time at 8 lanes). Both settings are process-wide, so they are set only while
the kernel compiles and reset right after.

tests/test_simd.py checks that the compiled batch step contains vector instructions.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from typing import Any

import llvmlite.binding as llvm
import numba
from numba.core.compiler import Compiler
from numba.core.dispatcher import Dispatcher

LANES = 8
"""Vector lanes (float64 values per instruction) ``compile_wide`` asks LLVM for."""

INLINE_THRESHOLD = 100_000
"""LLVM's inlining threshold while ``compile_wide`` compiles: high enough that every kernel the
batch step calls is inlined into its loops (module docstring)."""

_O3_INLINE_THRESHOLD = 250
"""LLVM's threshold at numba's default optimisation level 3, restored after a compilation (an
option once set stays set, so "unset" is not available)."""

_compile_lock = threading.Lock()


class NoAliasCompiler(Compiler):
    """numba's default compiler with its ``noalias`` flag set (module docstring).

    Use as ``numba.njit(..., pipeline_class=NoAliasCompiler)`` only for kernels whose array
    arguments never share memory: a write through one array that another argument aliases is
    undefined behaviour under this flag.
    """

    def define_pipelines(self) -> list[Any]:
        self.state.flags.noalias = True
        return super().define_pipelines()  # type: ignore[no-any-return]


def compiled_entry(kernel: Any, args: tuple[Any, ...]) -> Any:
    """The machine code ``kernel`` (a numba dispatcher) was compiled to for the types of
    ``args`` (``compile_wide``), as a callable that skips the dispatcher's matching of those
    types against its signatures: with the batch step's 42 arguments that matching takes about
    a third of the call (``benchmarks/perf_env.py``, breakdown rows). Every later call must pass
    arguments of exactly these types, which the vector env's own arrays guarantee; numba does
    not check them there. ``kernel`` itself where there is no such code (JIT off)."""
    if not isinstance(kernel, Dispatcher):
        return kernel
    compiled = kernel.overloads.get(tuple(numba.typeof(a) for a in args))
    return kernel if compiled is None else compiled.entry_point


def compile_wide(kernel: Any, args: tuple[Any, ...]) -> None:
    """Compile ``kernel`` (a numba dispatcher) for the types of ``args`` with ``LANES`` lanes
    per vector, or load it from numba's cache (where it was compiled so before).

    With a forced width LLVM prints a remark to the process's stderr for every loop it cannot
    vectorize (scalar loops such as the profile search); those lines are dropped, anything
    else written to stderr meanwhile is passed on.
    """
    if not isinstance(kernel, Dispatcher):  # NUMBA_DISABLE_JIT=1: plain Python
        return
    signature = tuple(numba.typeof(a) for a in args)
    with _compile_lock, tempfile.TemporaryFile() as captured:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(captured.fileno(), 2)
        llvm.set_option("", f"--force-vector-width={LANES}")
        llvm.set_option("", f"--inline-threshold={INLINE_THRESHOLD}")
        try:
            kernel.compile(signature)
        finally:
            llvm.set_option("", "--force-vector-width=0")
            llvm.set_option("", f"--inline-threshold={_O3_INLINE_THRESHOLD}")
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            captured.seek(0)
            for line in captured.read().decode(errors="replace").splitlines(keepends=True):
                if not (line.startswith("remark: ") and "vectoriz" in line):
                    sys.stderr.write(line)
