"""The C firmware core (``firmware/``) from Python: ``CDevice`` and ``CStreamDecoder``.

``CDevice`` has the interface of ``rip_env.hardware.emulator.Device`` (``handle``, ``tick``,
``sent``, ``outbox``, ``disconnect``, ``press_estop``, counters), but every protocol decision is
taken by ``firmware/src/rip_core.c`` through ctypes; Python only stands in for the hardware
behind the HAL: the plant (``rip_env.backends.sim.SimBackend``, the same physics and sensor
model as the Python device) turns the actuation of each sample into encoder counts, measured
current and extension. ``CStreamDecoder`` is ``framing.StreamDecoder`` in C
(``firmware/src/rip_framing.c``). The emulator uses both with ``--core c``.

The shared library is ``firmware/build/host/librip_core.so``; ``load()`` builds it on demand
(``make -C firmware host``) and raises ``CoreUnavailableError`` with the reason if it cannot.
"""

from __future__ import annotations

import ctypes as C
import math
import os
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np

from rip_env.errors import InvalidOptionError
from rip_env.hardware import protocol as P
from rip_env.hardware.framing import DecoderCounters
from rip_env.params import PlantParams, SensorParams

FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware"
"""The C sources (a checkout's ``firmware/``)."""
LIBRARY = FIRMWARE_DIR / "build" / "host" / "librip_core.so"
"""The host build of the core [path]."""
_MAX_PAYLOAD = 77
_TELEMETRY_SIZE = 50


class CoreUnavailableError(RuntimeError):
    """The C core's shared library is missing and could not be built."""


class _Config(C.Structure):
    _fields_ = [
        ("sample_rate", C.c_double), ("watchdog_timeout", C.c_double),
        ("current_limit", C.c_double), ("arm_travel", C.c_double), ("stroke", C.c_double),
        ("arm_counts_per_rev", C.c_uint32), ("pendulum_counts_per_rev", C.c_uint32),
        ("capabilities", C.c_uint16), ("version_major", C.c_uint8), ("version_minor", C.c_uint8),
        ("device_id", C.c_uint8 * 16),
        ("boot_id", C.c_void_p), ("boot_id_ctx", C.c_void_p),
    ]


class _Sensors(C.Structure):
    _fields_ = [("arm_counts", C.c_int32), ("pendulum_counts", C.c_int32),
                ("current", C.c_double), ("extension", C.c_double)]


class _Actuation(C.Structure):
    _fields_ = [("current", C.c_double), ("extension", C.c_double), ("place", C.c_int),
                ("place_state", C.c_double * 4), ("place_extension", C.c_double)]


class _Command(C.Structure):
    _fields_ = [("seq", C.c_uint32), ("answers", C.c_uint32), ("current", C.c_float),
                ("extension", C.c_float), ("mode", C.c_uint8)]


class _Core(C.Structure):
    """Mirror of ``rip_core_t`` (its size is checked against ``rip_core_sizeof``)."""

    _fields_ = [
        ("cfg", _Config), ("q1", C.c_double), ("period_us", C.c_uint64),
        ("watchdog_samples", C.c_uint64), ("seq", C.c_uint64), ("boot_id", C.c_uint32),
        ("latched", C.c_uint16), ("fault", C.c_uint8), ("enabled", C.c_int),
        ("has_command", C.c_int), ("command", _Command), ("command_sample", C.c_uint64),
        ("held", C.c_int), ("held_state", C.c_double * 4), ("held_extension", C.c_double),
        ("answered", C.c_int), ("refused", C.c_int), ("rx_error", C.c_int), ("sent_valid", C.c_int),
        ("sent_at_us", C.c_uint64), ("response_us", C.c_uint16), ("last_extension", C.c_double),
        ("rx_errors", C.c_uint32), ("non_finite", C.c_uint32), ("late_commands", C.c_uint32),
        ("deadline_misses", C.c_uint32), ("pending_flags", C.c_uint16),
        ("pending_setpoint", C.c_double), ("pending_place", C.c_int),
        ("outbox", C.c_uint32 * 16), ("out_head", C.c_uint32), ("out_count", C.c_uint32),
    ]


class _DecoderCounters(C.Structure):
    _fields_ = [("frames", C.c_uint32), ("cobs_errors", C.c_uint32), ("crc_errors", C.c_uint32),
                ("oversize", C.c_uint32)]


class _Decoder(C.Structure):
    _fields_ = [("buf", C.c_uint8 * 83), ("len", C.c_size_t), ("discarding", C.c_int),
                ("counters", _DecoderCounters)]


_BOOT_ID_FN = C.CFUNCTYPE(C.c_uint32, C.c_void_p)
_PAYLOAD_FN = C.CFUNCTYPE(None, C.c_void_p, C.POINTER(C.c_uint8), C.c_size_t)
_lib: C.CDLL | None = None
_lock = threading.Lock()


def _stale() -> bool:
    if not LIBRARY.exists():
        return True
    built = LIBRARY.stat().st_mtime
    sources = [FIRMWARE_DIR / f for f in ("src/rip_core.c", "src/rip_framing.c", "src/host/rip_bench.c",
                                          "include/rip_core.h", "Makefile")]
    return any(s.stat().st_mtime > built for s in sources)


def load() -> C.CDLL:
    """The core's shared library, built first (``make -C firmware host``) if missing or stale.

    Raises ``CoreUnavailableError`` naming the command and its output if the build fails.
    """
    global _lib
    with _lock:
        if _lib is not None:
            return _lib
        if _stale():
            if shutil.which("make") is None or not (FIRMWARE_DIR / "Makefile").exists():
                raise CoreUnavailableError(
                    f"C core: expected {LIBRARY} or the means to build it, found no "
                    f"{'make' if shutil.which('make') is None else FIRMWARE_DIR / 'Makefile'}; "
                    "run `make -C firmware host`"
                )
            r = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), "host"], capture_output=True,
                               text=True, env={**os.environ, "MAKEFLAGS": ""})
            if r.returncode != 0 or not LIBRARY.exists():
                raise CoreUnavailableError(
                    f"C core: `make -C firmware host` failed (exit {r.returncode}):\n{r.stdout}{r.stderr}"
                )
        lib = C.CDLL(str(LIBRARY))
        vp, sz, u8p = C.c_void_p, C.c_size_t, C.POINTER(C.c_uint8)
        for name, args, res in [
            ("rip_core_init", [vp, C.POINTER(_Config), C.c_double], C.c_int),
            ("rip_core_handle", [vp, C.c_char_p, sz, C.c_uint64], None),
            ("rip_core_bad_frames", [vp, C.c_uint32], None),
            ("rip_core_disconnect", [vp], None),
            ("rip_core_press_estop", [vp], None),
            ("rip_core_pop_out", [vp, u8p], sz),
            ("rip_core_begin", [vp, C.c_int, C.POINTER(_Actuation)], None),
            ("rip_core_end", [vp, C.POINTER(_Sensors), u8p], sz),
            ("rip_core_sent", [vp, C.c_uint64], None),
            ("rip_core_busy", [vp, u8p], sz),
            ("rip_core_hello", [vp, u8p], sz),
            ("rip_core_sizeof", [], sz),
            ("rip_decoder_sizeof", [], sz),
            ("rip_decoder_init", [vp], None),
            ("rip_decoder_reset", [vp], None),
            ("rip_decoder_feed", [vp, C.c_char_p, sz, _PAYLOAD_FN, vp], None),
            ("rip_frame_encode", [C.c_char_p, sz, u8p], sz),
            ("rip_crc32", [C.c_char_p, sz], C.c_uint32),
            ("rip_bench_samples", [C.POINTER(_Config), C.POINTER(C.c_uint64), sz], C.c_int),
        ]:
            f = getattr(lib, name)
            f.argtypes, f.restype = args, res
        if lib.rip_core_sizeof() != C.sizeof(_Core) or lib.rip_decoder_sizeof() != C.sizeof(_Decoder):
            raise CoreUnavailableError(
                f"C core: expected rip_core_t of {C.sizeof(_Core)} bytes and rip_decoder_t of "
                f"{C.sizeof(_Decoder)} (ccore.py), found {lib.rip_core_sizeof()} and "
                f"{lib.rip_decoder_sizeof()}: rebuild with `make -C firmware clean host`"
            )
        _lib = lib
        return lib


def available() -> str | None:
    """None if the C core loads, else why not (for a test skip reason)."""
    try:
        load()
    except CoreUnavailableError as e:
        return str(e)
    return None


def encode_frame(payload: bytes) -> bytes:
    """``framing.encode_frame`` computed by the C core."""
    out = (C.c_uint8 * 84)()
    n = load().rip_frame_encode(payload, len(payload), out)
    return bytes(out[:n])


class _LiveCounters:
    """``DecoderCounters`` read live from the C decoder's struct (equal to a ``DecoderCounters``
    with the same four counts)."""

    def __init__(self, raw: _DecoderCounters) -> None:
        self._raw = raw

    frames = property(lambda self: int(self._raw.frames))
    cobs_errors = property(lambda self: int(self._raw.cobs_errors))
    crc_errors = property(lambda self: int(self._raw.crc_errors))
    oversize = property(lambda self: int(self._raw.oversize))

    def snapshot(self) -> DecoderCounters:
        """The counts now, as a ``DecoderCounters``."""
        return DecoderCounters(self.frames, self.cobs_errors, self.crc_errors, self.oversize)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, _LiveCounters):
            other = other.snapshot()
        return self.snapshot() == other

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"live {self.snapshot()!r}"


class CStreamDecoder:
    """``framing.StreamDecoder`` in C: ``feed`` returns the CRC-checked payloads; ``counters``."""

    def __init__(self) -> None:
        self._lib = load()
        self._d = _Decoder()
        self._lib.rip_decoder_init(C.byref(self._d))
        self._got: list[bytes] = []
        got = self._got
        self._cb = _PAYLOAD_FN(lambda _ctx, p, n: got.append(C.string_at(p, n)))

    @property
    def counters(self) -> _LiveCounters:
        """What was accepted and dropped since the decoder was made: a live view, like
        ``StreamDecoder.counters`` (read before and after ``feed`` to see what it dropped)."""
        return _LiveCounters(self._d.counters)

    @property
    def pending(self) -> int:
        """Bytes held of a frame not yet delimited."""
        return int(self._d.len)

    def reset(self) -> None:
        """Forget any partial frame."""
        self._lib.rip_decoder_reset(C.byref(self._d))

    def feed(self, data: bytes) -> list[bytes]:
        """Add ``data``; return the payloads of the frames it completed, in order."""
        self._lib.rip_decoder_feed(C.byref(self._d), bytes(data), len(data), self._cb, None)
        out = list(self._got)
        self._got.clear()
        return out


class CDevice:
    """``emulator.Device`` with the C core as its logic and the Python plant behind the HAL.

    Same constructor and interface as ``Device``; ``handle(payload, now)`` takes the host clock
    ``now`` [s], passed to the core in whole microseconds.
    """

    def __init__(self, config: object = None, params: PlantParams | None = None,
                 sensors: SensorParams | None = None) -> None:
        from rip_env.hardware.emulator import DeviceConfig, device_plant

        self._lib = load()
        self.config = config or DeviceConfig()
        self.params = params or PlantParams()
        self.sensors = sensors or SensorParams()
        # The same plant, generator and warm-up as Device (the same draws, in the same order).
        self.plant, self._rng, self.last = device_plant(self.config, self.params, self.sensors)
        self._q1 = 2.0 * math.pi / self.sensors.arm_counts_per_rev
        self._q2 = 2.0 * math.pi / self.sensors.pendulum_counts_per_rev
        self.busy_refusals = 0
        """Second TCP clients answered with BUSY."""
        self._outbox: list[bytes] = []
        self._core = _Core()
        self._p = C.byref(self._core)
        self._act = _Actuation()
        self._sens = _Sensors()
        self._buf = (C.c_uint8 * _MAX_PAYLOAD)()
        rng = self._rng
        self._boot_cb = _BOOT_ID_FN(lambda _ctx: int(rng.integers(1, 2**32)))
        cfg = _Config()
        cfg.sample_rate = float(self.config.sample_rate)
        cfg.watchdog_timeout = float(self.config.watchdog_timeout)
        cfg.current_limit = float(self.params.current_max)
        cfg.arm_travel = float(self.params.arm_travel)
        cfg.stroke = float(self.params.stroke)
        cfg.arm_counts_per_rev = self.sensors.arm_counts_per_rev
        cfg.pendulum_counts_per_rev = self.sensors.pendulum_counts_per_rev
        cfg.capabilities = int(P.Capability.TEST_COMMANDS) if self.config.test_commands else 0
        cfg.version_major, cfg.version_minor = self.config.protocol_version
        ident = self.config.device_id.encode()[:16].ljust(16, b"\0")
        cfg.device_id[:] = list(ident)
        cfg.boot_id = C.cast(self._boot_cb, C.c_void_p)
        self._cfg = cfg
        if self._lib.rip_core_init(self._p, C.byref(cfg), float(self.last.extension)) != 0:
            raise InvalidOptionError(f"C core: refused the configuration {self.config!r} / {self.params!r}")

    # ------------------------------------------------------------------ state, read-only views
    @property
    def outbox(self) -> list[bytes]:
        """Payloads to send outside the sample cadence (HELLO); clear it once sent."""
        while True:
            n = self._lib.rip_core_pop_out(self._p, self._buf)
            if not n:
                return self._outbox
            self._outbox.append(bytes(self._buf[:n]))

    @property
    def seq(self) -> int:
        """Samples since boot (the next telemetry's seq)."""
        return int(self._core.seq)

    @seq.setter
    def seq(self, value: int) -> None:
        self._core.seq = int(value)

    @property
    def boot_id(self) -> int:
        return int(self._core.boot_id)

    @property
    def latched(self) -> int:
        """Latched fault flags (``Flag`` bits)."""
        return int(self._core.latched)

    @property
    def fault(self) -> P.Fault:
        return P.Fault(self._core.fault)

    @property
    def enabled(self) -> bool:
        return bool(self._core.enabled)

    @property
    def answered(self) -> bool:
        """A command answering the last telemetry has arrived (cleared by ``tick``)."""
        return bool(self._core.answered)

    @property
    def held(self) -> tuple[np.ndarray, float] | None:
        """The placed state while the plant is held (test only), else None."""
        if not self._core.held:
            return None
        return np.array(list(self._core.held_state)), float(self._core.held_extension)

    @property
    def command(self) -> P.Command | None:
        """The command in force."""
        if not self._core.has_command:
            return None
        k = self._core.command
        return P.Command(k.seq, k.answers, float(k.current), float(k.extension), k.mode)

    @property
    def command_sample(self) -> int:
        return int(self._core.command_sample)

    @property
    def rx_errors(self) -> int:
        return int(self._core.rx_errors)

    @property
    def non_finite(self) -> int:
        """Frames refused for a NaN or infinite float field (also counted in ``rx_errors``)."""
        return int(self._core.non_finite)

    @property
    def late_commands(self) -> int:
        return int(self._core.late_commands)

    @property
    def deadline_misses(self) -> int:
        return int(self._core.deadline_misses)

    @deadline_misses.setter
    def deadline_misses(self, value: int) -> None:
        self._core.deadline_misses = int(value) & 0xFFFFFFFF

    # ------------------------------------------------------------------ the Device interface
    def hello(self) -> P.Hello:
        """This device's identity and limits (the core's HELLO of the current boot, parsed)."""
        out = (C.c_uint8 * _MAX_PAYLOAD)()
        n = self._lib.rip_core_hello(self._p, out)
        return P.parse(bytes(out[:n]))  # type: ignore[return-value]

    def busy(self) -> bytes:
        """The BUSY payload this device sends to a host it cannot serve."""
        out = (C.c_uint8 * _MAX_PAYLOAD)()
        n = self._lib.rip_core_busy(self._p, out)
        return bytes(out[:n])

    def disconnect(self) -> None:
        """The host went away: drop its command (motor off at the next sample)."""
        self._lib.rip_core_disconnect(self._p)

    def handle(self, payload: bytes, now: float) -> None:
        """Act on one CRC-checked payload received at host-clock time ``now`` [s]."""
        self._lib.rip_core_handle(self._p, bytes(payload), len(payload), max(0, round(now * 1e6)))

    def bad_bytes(self, count: int) -> None:
        """The link layer dropped ``count`` corrupt chunks."""
        if count:
            self._lib.rip_core_bad_frames(self._p, int(count))

    def press_estop(self) -> None:
        """The e-stop button."""
        self._lib.rip_core_press_estop(self._p)

    def tick(self, late: bool = False) -> bytes:
        """Run one sample period (the core decides, the plant moves) and return its telemetry."""
        a = self._act
        self._lib.rip_core_begin(self._p, 1 if late else 0, C.byref(a))
        if a.place:
            m = self.plant.reset(self._rng, np.array(list(a.place_state)), a.place_extension)
        else:
            m = self.plant.step(a.current, a.extension)
        self.last = m
        s = self._sens
        s.arm_counts = round(m.theta1 / self._q1)
        s.pendulum_counts = round(m.theta2 / self._q2)
        s.current = m.current
        s.extension = m.extension
        n = self._lib.rip_core_end(self._p, C.byref(s), self._buf)
        return bytes(self._buf[:n])

    def sent(self, now: float) -> None:
        """The telemetry of the last ``tick`` left at host-clock time ``now`` [s]."""
        self._lib.rip_core_sent(self._p, max(0, round(now * 1e6)))

