"""Wire protocol v1: the frame layouts between host and device (``docs/protocol.md``).

Every frame is a payload whose first byte is its type, packed little-endian with fixed
``struct`` layouts; ``rip_env.hardware.framing`` adds the CRC-32 and the COBS framing. This
module only packs and parses payloads; it knows nothing of ports or time.

Frames
------
====================  =========  ===============================================================
frame                 direction  content
====================  =========  ===============================================================
``HelloRequest``      host→dev   magic, the host's protocol version
``Hello``             dev→host   magic, version, capabilities, boot id, device id, encoder
                                 counts per revolution, current limit, arm travel, stroke,
                                 sample rate, watchdog timeout (sent on request and at boot)
``Telemetry``         dev→host   once per sample: sequence, device time, encoder counts, measured
                                 current, extension, applied current, acknowledged command,
                                 status flags, fault code, response time, device counters
``Command``           host→dev   sequence, telemetry it answers, current and extension
                                 setpoints, mode (disable / enable / e-stop / clear)
``Busy``              dev→host   magic, version, device id: refusal of a second host (then the
                                 device closes that connection)
``EmulatorCommand``   host→dev   test only (emulator with ``--test-commands``): place the
                                 pendulum, reboot, press the e-stop button
====================  =========  ===============================================================

Every float field must be finite: ``parse`` refuses a frame with a NaN or an infinity in any
of its float fields (``NonFiniteFieldError``, a ``MalformedFrameError``), so neither side ever
takes such a value for a setpoint, a measurement or a limit.

Sequence numbers are u32 and wrap (after 49.7 days at 1 kHz); compare them with ``seq_diff``.
"""

from __future__ import annotations

import enum
import math
import struct
from typing import NamedTuple, Union

PROTOCOL_VERSION: tuple[int, int] = (1, 1)
"""(major, minor); 1.1 added the BUSY frame. Hosts and devices must agree on the major;
minors only add fields at the end of a frame or new frame types, so a host accepts any minor."""

MAGIC = b"RIPX"
"""Identifies this protocol in both handshake frames."""


class FrameType(enum.IntEnum):
    """First byte of every payload."""

    HELLO = 0x01
    TELEMETRY = 0x02
    BUSY = 0x03
    HELLO_REQUEST = 0x81
    COMMAND = 0x82
    EMULATOR = 0x90


class Mode(enum.IntEnum):
    """``Command.mode``."""

    DISABLE = 0
    """Motor current to zero (the amplifier off); the extension drive still follows."""
    ENABLE = 1
    """Follow the current setpoint. Refused while a fault is latched."""
    ESTOP = 2
    """Latch the e-stop: motor off until CLEAR."""
    CLEAR = 3
    """Clear latched faults (watchdog, e-stop, arm limit); the motor stays disabled."""


class Flag(enum.IntFlag):
    """``Telemetry.flags`` status bits."""

    ENABLED = 1 << 0
    """The motor follows the current setpoint."""
    WATCHDOG = 1 << 1
    """Latched: no valid command for longer than the watchdog timeout while enabled."""
    ESTOP = 1 << 2
    """Latched: e-stop pressed or commanded."""
    ARM_LIMIT = 1 << 3
    """Latched: |θ1| went beyond the arm travel."""
    CURRENT_CLAMPED = 1 << 4
    """This sample's current setpoint was clamped to ±current limit."""
    EXTENSION_CLAMPED = 1 << 5
    """This sample's extension setpoint was clamped to [0, stroke]."""
    COMMAND_LATE = 1 << 6
    """No command answering the previous telemetry frame arrived before this sample (the host
    missed its deadline; the previous setpoint was held)."""
    RX_ERROR = 1 << 7
    """A corrupt or malformed frame reached the device since the previous sample."""
    HELD = 1 << 8
    """Test only: the emulator holds the pendulum where ``EmulatorOp.PLACE`` put it."""
    DEADLINE_MISS = 1 << 9
    """The device started this sample late (emulator: more than half a period)."""
    REFUSED = 1 << 10
    """The last command was refused (ENABLE while a fault is latched)."""


FAULT_FLAGS = Flag.WATCHDOG | Flag.ESTOP | Flag.ARM_LIMIT
"""The latched safety faults."""


class Fault(enum.IntEnum):
    """``Telemetry.fault``: the first latched fault (0 when none)."""

    NONE = 0
    WATCHDOG = 1
    ESTOP = 2
    ARM_LIMIT = 3


class EmulatorOp(enum.IntEnum):
    """``EmulatorCommand.op`` (honoured only by an emulator started with ``--test-commands``)."""

    PLACE = 1
    """Put the pendulum at ``state`` and ``extension`` and hold it there (like a hand) until
    the motor is enabled; it is released at the sample where ENABLE takes effect."""
    REBOOT = 2
    """Simulate a firmware reset: new boot id, sequence from 0, motor off, unsolicited HELLO."""
    ESTOP_BUTTON = 3
    """Press (and release) the e-stop button."""


class Capability(enum.IntFlag):
    """``Hello.capabilities``."""

    TEST_COMMANDS = 1 << 0
    """The device honours ``EmulatorCommand`` (emulator only)."""


class HelloRequest(NamedTuple):
    """Host → device: start of the handshake."""

    magic: bytes
    version_major: int
    version_minor: int


class Hello(NamedTuple):
    """Device → host: identity and limits (answer to ``HelloRequest``, also sent at boot)."""

    magic: bytes
    version_major: int
    version_minor: int
    capabilities: int
    """``Capability`` bits."""
    boot_id: int
    """Random per boot (u32); its low 16 bits are repeated in every telemetry frame."""
    device_id: bytes
    """16 bytes, NUL padded (e.g. b"rip-emulator")."""
    arm_counts_per_rev: int
    pendulum_counts_per_rev: int
    current_limit: float
    """Device current clamp i_max [A]."""
    arm_travel: float
    """|θ1| beyond this latches ARM_LIMIT [rad]."""
    stroke: float
    """Extension travel [m]."""
    sample_rate: float
    """Telemetry frames per second [Hz]."""
    watchdog_timeout: float
    """Motor off after this long without a valid command [s]."""


class Telemetry(NamedTuple):
    """Device → host, once per sample."""

    seq: int
    """Sample number since boot (u32)."""
    boot: int
    """Low 16 bits of the boot id."""
    time_us: int
    """Device time of the sample [µs] since boot (u64)."""
    arm_counts: int
    """θ1 encoder counts (i32, not wrapped)."""
    pendulum_counts: int
    """θ2 encoder counts (i32), 0 upright."""
    current: float
    """Measured motor current [A]."""
    extension: float
    """Measured extension d [m]."""
    setpoint: float
    """Current setpoint the amplifier was given for the period that ends here, after the
    device's safety rules (0 when disabled) [A]."""
    ack: int
    """Sequence number of the command in force over that period (u32; 0 before any)."""
    flags: int
    """``Flag`` bits."""
    fault: int
    """``Fault`` code."""
    response_us: int
    """Device-measured time from sending the previous telemetry frame to receiving the command
    that answers it [µs] (u16, 65535 when none arrived or longer)."""
    rx_errors: int
    """Corrupt or malformed frames received since boot (u16, wraps)."""
    late_commands: int
    """Samples with ``COMMAND_LATE`` since boot (u16, wraps)."""
    deadline_misses: int
    """Samples the device started late since boot (u16, wraps)."""


class Command(NamedTuple):
    """Host → device: the setpoints for the next period."""

    seq: int
    """Command sequence number (u32, from 1)."""
    answers: int
    """``Telemetry.seq`` this command answers (u32)."""
    current: float
    """Current setpoint [A]."""
    extension: float
    """Extension setpoint [m]."""
    mode: int
    """``Mode``."""


class Busy(NamedTuple):
    """Device → host: this device already serves another host (sent to a second TCP client,
    which the device then disconnects)."""

    magic: bytes
    version_major: int
    version_minor: int
    device_id: bytes
    """16 bytes, NUL padded."""


class EmulatorCommand(NamedTuple):
    """Host → device, test only."""

    op: int
    """``EmulatorOp``."""
    state: tuple[float, float, float, float]
    """[θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s] for PLACE."""
    extension: float
    """d [m] for PLACE."""


Frame = Union[HelloRequest, Hello, Telemetry, Busy, Command, EmulatorCommand]

_HELLO_REQUEST = struct.Struct("<B4sBB")
_HELLO = struct.Struct("<B4sBBHI16sIIddddd")
_TELEMETRY = struct.Struct("<BIHQiifffIHBHHHH")
_COMMAND = struct.Struct("<BIIffB")
_EMULATOR = struct.Struct("<BBddddd")
_BUSY = struct.Struct("<B4sBB16s")

FRAME_SIZES: dict[int, int] = {
    FrameType.HELLO_REQUEST: _HELLO_REQUEST.size,
    FrameType.HELLO: _HELLO.size,
    FrameType.TELEMETRY: _TELEMETRY.size,
    FrameType.COMMAND: _COMMAND.size,
    FrameType.EMULATOR: _EMULATOR.size,
    FrameType.BUSY: _BUSY.size,
}
"""Payload size [bytes] of each frame type (type byte included)."""

FLOAT_FIELDS: dict[int, tuple[str, ...]] = {
    FrameType.HELLO: ("current_limit", "arm_travel", "stroke", "sample_rate", "watchdog_timeout"),
    FrameType.TELEMETRY: ("current", "extension", "setpoint"),
    FrameType.COMMAND: ("current", "extension"),
    FrameType.EMULATOR: ("state[0]", "state[1]", "state[2]", "state[3]", "extension"),
}
"""The float fields of each frame type, in wire order (HELLO_REQUEST and BUSY have none)."""

MAX_PAYLOAD = max(FRAME_SIZES.values())

SEQ_MODULUS = 1 << 32
"""Sequence numbers (telemetry seq and ack, command seq and answers) are taken modulo this."""


def seq_diff(a: int, b: int) -> int:
    """``a − b`` for u32 sequence numbers that wrap: in [−2³¹, 2³¹), so that 0 follows
    2³² − 1 (serial number arithmetic, RFC 1982)."""
    return ((a - b + (1 << 31)) & 0xFFFFFFFF) - (1 << 31)


class MalformedFrameError(ValueError):
    """A payload whose CRC was good has an unknown type or the wrong length (or bad content)."""


class NonFiniteFieldError(MalformedFrameError):
    """A payload whose CRC was good carries NaN or an infinity in a float field."""

    def __init__(self, frame_type: int, fields: tuple[str, ...], values: tuple[float, ...]) -> None:
        shown = ", ".join(f"{n}={v!r}" for n, v in zip(fields, values))
        super().__init__(
            f"frame type 0x{frame_type:02x}: expected finite float fields, found {shown}"
        )
        self.frame_type = frame_type
        """``FrameType`` of the refused frame."""
        self.fields = fields
        """Names of the non-finite fields (``FLOAT_FIELDS``)."""


def pack_hello_request(version: tuple[int, int] = PROTOCOL_VERSION) -> bytes:
    """Payload of a ``HelloRequest`` for the host's protocol ``version`` (major, minor)."""
    return _HELLO_REQUEST.pack(FrameType.HELLO_REQUEST, MAGIC, version[0], version[1])


def pack_hello(h: Hello) -> bytes:
    """Payload of a ``Hello``."""
    return _HELLO.pack(FrameType.HELLO, *h)


def pack_telemetry(t: Telemetry) -> bytes:
    """Payload of a ``Telemetry`` frame (u16 counters are taken modulo 65536)."""
    return _TELEMETRY.pack(
        FrameType.TELEMETRY, t.seq & 0xFFFFFFFF, t.boot & 0xFFFF, t.time_us, t.arm_counts,
        t.pendulum_counts, t.current, t.extension, t.setpoint, t.ack & 0xFFFFFFFF, t.flags,
        t.fault, min(t.response_us, 0xFFFF), t.rx_errors & 0xFFFF, t.late_commands & 0xFFFF,
        t.deadline_misses & 0xFFFF,
    )


def pack_command(c: Command) -> bytes:
    """Payload of a ``Command``."""
    return _COMMAND.pack(FrameType.COMMAND, c.seq & 0xFFFFFFFF, c.answers & 0xFFFFFFFF,
                         c.current, c.extension, c.mode)


def pack_emulator(t: EmulatorCommand) -> bytes:
    """Payload of a ``EmulatorCommand``."""
    return _EMULATOR.pack(FrameType.EMULATOR, t.op, *t.state, t.extension)


def pack_busy(b: Busy) -> bytes:
    """Payload of a ``Busy`` frame."""
    return _BUSY.pack(FrameType.BUSY, *b)


def _finite(kind: int, values: tuple[float, ...]) -> None:
    if all(map(math.isfinite, values)):
        return
    names = FLOAT_FIELDS[kind]
    bad = tuple(i for i, v in enumerate(values) if not math.isfinite(v))
    raise NonFiniteFieldError(kind, tuple(names[i] for i in bad), tuple(values[i] for i in bad))


def parse(payload: bytes) -> Frame:
    """The frame a CRC-checked payload holds.

    Raises
    ------
    NonFiniteFieldError
        A float field is NaN or infinite (checked before anything else of the content).
    MalformedFrameError
        Unknown frame type, wrong length for the type, bad magic or an unknown mode/op.
    """
    if not payload:
        raise MalformedFrameError("expected a payload of at least 1 byte, found 0 bytes")
    kind = payload[0]
    size = FRAME_SIZES.get(kind)
    if size is None:
        raise MalformedFrameError(f"expected a known frame type, found 0x{kind:02x}")
    if len(payload) != size:
        raise MalformedFrameError(
            f"frame type 0x{kind:02x}: expected {size} bytes, found {len(payload)}"
        )
    if kind == FrameType.TELEMETRY:
        t = Telemetry._make(_TELEMETRY.unpack(payload)[1:])
        _finite(kind, (t.current, t.extension, t.setpoint))
        return t
    if kind == FrameType.COMMAND:
        c = Command._make(_COMMAND.unpack(payload)[1:])
        _finite(kind, (c.current, c.extension))
        if c.mode not in _MODES:
            raise MalformedFrameError(f"command mode: expected one of {sorted(_MODES)}, found {c.mode}")
        return c
    if kind == FrameType.HELLO:
        h = Hello._make(_HELLO.unpack(payload)[1:])
        _finite(kind, h[-5:])
        if h.magic != MAGIC:
            raise MalformedFrameError(f"hello magic: expected {MAGIC!r}, found {h.magic!r}")
        return h
    if kind == FrameType.HELLO_REQUEST:
        r = HelloRequest._make(_HELLO_REQUEST.unpack(payload)[1:])
        if r.magic != MAGIC:
            raise MalformedFrameError(f"hello request magic: expected {MAGIC!r}, found {r.magic!r}")
        return r
    if kind == FrameType.BUSY:
        b = Busy._make(_BUSY.unpack(payload)[1:])
        if b.magic != MAGIC:
            raise MalformedFrameError(f"busy magic: expected {MAGIC!r}, found {b.magic!r}")
        return b
    _, op, a, b2, c2, d, ext = _EMULATOR.unpack(payload)
    _finite(kind, (a, b2, c2, d, ext))
    if op not in _OPS:
        raise MalformedFrameError(f"test op: expected one of {sorted(_OPS)}, found {op}")
    return EmulatorCommand(op, (a, b2, c2, d), ext)


_MODES = frozenset(int(m) for m in Mode)
_OPS = frozenset(int(o) for o in EmulatorOp)
