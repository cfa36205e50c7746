"""Uniform draws from numpy Generators inside compiled kernels.

Each env owns a ``numpy.random.Generator`` (``np_random``); its sensors take one uniform from
it per measurement (the noise is Φ⁻¹(u)) and a reset takes the initial state's uniforms.
Drawing from Python costs a call per env and draw (about 1 µs; the vector env steps 1024 envs
in about 60 µs); ``next_double`` lets the compiled kernels (``rip_env.core``) draw themselves,
through the interface numpy documents for this purpose ("Extending via Numba":
``bit_generator.ctypes.next_double`` and ``bit_generator.ctypes.state_address``).

``Generator.random()`` computes each float64 as ``next_double(state)`` of its bit generator and
``Generator.uniform(low, high)`` as ``low + (high - low)·next_double(state)``, so a kernel that
calls the same function on the same state draws the same stream, and numpy calls before or
after continue it (tests/test_bitgen.py). Conditions, kept by the simulated backend and the
vector env:

- the Generator object is kept alive while its addresses are in use (the addresses point into
  it), and a copy takes its copied Generator's addresses afresh (``__setstate__`` of
  ``SimBackend`` and ``RotaryPendulumExtensibleVectorEnv``, for ``copy.deepcopy`` and pickle);
- no other thread draws from it during the kernel call (numpy's own lock is bypassed; with
  ``parallel=True`` each env, hence each generator, belongs to one thread's block).

From Python (a kernel's ``py_func``, ``NUMBA_DISABLE_JIT=1``) the same call goes through ctypes.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, overload


def generator_pointers(rng: np.random.Generator) -> tuple[int, int]:
    """(address of ``next_double``, address of its state) of ``rng``'s bit generator."""
    iface = rng.bit_generator.ctypes
    fn = ctypes.cast(iface.next_double, ctypes.c_void_p).value
    if not fn or not iface.state_address:  # pragma: no cover - numpy always provides both
        raise ValueError(f"expected a bit generator with a ctypes interface, found {rng.bit_generator!r}")
    return int(fn), int(iface.state_address)


@intrinsic
def _next_double_jit(typingctx: Any, fn: Any, state: Any) -> Any:
    sig = types.float64(types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        void_p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.DoubleType(), [void_p])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], void_p)])

    return sig, codegen


_CFUNCS: dict[int, Any] = {}


def next_double(fn: int, state: int) -> float:
    """The next standard uniform in [0, 1) of the bit generator whose ``generator_pointers``
    are (fn, state). In compiled code a direct call (``_next_double_jit``); from Python (a
    kernel's ``py_func``, ``NUMBA_DISABLE_JIT=1``) through ctypes."""
    fn = int(fn)  # the kernels pass numpy integers
    f = _CFUNCS.get(fn)
    if f is None:
        f = _CFUNCS[fn] = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p)(fn)
    return float(f(int(state)))


@overload(next_double, inline="always")
def _next_double_overload(fn, state):  # type: ignore[no-untyped-def]
    # (numba compares the argument lists of these two functions, annotations included)
    def impl(fn, state):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
        return _next_double_jit(fn, state)

    return impl
