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
after continue it (tests/test_bitgen.py). Conditions, kept by the simulated backend:

- the Generator object is kept alive while its addresses are in use (the addresses point into
  it), and a copy takes its copied Generator's addresses afresh (``SimBackend.__setstate__``,
  for ``copy.deepcopy`` and pickle);
- no other thread draws from it during the kernel call (numpy's own lock is bypassed).

From Python (a kernel's ``py_func``, ``NUMBA_DISABLE_JIT=1``) the same call goes through ctypes.

The vector env draws differently (second half of this module): it holds its envs' PCG64 states
side by side in one array and steps them with ``pcg64_step``, numpy's PCG64 written out, so
that a draw is neither a call nor two pointer dereferences into scattered objects; the
Generators take the array's state before Python draws from them (``pcg64_store``) and give it
back after (``pcg64_load``). Same streams, bit for bit (tests/test_bitgen.py, and the vector
env against single envs in tests/test_vector.py).
"""

from __future__ import annotations

import ctypes
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, overload
from numpy.typing import NDArray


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


# ---------------------------------------------------------------------------------------------
# PCG64 states held in a batch array (the vector env)
#
# Through ``next_double`` each draw calls into the bit generator and reads its state through
# two pointers into a separately allocated object: for 16 384 envs that is two cache misses
# per env and step (28 % of a vector step at N = 16 384, benchmarks/perf_env.py). The vector
# env therefore keeps its envs' PCG64 states side by side in one (4, N) uint64 array and
# draws from them with ``pcg64_step``, numpy's PCG64 (XSL-RR 128/64, the default bit generator
# of ``np.random.default_rng`` and of Gymnasium's seeding) written out in 64-bit arithmetic,
# which needs no call and vectorizes. ``pcg64_load`` and ``pcg64_store`` move a state between
# the array and the Generator, so that numpy draws before and after continue the same stream
# (tests/test_bitgen.py).

PCG64_MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645
"""numpy's PCG64 multiplier (PCG_DEFAULT_MULTIPLIER_128)."""

_MASK64 = (1 << 64) - 1
_MASK128 = (1 << 128) - 1
_TO_DOUBLE = 1.0 / 9007199254740992.0  # 2**-53: numpy's next_double is (next64 >> 11)·2**-53


def pcg64_step(lo: Any, hi: Any, inc_lo: Any, inc_hi: Any) -> tuple[Any, Any, float]:
    """One PCG64 draw from the 128-bit state (hi·2⁶⁴ + lo) with increment (inc_hi·2⁶⁴ +
    inc_lo), all uint64: returns (new lo, new hi, u) with u = numpy's ``next_double``, the
    standard uniform in [0, 1) that ``Generator.random()`` gives from the same state.

    From Python (``NUMBA_DISABLE_JIT=1``, a kernel's ``py_func``) in Python integers; in
    compiled code the overload below, in wrapping uint64 arithmetic."""
    s = ((int(hi) << 64) | int(lo)) * PCG64_MULTIPLIER + ((int(inc_hi) << 64) | int(inc_lo))
    s &= _MASK128
    new_lo, new_hi = s & _MASK64, s >> 64
    x = new_hi ^ new_lo
    r = new_hi >> 58
    out = ((x >> r) | (x << ((64 - r) & 63))) & _MASK64
    return np.uint64(new_lo), np.uint64(new_hi), (out >> 11) * _TO_DOUBLE


_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_MUL_HI = np.uint64(PCG64_MULTIPLIER >> 64)
_MUL_LO = np.uint64(PCG64_MULTIPLIER & _MASK64)
_MUL_LO0 = np.uint64((PCG64_MULTIPLIER & _MASK64) & 0xFFFFFFFF)
_MUL_LO1 = np.uint64((PCG64_MULTIPLIER & _MASK64) >> 32)


@overload(pcg64_step)
def _pcg64_step_overload(lo, hi, inc_lo, inc_hi):  # type: ignore[no-untyped-def]
    def impl(lo, hi, inc_lo, inc_hi):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
        # state·multiplier mod 2**128: lo·m_lo in full (its high word from 32-bit halves),
        # plus the low words of the cross products.
        a0 = lo & _M32
        a1 = lo >> _S32
        p00 = a0 * _MUL_LO0
        p01 = a0 * _MUL_LO1
        p10 = a1 * _MUL_LO0
        p11 = a1 * _MUL_LO1
        mid = (p00 >> _S32) + (p01 & _M32) + (p10 & _M32)
        mul_hi = p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32)
        prod_lo = lo * _MUL_LO
        prod_hi = mul_hi + lo * _MUL_HI + hi * _MUL_LO
        new_lo = prod_lo + inc_lo
        carry = np.uint64(1) if new_lo < prod_lo else np.uint64(0)
        new_hi = prod_hi + inc_hi + carry
        x = new_hi ^ new_lo
        r = new_hi >> np.uint64(58)
        out = (x >> r) | (x << ((np.uint64(64) - r) & np.uint64(63)))
        return new_lo, new_hi, np.float64(out >> np.uint64(11)) * _TO_DOUBLE

    return impl


@numba.njit(nogil=True, error_model="numpy")
def pcg64_draw(st: NDArray[np.uint64], k: int) -> float:
    """The next standard uniform of the PCG64 state in column k of ``st`` (4, N) uint64
    [state low, state high, increment low, increment high], advancing it in place."""
    lo, hi, u = pcg64_step(st[0, k], st[1, k], st[2, k], st[3, k])
    st[0, k] = lo
    st[1, k] = hi
    return u


def _pcg64(rng: np.random.Generator) -> np.random.PCG64:
    bg = rng.bit_generator
    if type(bg) is not np.random.PCG64:
        raise TypeError(
            f"expected a Generator on numpy's PCG64 (Gymnasium's seeding), found {type(bg).__name__}"
        )
    return bg


def pcg64_load(rng: np.random.Generator, st: NDArray[np.uint64], k: int) -> None:
    """Copy the state of ``rng`` (a PCG64 Generator) into column k of ``st``."""
    s = _pcg64(rng).state["state"]
    state, inc = int(s["state"]), int(s["inc"])
    st[0, k], st[1, k] = state & _MASK64, state >> 64
    st[2, k], st[3, k] = inc & _MASK64, inc >> 64


def pcg64_store(st: NDArray[np.uint64], k: int, rng: np.random.Generator) -> None:
    """Set the state of ``rng`` from column k of ``st``; its buffered 32-bit half (which
    ``next_double`` neither uses nor changes) is kept."""
    bg = _pcg64(rng)
    full = bg.state
    full["state"] = {
        "state": (int(st[1, k]) << 64) | int(st[0, k]),
        "inc": (int(st[3, k]) << 64) | int(st[2, k]),
    }
    bg.state = full
