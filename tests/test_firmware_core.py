"""The C firmware core's loading, options and configuration checks (its behaviour is held to the
Python device's by tests/test_firmware_differential.py and the suites run per core)."""

from __future__ import annotations

import ctypes as C
import subprocess
import sys
from pathlib import Path

import pytest

from rip_env.hardware import ccore
from rip_env.hardware.emulator import DeviceConfig

_WHY = ccore.available()
needs_core = pytest.mark.skipif(_WHY is not None, reason=f"C core unavailable: {_WHY}")


def test_emulator_refuses_an_unknown_core() -> None:
    r = subprocess.run([sys.executable, "-m", "rip_env.hardware.emulator", "--core", "rust", "--seconds", "0"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "--core: expected one of python, c, found 'rust'" in r.stderr


def test_a_core_that_cannot_be_built_names_the_make_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "Makefile").write_text("host:\n\tfalse\n")
    monkeypatch.setattr(ccore, "FIRMWARE_DIR", tmp_path)
    monkeypatch.setattr(ccore, "LIBRARY", tmp_path / "build" / "host" / "librip_core.so")
    monkeypatch.setattr(ccore, "_lib", None)
    with pytest.raises(ccore.CoreUnavailableError, match=r"`make -C firmware host` failed"):
        ccore.load()
    assert ccore.available() is not None


@needs_core
@pytest.mark.parametrize("field, value", [
    ("sample_rate", 0.0), ("sample_rate", 20_001.0), ("sample_rate", float("nan")),
    ("watchdog_timeout", 0.0), ("watchdog_timeout", 10.5), ("current_limit", -1.0),
    ("arm_travel", 0.0), ("stroke", float("nan")), ("arm_counts_per_rev", 0),
])
def test_core_refuses_a_configuration_out_of_range(field: str, value: float) -> None:
    lib = ccore.load()
    dev = ccore.CDevice(DeviceConfig(seed=0))
    cfg = ccore._Config.from_buffer_copy(dev._cfg)
    assert lib.rip_core_init(C.byref(ccore._Core()), C.byref(cfg), 0.0) == 0
    setattr(cfg, field, value)
    assert lib.rip_core_init(C.byref(ccore._Core()), C.byref(cfg), 0.0) == -1


@needs_core
def test_c_device_matches_the_python_hello_and_busy() -> None:
    from rip_env.hardware.emulator import Device

    cfg = DeviceConfig(seed=4, test_commands=True)
    py, c = Device(cfg), ccore.CDevice(cfg)
    assert c.hello() == py.hello()
    assert c.busy() == py.busy()
    assert c.outbox == py.outbox
