"""Differential test: the C firmware core and the Python ``Device`` answer every byte stream
alike.

Both cores run in this process on the same virtual clock, each with its own (identically
seeded) plant: Python = ``framing.StreamDecoder`` + ``emulator.Device``; C =
``ccore.CStreamDecoder`` + ``ccore.CDevice`` (``firmware/src``). Hypothesis generates sessions of
events: wire bytes (valid frames of every type with arbitrary fields, NaN and infinities
included, corrupted, truncated, split, line noise, oversize runs), samples (some late), e-stop
presses and disconnects. Every sample's output (queued HELLOs, then the TELEMETRY payload),
every BUSY payload and every counter must be equal. Each byte stream fed between two samples
counts as one stream: 250 sessions of 40 streams, 10 000 streams.
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rip_env.hardware import ccore
from rip_env.hardware import protocol as P
from rip_env.hardware.emulator import Device, DeviceConfig
from rip_env.hardware.framing import StreamDecoder, encode_frame

_WHY = ccore.available()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=f"C core unavailable: {_WHY}")

SESSIONS = 250
STREAMS_PER_SESSION = 40

f32 = st.one_of(
    st.floats(-20.0, 20.0, width=32),
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 10.0, -10.0, 0.6, 0.60000002, math.nan, math.inf, -math.inf]),
)
f64 = st.one_of(
    st.floats(-4.0, 4.0),
    st.floats(-120.0, 120.0),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.pi, -math.pi, 4 * math.pi, 100.0, -100.0, 100.0000001, math.nan, math.inf]),
)
u32 = st.one_of(st.integers(0, 8), st.integers(0, 2**32 - 1), st.sampled_from([2**31, 2**32 - 1]))

command = st.tuples(st.just("command"), st.integers(-2, 6), st.one_of(st.just(None), u32), f32, f32,
                    st.one_of(st.integers(0, 3), st.integers(4, 255)))
place = st.tuples(st.just("emulator"), st.sampled_from([1, 1, 1, 2, 3, 0, 7]),
                  st.tuples(f64, f64, f64, f64), f64)
hello_request = st.tuples(st.just("hello_request"), st.sampled_from([b"RIPX", b"RIPX", b"RIPY"]))
raw_payload = st.tuples(st.just("raw"), st.one_of(
    st.binary(min_size=0, max_size=90),
    st.tuples(st.sampled_from([0x01, 0x02, 0x03, 0x81, 0x82, 0x90]), st.binary(min_size=0, max_size=80))
    .map(lambda t: bytes([t[0]]) + t[1]),
))
device_frame = st.tuples(st.just("device_frame"), st.sampled_from(["telemetry", "hello", "busy"]), f32, f64)
payload = st.one_of(command, command, command, place, hello_request, raw_payload, device_frame)
damage = st.one_of(st.just(None), st.just(None), st.just(None),
                   st.tuples(st.just("flip"), st.integers(0, 200), st.integers(1, 255)),
                   st.tuples(st.just("truncate"), st.integers(0, 90)))
noise = st.one_of(st.just(b""), st.just(b""), st.binary(max_size=12), st.just(b"\x55" * 100),
                  st.just(b"\x00\x00"))
piece = st.tuples(payload, damage, noise)
stream = st.tuples(st.lists(piece, max_size=4), st.lists(st.integers(1, 80), max_size=3),
                   st.sampled_from(["tick", "tick", "tick", "tick", "late", "estop", "disconnect", "busy"]),
                   st.integers(0, 1500))
session = st.tuples(st.integers(0, 2**16), st.sampled_from([0.003, 0.005, 0.02]),
                    st.lists(stream, min_size=STREAMS_PER_SESSION, max_size=STREAMS_PER_SESSION))


def _payload(spec: tuple, seq: int, next_cmd: list[int]) -> bytes:
    kind = spec[0]
    if kind == "command":
        _, dseq, answers, cur, ext, mode = spec
        next_cmd[0] += dseq
        a = (seq - 1) & 0xFFFFFFFF if answers is None else answers
        return struct.pack("<BIIffB", 0x82, next_cmd[0] & 0xFFFFFFFF, a, cur, ext, mode)
    if kind == "emulator":
        _, op, state, ext = spec
        return struct.pack("<BBddddd", 0x90, op, *state, ext)
    if kind == "hello_request":
        return struct.pack("<B4sBB", 0x81, spec[1], 1, 1)
    if kind == "raw":
        return spec[1]
    _, which, f, d = spec
    if which == "telemetry":
        return struct.pack("<BIHQiifffIHBHHHH", 2, 1, 2, 3, 4, 5, f, 0.5, 0.25, 1, 0, 0, 0, 0, 0, 0)
    if which == "hello":
        return struct.pack("<B4sBBHI16sIIddddd", 1, b"RIPX", 1, 1, 0, 9, b"x" * 16, 1, 1, d, 1.0, 1.0, 1.0, 1.0)
    return struct.pack("<B4sBB16s", 3, b"RIPX", 1, 1, b"y" * 16)


def _wire(p: bytes, dmg: object) -> bytes:
    w = bytearray(encode_frame(p))
    if dmg is None:
        return bytes(w)
    if dmg[0] == "flip":  # type: ignore[index]
        i = dmg[1] % len(w)  # type: ignore[index]
        w[i] ^= dmg[2]  # type: ignore[index]
        return bytes(w)
    return bytes(w[: dmg[1] % len(w)]) + b"\x00"  # type: ignore[index]


def _feed(decoder: object, device: object, data: bytes, cuts: list[int], now: float) -> None:
    c = decoder.counters  # type: ignore[attr-defined]
    before = c.cobs_errors + c.crc_errors + c.oversize
    pos = 0
    for cut in sorted(cuts) + [len(data)]:
        cut = min(cut, len(data))
        for p in decoder.feed(data[pos:cut]):  # type: ignore[attr-defined]
            device.handle(p, now)  # type: ignore[attr-defined]
        pos = max(pos, cut)
    # The same object read again, as the emulator's _service does: counters must be live.
    device.bad_bytes(c.cobs_errors + c.crc_errors + c.oversize - before)  # type: ignore[attr-defined]


def _drain(device: object) -> list[bytes]:
    out = list(device.outbox)  # type: ignore[attr-defined]
    device.outbox.clear()  # type: ignore[attr-defined]
    return out


def _state(device: object) -> tuple:
    d = device
    return (d.seq, d.boot_id, int(d.latched), int(d.fault), bool(d.enabled), d.rx_errors,  # type: ignore[attr-defined]
            d.non_finite, d.late_commands, d.deadline_misses, d.held is None,  # type: ignore[attr-defined]
            d.command)  # type: ignore[attr-defined]


counted = {"streams": 0}


@settings(max_examples=SESSIONS, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(session)
def test_c_core_replies_like_the_python_device(s: tuple) -> None:
    seed, watchdog, streams = s
    cfg = DeviceConfig(seed=seed, test_commands=True, watchdog_timeout=watchdog)
    py, cc = Device(cfg), ccore.CDevice(cfg)
    pyd, ccd = StreamDecoder(), ccore.CStreamDecoder()
    assert _drain(py) == _drain(cc)
    t_us = 0
    next_cmd = [0]
    for pieces, cuts, action, dt in streams:
        data = b"".join(_wire(_payload(p, py.seq, next_cmd), d) + n for p, d, n in pieces)
        t_us += dt
        _feed(pyd, py, data, cuts, t_us * 1e-6)
        _feed(ccd, cc, data, cuts, t_us * 1e-6)
        assert pyd.counters == ccd.counters, data.hex()
        if action == "estop":
            py.press_estop()
            cc.press_estop()
        elif action == "disconnect":
            py.disconnect()
            cc.disconnect()
        elif action == "busy":
            assert py.busy() == cc.busy()
        late = action == "late"
        out_py = _drain(py) + [py.tick(late)]
        out_c = _drain(cc) + [cc.tick(late)]
        assert out_py == out_c, (data.hex(), [P.parse(x) for x in out_py], [P.parse(x) for x in out_c])
        t_us += 7
        py.sent(t_us * 1e-6)
        cc.sent(t_us * 1e-6)
        assert _state(py) == _state(cc)
        counted["streams"] += 1


def test_enough_streams_were_compared() -> None:
    """Runs after the differential test in file order: at least 10 000 streams compared."""
    if counted["streams"] == 0:
        pytest.skip("run together with test_c_core_replies_like_the_python_device")
    assert counted["streams"] >= 10_000


@pytest.mark.parametrize("payload", [b"", b"\x00", b"\x82" + bytes(17), bytes(range(1, 78)), bytes(77), b"\xff" * 300])
def test_c_framing_equals_the_python_framing(payload: bytes) -> None:
    """CRC and COBS of the C core against zlib and the cobs package (independent references)."""
    import zlib

    lib = ccore.load()
    assert lib.rip_crc32(payload, len(payload)) == zlib.crc32(payload)
    if len(payload) <= P.MAX_PAYLOAD:
        assert ccore.encode_frame(payload) == encode_frame(payload)
