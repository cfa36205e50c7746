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

Both cores on a cold cache (``CompileHelper``): numba compiles one kernel at a time per process
(it holds a global compiler lock), so an object that needs several large independent kernels
can hand some of them to a second Python process, which compiles them into numba's disk cache
while this process compiles the others; this process then loads them from the cache. The
self-tuning agent hands it its two design kernels while it compiles its per-sample kernel
(``agents.self_tuning``); ``FixedLQR`` its observer design while it designs its gain. Nothing starts when the kernels are already compiled or on disk,
without JIT, on one CPU, in a frozen app, or with ``RIP_ENV_COMPILE_HELPER=0``; if the helper
fails, this process compiles them itself (the result is the same machine code either way).
It pays only for kernels that share little compiled code: the vector env's batch kernel calls
the kernels the single envs compile at the reset, so a helper for it compiled those again and
made the first vector step slower (a scratch experiment, two pairs; not kept).
"""

from __future__ import annotations

import hashlib
import logging
import os
import subprocess
import sys
from collections.abc import Sequence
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


def compile_ahead(kernel: Any, args: tuple[Any, ...]) -> None:
    """Compile (or load) ``kernel`` for the types of ``args`` now, without running it: numba's
    ``compile`` of the ``numba.typeof`` of each argument, the types a call with ``args``
    dispatches on, so that the first call compiles nothing. Nothing without JIT
    (``NUMBA_DISABLE_JIT=1``: ``kernel`` is a plain function)."""
    if hasattr(kernel, "compile"):
        import numba

        kernel.compile(tuple(numba.typeof(a) for a in args))


def compile_log() -> list[str]:
    """A list that, from this call on, receives the qualified name of every function numba
    starts to compile in this process, nested ones included (numba's ``"numba:compile"``
    event; a kernel loaded from the disk cache is not compiled): what tests check a cold
    process against."""
    from numba.core import event

    names: list[str] = []

    class _Log(event.Listener):
        def on_start(self, ev: Any) -> None:
            names.append(ev.data["dispatcher"].py_func.__qualname__)

        def on_end(self, ev: Any) -> None:
            pass

    event.register("numba:compile", _Log())
    return names


HELPER_ENV = "RIP_ENV_COMPILE_HELPER"
"""Environment variable: ``0`` turns ``CompileHelper`` off (the helper process itself runs with
it), ``1`` (or unset) on; any other value raises ``InvalidOptionError``."""
HELPER_TIMEOUT = 300.0
"""The longest ``CompileHelper.finish`` waits for its process [s] before it stops it."""


def on_disk(kernel: Any) -> bool:
    """Whether numba's disk cache holds a version of ``kernel`` compiled from its present code
    and closure (for some argument types: any of them counts). Reads the cache's index through
    numba's internal ``Cache`` API; if that fails, or the kernel is not disk-cached, True (the
    caller then assumes there is nothing to gain from compiling it elsewhere)."""
    try:
        from numba.core.caching import NullCache

        cache = kernel._cache
        if isinstance(cache, NullCache):
            return True
        tail = cache._index_key(None, kernel.targetctx.codegen())[1:]
        return any(key[1:] == tail for key in cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - an optimization only: never let it fail the caller
        return True


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class CompileHelper:
    """A second Python process that compiles ``kernels`` into numba's disk cache by running
    ``code`` (statements that call them exactly as this process will), started only if one of
    them is neither in memory nor on disk (module docstring). Call ``finish`` before this
    process calls the kernels itself; ``started`` says whether a process runs. As a context
    manager: ``finish`` on leaving the block, or, if it raises, the process is stopped::

        with CompileHelper((kernel_a,), "from pkg import warm_a\nwarm_a()"):
            kernel_b.compile(signature)  # meanwhile kernel_a compiles in the helper
        kernel_a(...)                    # loads from numba's cache
    """

    def __init__(self, kernels: Sequence[Any], code: str) -> None:
        self._proc: subprocess.Popen[bytes] | None = None
        switch = os.environ.get(HELPER_ENV, "1")
        if switch not in ("0", "1"):
            from rip_env.errors import InvalidOptionError

            raise InvalidOptionError(f"{HELPER_ENV}: expected '0' (off) or '1' (on, the default), found {switch!r}")
        if switch == "0" or _cpus() < 2:
            return
        if not sys.executable or getattr(sys, "frozen", False):  # no interpreter to start: an
            return  # embedded or frozen app's executable would start the app itself
        if any(not hasattr(k, "_cache") for k in kernels):  # NUMBA_DISABLE_JIT: plain functions
            return
        if all(in_memory(k) or on_disk(k) for k in kernels):
            return
        env = dict(os.environ)
        env[HELPER_ENV] = "0"
        # the packages this process runs, ahead of the working directory (which might hold
        # another "agents"): the helper must compile the same sources, or its cache entries miss
        root = str(Path(__file__).resolve().parents[1])
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", f"import sys; sys.path.insert(0, {root!r})\n{code}"], env=env,
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
        except OSError:
            self._proc = None

    @property
    def started(self) -> bool:
        return self._proc is not None

    def __enter__(self) -> CompileHelper:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.finish()
        else:
            self.finish(timeout=0.0)

    def finish(self, timeout: float = HELPER_TIMEOUT) -> int | None:
        """Wait for the process (at most ``timeout`` [s], then stop it); its exit status, or
        None if none was started or it had to be stopped. Idempotent."""
        proc = self._proc
        if proc is None:
            return None
        self._proc = None
        try:
            status: int | None = proc.wait(timeout=timeout) if timeout > 0 else proc.poll()
            if status is None:
                raise subprocess.TimeoutExpired(proc.args, timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            status = None
        if status != 0:
            logging.getLogger("rip_env").debug("CompileHelper: the helper process ended with %s", status)
        return status
