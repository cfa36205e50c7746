"""Protocol v1 layouts, the CRC against an independent implementation, and the emulated
firmware's safety rules sample by sample (no clock, no processes)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from rip_env.backends.sim import SimBackend
from rip_env.errors import InvalidOptionError
from rip_env.hardware import protocol as P
from rip_env.hardware.emulator import Device, DeviceConfig
from rip_env.hardware.faults import make_device
from rip_env.hardware.framing import StreamDecoder, decode_frame, encode_frame
from rip_env.params import PlantParams, SensorParams

pytestmark = pytest.mark.usefixtures("device_core")


def _telemetry(**kw: object) -> P.Telemetry:
    base = dict(seq=7, boot=0xBEEF, time_us=7000, arm_counts=-12, pendulum_counts=2047,
                current=1.5, extension=0.25, setpoint=1.25, ack=6, flags=int(P.Flag.ENABLED),
                fault=0, response_us=150, rx_errors=1, late_commands=2, deadline_misses=3)
    base.update(kw)
    return P.Telemetry(**base)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- layouts
def test_command_layout_matches_the_documented_bytes() -> None:
    # docs/protocol.md: type u8, seq u32, answers u32, current f32, extension f32, mode u8.
    payload = P.pack_command(P.Command(0x01020304, 9, -2.5, 0.125, P.Mode.ENABLE))
    expected = bytes([0x82, 4, 3, 2, 1, 9, 0, 0, 0]) + struct.pack("<f", -2.5) + struct.pack("<f", 0.125) + b"\x01"
    assert payload == expected
    assert P.parse(payload) == P.Command(0x01020304, 9, -2.5, 0.125, 1)


def test_telemetry_layout_offsets() -> None:
    payload = P.pack_telemetry(_telemetry())
    assert len(payload) == 50 == P.FRAME_SIZES[P.FrameType.TELEMETRY]
    assert payload[0] == 0x02
    assert int.from_bytes(payload[1:5], "little") == 7
    assert int.from_bytes(payload[5:7], "little") == 0xBEEF
    assert int.from_bytes(payload[7:15], "little") == 7000
    assert int.from_bytes(payload[15:19], "little", signed=True) == -12
    assert P.parse(payload) == _telemetry()


@pytest.mark.parametrize(
    "frame",
    [
        P.HelloRequest(P.MAGIC, 1, 0),
        P.Hello(P.MAGIC, 1, 0, 1, 123456, b"x" * 16, 4096, 2048, 10.0, math.pi, 0.6, 1000.0, 0.02),
        P.EmulatorCommand(P.EmulatorOp.PLACE, (0.1, -0.2, 0.03, 0.0), 0.3),
    ],
)
def test_round_trip(frame: P.Frame) -> None:
    pack = {P.HelloRequest: lambda f: P.pack_hello_request((f.version_major, f.version_minor)),
            P.Hello: P.pack_hello, P.EmulatorCommand: P.pack_emulator}[type(frame)]
    assert P.parse(pack(frame)) == frame


def test_u16_counters_wrap_on_the_wire() -> None:
    t = P.parse(P.pack_telemetry(_telemetry(rx_errors=70000, response_us=10**6)))
    assert isinstance(t, P.Telemetry)
    assert t.rx_errors == 70000 - 65536
    assert t.response_us == 0xFFFF


@pytest.mark.parametrize(
    ("payload", "match"),
    [
        (b"", "at least 1 byte"),
        (b"\x55" + bytes(10), "known frame type"),
        (P.pack_command(P.Command(1, 0, 0.0, 0.0, 0))[:-1], "expected 18 bytes, found 17"),
        (P.pack_command(P.Command(1, 0, 0.0, 0.0, 0))[:-1] + b"\x07", "command mode"),
        (b"\x81XXXX\x01\x00", "magic"),
    ],
)
def test_malformed_payloads_are_refused(payload: bytes, match: str) -> None:
    with pytest.raises(P.MalformedFrameError, match=match):
        P.parse(payload)


# ---------------------------------------------------------------------- framing
def _crc32_bitwise(data: bytes) -> int:
    """CRC-32 (IEEE 802.3) from its definition: reflected polynomial 0xEDB88320, init and
    final XOR 0xFFFFFFFF, one bit at a time."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def test_crc_is_ieee_crc32_by_an_independent_implementation() -> None:
    # The catalogued check value of CRC-32 validates the reference itself.
    assert _crc32_bitwise(b"123456789") == 0xCBF43926
    payload = P.pack_telemetry(_telemetry())
    crc = _crc32_bitwise(payload)
    raw = payload + struct.pack("<I", crc)
    frame = encode_frame(payload)
    assert frame.endswith(b"\x00") and b"\x00" not in frame[:-1]
    from cobs import cobs

    assert cobs.decode(frame[:-1]) == raw
    assert decode_frame(frame[:-1]) == payload


def test_decoder_reassembles_split_frames_and_skips_idle_delimiters() -> None:
    frames = [P.pack_command(P.Command(k, k, 0.1 * k, 0.0, 1)) for k in range(1, 4)]
    stream = b"\x00\x00" + b"".join(encode_frame(f) for f in frames)
    d = StreamDecoder()
    got: list[bytes] = []
    for i in range(0, len(stream), 5):
        got += d.feed(stream[i:i + 5])
    assert got == frames
    assert d.counters.frames == 3 and d.counters.crc_errors == 0 and d.counters.cobs_errors == 0


def test_decoder_bounds_its_buffer_on_a_stream_without_delimiters() -> None:
    d = StreamDecoder()
    for _ in range(100):
        assert d.feed(b"\x01" * 100) == []
    assert d.pending <= 100
    assert d.counters.oversize == 1
    good = P.pack_hello_request()
    # The noise run ends at the next delimiter, after which frames decode again.
    assert d.feed(b"\x01\x00" + encode_frame(good)) == [good]


# ---------------------------------------------------------------------- device rules
def _device(**kw: object) -> Device:
    return make_device(DeviceConfig(seed=3, **kw))  # type: ignore[arg-type]


def _cmd(dev: Device, seq: int, current: float, mode: int = P.Mode.ENABLE, extension: float = 0.0) -> None:
    dev.handle(P.pack_command(P.Command(seq, dev.seq - 1, current, extension, mode)), 0.0)


def _tick(dev: Device) -> P.Telemetry:
    t = P.parse(dev.tick())
    assert isinstance(t, P.Telemetry)
    return t


def test_boot_announces_hello_with_the_plant_limits() -> None:
    dev = _device(watchdog_timeout=0.015)
    h = P.parse(dev.outbox[0])
    assert isinstance(h, P.Hello)
    p = PlantParams()
    assert (h.current_limit, h.stroke, h.arm_travel) == (p.current_max, p.stroke, p.arm_travel)
    assert (h.sample_rate, h.watchdog_timeout, h.capabilities) == (1000.0, 0.015, 0)
    assert h.boot_id & 0xFFFF == _tick(dev).boot


def test_motor_is_off_until_enabled() -> None:
    dev = _device()
    t = _tick(dev)
    assert t.setpoint == 0.0 and not t.flags & P.Flag.ENABLED
    _cmd(dev, 1, 2.0, P.Mode.DISABLE)
    assert _tick(dev).setpoint == 0.0
    _cmd(dev, 2, 2.0)
    t = _tick(dev)
    assert t.setpoint == 2.0 and t.flags & P.Flag.ENABLED and t.ack == 2


def test_watchdog_cuts_the_motor_within_its_timeout() -> None:
    dev = _device(watchdog_timeout=0.02)
    _cmd(dev, 1, 3.0)
    last_command_sample = dev.seq
    ticks = [_tick(dev) for _ in range(40)]
    tripped = [t for t in ticks if t.flags & P.Flag.WATCHDOG]
    assert tripped, "the watchdog never tripped"
    first = tripped[0]
    # The command arrived before sample last_command_sample, i.e. at most one period before
    # it: the motor must be off no later than 20 ms after it, and not before 19 ms.
    assert (first.seq - last_command_sample + 1) * 1e-3 == pytest.approx(0.02)
    assert first.setpoint == 0.0 and first.fault == P.Fault.WATCHDOG
    assert all(t.setpoint == 3.0 for t in ticks if t.seq < first.seq)
    assert all(t.setpoint == 0.0 and t.flags & P.Flag.WATCHDOG for t in ticks if t.seq >= first.seq)
    # Latched: a new ENABLE is refused until CLEAR.
    _cmd(dev, 2, 3.0)
    t = _tick(dev)
    assert t.setpoint == 0.0 and t.flags & P.Flag.REFUSED
    _cmd(dev, 3, 0.0, P.Mode.CLEAR)
    assert not _tick(dev).flags & P.FAULT_FLAGS
    _cmd(dev, 4, 1.0)
    assert _tick(dev).setpoint == 1.0


def test_current_and_extension_setpoints_are_clamped() -> None:
    dev = _device()
    _cmd(dev, 1, 25.0, extension=0.9)
    t = _tick(dev)
    assert t.setpoint == PlantParams().current_max
    assert t.flags & P.Flag.CURRENT_CLAMPED and t.flags & P.Flag.EXTENSION_CLAMPED
    _cmd(dev, 2, -25.0)
    assert _tick(dev).setpoint == -PlantParams().current_max


def test_estop_latches_until_clear() -> None:
    dev = _device()
    _cmd(dev, 1, 1.0)
    assert _tick(dev).setpoint == 1.0
    dev.press_estop()
    _cmd(dev, 2, 1.0)
    t = _tick(dev)
    assert t.setpoint == 0.0 and t.flags & P.Flag.ESTOP and t.fault == P.Fault.ESTOP
    _cmd(dev, 3, 0.0, P.Mode.ESTOP)
    _cmd(dev, 4, 0.0, P.Mode.CLEAR)
    _cmd(dev, 5, 1.0)
    assert _tick(dev).setpoint == 1.0


def test_arm_travel_limit_latches() -> None:
    dev = _device(test_commands=True)
    travel = PlantParams().arm_travel
    dev.handle(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.PLACE, (travel - 0.01, 5.0, math.pi, 0.0), 0.0)), 0.0)
    _cmd(dev, 1, 0.0)
    ticks = [_tick(dev) for _ in range(20)]
    hit = [t for t in ticks if t.flags & P.Flag.ARM_LIMIT]
    assert hit and hit[0].fault == P.Fault.ARM_LIMIT
    assert all(t.setpoint == 0.0 for t in ticks[ticks.index(hit[0]) + 1:])


def test_late_command_is_flagged() -> None:
    dev = _device()
    _cmd(dev, 1, 1.0)
    _tick(dev)
    _cmd(dev, 2, 1.0)  # answers the previous sample: on time
    assert not _tick(dev).flags & P.Flag.COMMAND_LATE
    t = _tick(dev)  # nothing answered the previous sample
    assert t.flags & P.Flag.COMMAND_LATE and t.late_commands == 1 and t.setpoint == 1.0


def test_test_commands_are_refused_unless_enabled() -> None:
    dev = _device()
    dev.handle(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.REBOOT, (0.0,) * 4, 0.0)), 0.0)
    t = _tick(dev)
    assert t.rx_errors == 1 and t.flags & P.Flag.RX_ERROR and t.seq == 0 + 0
    assert len(dev.outbox) == 1  # only the boot HELLO


def test_reboot_restarts_sequence_and_boot_id() -> None:
    dev = _device(test_commands=True)
    dev.outbox.clear()
    for _ in range(5):
        _tick(dev)
    boot = dev.boot_id
    dev.handle(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.REBOOT, (0.0,) * 4, 0.0)), 0.0)
    assert dev.boot_id != boot and isinstance(P.parse(dev.outbox[-1]), P.Hello)
    assert _tick(dev).seq == 0


def test_place_holds_the_pendulum_until_enable() -> None:
    dev = _device(test_commands=True)
    x0 = (0.0, 0.0, 0.03, 0.0)
    dev.handle(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.PLACE, x0, 0.1)), 0.0)
    held = [_tick(dev) for _ in range(50)]
    q = 2 * math.pi / 4096
    assert all(t.flags & P.Flag.HELD and t.pendulum_counts == round(0.03 / q) for t in held)
    _cmd(dev, 1, 0.0)
    released = _tick(dev)
    assert released.flags & P.Flag.ENABLED and not released.flags & P.Flag.HELD
    assert released.pendulum_counts == round(0.03 / q)
    later = [_tick(dev) for _ in range(300)]
    # Released upright with the motor at zero: it falls away (gravity acts again).
    assert abs(later[-1].pendulum_counts) > abs(released.pendulum_counts) + 10


def test_device_plant_is_the_simulated_backend() -> None:
    """Same commands, same seed: the device's encoder counts are SimBackend's measurements."""
    sensors = SensorParams()
    dev = make_device(DeviceConfig(seed=11, test_commands=True), sensors=sensors)
    x0 = (0.1, 0.0, 0.05, 0.0)
    ref = SimBackend(PlantParams(), sensors, 1e-3, 1e-3)
    rng = np.random.default_rng(123)
    ref.reset(rng, np.array(x0), 0.0)
    dev.handle(P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.PLACE, x0, 0.0)), 0.0)
    _cmd(dev, 1, 0.0)
    _tick(dev)  # release at x0
    q = 2 * math.pi / 4096
    for k in range(200):
        u = 0.5 * math.sin(0.05 * k)
        _cmd(dev, k + 2, u)
        t = _tick(dev)
        m = ref.step(u, 0.0)
        assert t.arm_counts == round(m.theta1 / q)
        assert t.pendulum_counts == round(m.theta2 / q)
        assert t.extension == pytest.approx(m.extension, abs=1e-6)


def test_emulator_needs_encoders() -> None:
    with pytest.raises(InvalidOptionError, match="counts per revolution"):
        make_device(sensors=SensorParams.ideal())


def test_a_handshake_starts_a_new_host_session() -> None:
    dev = _device()
    _cmd(dev, 500, 1.0)
    assert _tick(dev).setpoint == 1.0
    dev.handle(P.pack_hello_request(), 0.0)
    t = _tick(dev)
    assert t.setpoint == 0.0 and not t.flags & P.Flag.ENABLED
    # A new host numbers its commands from 1 again; they must not be taken for stale ones.
    _cmd(dev, 1, 2.0)
    assert _tick(dev).setpoint == 2.0
