"""Test-wide settings: headless rendering and plotting, single-threaded BLAS."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")


import pytest  # noqa: E402

from rip_env.hardware import ccore, faults  # noqa: E402

_C_CORE_MISSING = ccore.available()


@pytest.fixture(scope="module", params=[
    "python",
    pytest.param("c", marks=pytest.mark.skipif(
        _C_CORE_MISSING is not None, reason=f"C firmware core unavailable: {_C_CORE_MISSING}")),
])
def device_core(request: pytest.FixtureRequest) -> object:
    """The device logic behind the emulator, ScriptedDevice and ``faults.make_device``: the
    Python ``Device`` or the C firmware core (``--core c``). A module opts in with
    ``pytestmark = pytest.mark.usefixtures("device_core")``; its module-scoped emulator
    fixtures take ``device_core`` as an argument so that they restart per core."""
    faults.use_core(request.param)
    yield request.param
    faults.use_core("python")
