"""Cache keys for compiled kernels that compile in kernels from other modules.

numba's on-disk cache (``njit(cache=True)``) checks only the source file a kernel is defined
in, yet a cached kernel carries the machine code of every kernel it calls. After an edit of
``rip_env/dynamics.py``, a cached ``rip_env.core.sim_step`` would go on running the old
physics. numba also keys its cache entries by the values a kernel's closure holds, so the
kernels that are called from Python and compile in other modules' kernels are built by a
function that takes ``source_stamp(those modules)`` and names it in the kernel's body::

    def _entry_points(stamp: str):
        @numba.njit(cache=True)
        def kernel(x):
            stamp  # part of numba's cache key: see rip_env.jitcache
            return other_module_kernel(x)
        return kernel

    kernel = _entry_points(source_stamp(other_module))

An edit of any listed module then changes the stamp, and numba compiles afresh.

First use: when a disk-cached kernel of ``rip_env`` or ``agents`` is compiled rather than loaded from
numba's cache (a new install, an edited source, an empty ``NUMBA_CACHE_DIR``), the
``"rip_env"`` logger says so once per process, at WARNING level, so that the pause of tens of
seconds that follows is explained (Python prints it to stderr unless logging is configured;
``logging.getLogger("rip_env").setLevel(logging.ERROR)`` silences it). A warm cache loads
without the notice. It comes from numba's ``"numba:compile"`` event, which numba fires only
when a kernel is actually compiled.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path
from types import ModuleType
from typing import Any

COMPILE_NOTICE = (
    "rip_env: compiling numba kernels for the first time (cold cache); this takes tens of seconds "
    "once, later runs load them from numba's cache"
)
_PACKAGES = ("rip_env", "agents", "benchmarks")
_noticed = False


_stamped: dict[str, tuple[str, ...]] = {}


def source_stamp(*modules: ModuleType) -> str:
    """SHA-256 (hex) of the source files of ``modules``, in order."""
    h = hashlib.sha256()
    for module in modules:
        path = getattr(module, "__file__", None)
        if path is None:
            raise ValueError(f"source_stamp: expected a module with a source file, found {module!r}")
        h.update(Path(path).read_bytes())
    stamp = h.hexdigest()
    _stamped[stamp] = tuple(m.__name__ for m in modules)
    return stamp


def stamped_modules(stamp: str) -> tuple[str, ...]:
    """The names of the modules a ``source_stamp`` made in this process covers (``()`` for
    a string it did not make): what tests check a kernel's stamp against."""
    return _stamped.get(stamp, ())


def in_memory(kernel: Any) -> bool:
    """Whether this process holds a compiled version of ``kernel`` (compiled here or loaded
    from numba's cache; always True without JIT). Code that builds objects inside a running
    control loop calls a kernel once on scratch data only when this is False, so that the warm
    call costs nothing after the first (tests/test_no_midrun_compile.py)."""
    return bool(getattr(kernel, "signatures", True))


def _is_ours(dispatcher: Any) -> bool:
    """A disk-cached kernel of our packages (a kernel without ``cache=True`` compiles in every
    process, a small one in well under a second: no notice for those)."""
    from numba.core.caching import NullCache

    module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
    cache = getattr(dispatcher, "_cache", None)
    return module.split(".")[0] in _PACKAGES and cache is not None and not isinstance(cache, NullCache)


def install_compile_notice() -> None:
    """Log ``COMPILE_NOTICE`` once per process when numba starts compiling one of our kernels
    (idempotent; see the module docstring)."""
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - numba is a dependency
        return

    class _Notice(event.Listener):
        def on_start(self, ev: Any) -> None:
            global _noticed
            if not _noticed and _is_ours((ev.data or {}).get("dispatcher")):
                _noticed = True
                logging.getLogger("rip_env").warning(COMPILE_NOTICE)

        def on_end(self, ev: Any) -> None:
            pass

    global _listener
    if _listener is None:
        _listener = _Notice()
        event.register("numba:compile", _listener)


_listener: Any = None
install_compile_notice()
