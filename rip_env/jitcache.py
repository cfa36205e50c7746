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
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import ModuleType


def source_stamp(*modules: ModuleType) -> str:
    """SHA-256 (hex) of the source files of ``modules``, in order."""
    h = hashlib.sha256()
    for module in modules:
        path = getattr(module, "__file__", None)
        if path is None:
            raise ValueError(f"source_stamp: expected a module with a source file, found {module!r}")
        h.update(Path(path).read_bytes())
    return h.hexdigest()
