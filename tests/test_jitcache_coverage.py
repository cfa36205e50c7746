"""Every disk-cached kernel of ``rip_env`` and ``agents`` that compiles in kernels of another
module carries a source stamp covering those modules (``rip_env.jitcache``).

numba's cache checks only the file a kernel is defined in; a cached kernel that calls
``agents.lqr._dare_eigen`` from ``agents/observer.py`` would go on running the old Riccati
code after an edit of ``agents/lqr.py``. This walks each kernel's code for the compiled
functions it reaches (through globals, module attributes and closures, transitively) instead
of listing kernels by hand, so a new kernel cannot miss its stamp unnoticed.
"""

from __future__ import annotations

import importlib
import pkgutil
import types
from collections.abc import Iterator

import pytest
from numba.core.caching import NullCache
from numba.core.registry import CPUDispatcher

import agents
import rip_env
from rip_env.jitcache import stamped_modules

_SKIP = ("rip_env.hardware.ccore",)  # needs the built C library, has no kernels


def _modules() -> list[types.ModuleType]:
    out = []
    for pkg in (rip_env, agents):
        for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if m.name not in _SKIP:
                out.append(importlib.import_module(m.name))
    return out


def _codes(code: types.CodeType) -> Iterator[types.CodeType]:
    yield code
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _codes(c)


def _called(d: CPUDispatcher) -> list[CPUDispatcher]:
    f = d.py_func
    found = [c.cell_contents for c in (f.__closure__ or ()) if isinstance(c.cell_contents, CPUDispatcher)]
    for code in _codes(f.__code__):
        for name in code.co_names:
            v = f.__globals__.get(name)
            if isinstance(v, CPUDispatcher):
                found.append(v)
            elif isinstance(v, types.ModuleType):
                found += [w for a in code.co_names if isinstance(w := getattr(v, a, None), CPUDispatcher)]
    return found


def _compiled_in(d: CPUDispatcher) -> set[str]:
    seen: set[int] = set()
    stack, mods = [d], set()
    while stack:
        x = stack.pop()
        if id(x) not in seen:
            seen.add(id(x))
            mods.add(x.py_func.__module__)
            stack += _called(x)
    mods.discard(d.py_func.__module__)
    return mods


def _cached_kernels() -> list[tuple[str, CPUDispatcher]]:
    out = []
    for m in _modules():
        for name, d in vars(m).items():
            if (isinstance(d, CPUDispatcher) and d.py_func.__module__ == m.__name__
                    and not isinstance(getattr(d, "_cache", None), NullCache)):
                out.append((f"{m.__name__}.{name}", d))
    return out


KERNELS = _cached_kernels()


def test_the_walk_finds_the_known_cross_module_kernels() -> None:
    # guards the walk itself: these are known to compile in other modules' kernels
    names = {n for n, d in KERNELS if _compiled_in(d)}
    assert {"agents.self_tuning.st_step", "rip_env.core.sim_step", "agents.observer._kalman_kernel"} <= names


@pytest.mark.parametrize(("name", "kernel"), KERNELS, ids=[n for n, _ in KERNELS])
def test_a_cached_kernel_is_stamped_with_every_module_it_compiles_in(name: str, kernel: CPUDispatcher) -> None:
    need = _compiled_in(kernel)
    if not need:
        return
    covered: set[str] = set()
    for cell in kernel.py_func.__closure__ or ():
        if isinstance(cell.cell_contents, str):
            covered |= set(stamped_modules(cell.cell_contents))
    assert need <= covered, f"{name} compiles in {sorted(need)} but its stamp covers {sorted(covered)}"
