"""Property-based tests of the stream decoder: random and mutated byte streams.

Properties: the decoder never raises; it returns every frame intact however the stream is
chunked; on a mutated stream every payload it accepts is one that was sent (no corrupted
frame gets through), in order, and every frame the mutations did not touch still arrives.
Non-finite fields: a NaN (any payload) or infinity in any float field of any frame type is
refused by the parser, by name, and the device's state does not change when it gets one.
"""

from __future__ import annotations

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from rip_env.hardware import protocol as P
from rip_env.hardware.framing import MAX_ENCODED, StreamDecoder, encode_frame

payloads = st.binary(min_size=1, max_size=P.MAX_PAYLOAD)
# Real frames too, so that the mutated streams look like the wire.
commands = st.builds(
    lambda s, a, i, d, m: P.pack_command(P.Command(s, a, i, d, m)),
    st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1),
    st.floats(-20, 20, width=32), st.floats(0, 1, width=32), st.sampled_from(list(P.Mode)),
)
frame_payloads = st.lists(st.one_of(payloads, commands), min_size=1, max_size=12)


def _feed(stream: bytes, cuts: list[int]) -> tuple[list[bytes], StreamDecoder]:
    d = StreamDecoder()
    out: list[bytes] = []
    points = sorted({c % (len(stream) + 1) for c in cuts} | {0, len(stream)})
    for a, b in zip(points, points[1:]):
        out += d.feed(stream[a:b])
    return out, d


def _is_subsequence(sub: list[bytes], seq: list[bytes]) -> bool:
    it = iter(seq)
    return all(any(x == y for y in it) for x in sub)


@settings(max_examples=200, deadline=None)
@given(frame_payloads, st.lists(st.integers(0, 10_000), max_size=20))
def test_any_chunking_returns_every_frame(frames: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(encode_frame(f) for f in frames)
    out, d = _feed(stream, cuts)
    assert out == frames
    assert d.counters.frames == len(frames)
    assert d.counters.crc_errors == d.counters.cobs_errors == d.counters.oversize == 0


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=4000), st.lists(st.integers(0, 10_000), max_size=10))
def test_random_bytes_never_crash_and_stay_bounded(data: bytes, cuts: list[int]) -> None:
    out, d = _feed(data, cuts)
    assert d.pending <= MAX_ENCODED
    for payload in out:
        # Whatever passes the CRC must still be refused or accepted cleanly by the parser.
        try:
            P.parse(payload)
        except P.MalformedFrameError:
            pass


mutation = st.tuples(
    st.sampled_from(["flip", "replace", "insert", "delete"]),
    st.integers(0, 10_000),          # position (modulo the stream length)
    st.integers(0, 7),               # bit for flips
    st.integers(0, 255),             # byte for replace/insert
)


@settings(max_examples=400, deadline=None)
@given(frame_payloads, st.lists(mutation, min_size=1, max_size=6), st.lists(st.integers(0, 10_000), max_size=8))
def test_mutated_streams_never_yield_a_corrupted_frame(
    frames: list[bytes], mutations: list[tuple[str, int, int, int]], cuts: list[int]
) -> None:
    encoded = [encode_frame(f) for f in frames]
    # owner[i]: index of the frame byte i belongs to; a frame is touched when a mutation hits
    # its bytes or the delimiter just before it (which would merge it with its predecessor).
    owner = [k for k, e in enumerate(encoded) for _ in e]
    stream = bytearray(b"".join(encoded))
    touched: set[int] = set()
    # Apply from the highest position down so that earlier positions keep their meaning.
    placed = sorted(((kind, pos % (len(stream) + (kind == "insert")), bit, byte)
                     for kind, pos, bit, byte in mutations), key=lambda m: -m[1])
    for kind, pos, bit, byte in placed:
        if kind == "insert":
            k = owner[pos] if pos < len(owner) else len(frames) - 1
            stream.insert(pos, byte)
            touched |= {k}
            if pos < len(owner) and pos > 0 and owner[pos - 1] != k:
                touched |= {owner[pos - 1]}
            continue
        pos = min(pos, len(stream) - 1)
        if pos >= len(owner):
            continue
        k = owner[pos]
        before = stream[pos]
        if kind == "flip":
            stream[pos] ^= 1 << bit
        elif kind == "replace":
            stream[pos] = byte
        else:
            del stream[pos]
            del owner[pos]
            touched |= {k, k + 1}
            continue
        if stream[pos] != before:
            touched |= {k}
            if pos == len(owner) - 1 or owner[pos + 1] != k:
                # A changed delimiter also affects the next frame.
                touched |= {k + 1}
    out, _ = _feed(bytes(stream), cuts)
    assert _is_subsequence(out, frames), "the decoder accepted a payload that was never sent"
    intact = [f for k, f in enumerate(frames) if k not in touched]
    assert _is_subsequence(intact, out), "a frame no mutation touched was lost"


# ---------------------------------------------------------------------- non-finite fields
# Any NaN (any sign, any payload bits, quiet or signalling) or infinity, as the wire carries it.
_f64_nan = st.builds(lambda sign, mant: struct.unpack("<d", struct.pack("<Q", sign << 63 | 0x7FF << 52 | mant))[0],
                     st.integers(0, 1), st.integers(1, 2**52 - 1))
_f32_nan = st.builds(lambda sign, mant: struct.unpack("<f", struct.pack("<I", sign << 31 | 0xFF << 23 | mant))[0],
                     st.integers(0, 1), st.integers(1, 2**23 - 1))
_inf = st.sampled_from([math.inf, -math.inf])
_finite = st.floats(-1e6, 1e6, allow_nan=False)
_FLOAT_FORMAT = {P.FrameType.HELLO: "d", P.FrameType.TELEMETRY: "f", P.FrameType.COMMAND: "f",
                 P.FrameType.EMULATOR: "d"}
_FLOAT_OFFSET = {P.FrameType.HELLO: 37, P.FrameType.TELEMETRY: 23, P.FrameType.COMMAND: 9,
                 P.FrameType.EMULATOR: 2}
"""Offset of each frame type's first float field; its float fields are contiguous."""


def _valid(kind: int, floats: list[float], mode: int) -> bytes:
    if kind == P.FrameType.HELLO:
        return P.pack_hello(P.Hello(P.MAGIC, 1, 0, 0, 7, bytes(16), 4096, 4096, *floats[:5]))
    if kind == P.FrameType.TELEMETRY:
        return P.pack_telemetry(P.Telemetry(3, 1, 3000, 0, 0, *floats[:3], 2, 1, 0, 0, 0, 0, 0))
    if kind == P.FrameType.COMMAND:
        return P.pack_command(P.Command(5, 4, floats[0], floats[1], mode))
    return P.pack_emulator(P.EmulatorCommand(1, tuple(floats[:4]), floats[4]))  # type: ignore[arg-type]


@st.composite
def non_finite_frames(draw: st.DrawFn) -> tuple[int, str, bytes]:
    """(frame type, name of a non-finite field, payload) with the other fields finite."""
    kind = draw(st.sampled_from(sorted(P.FLOAT_FIELDS)))
    names = P.FLOAT_FIELDS[kind]
    floats = draw(st.lists(_finite, min_size=5, max_size=5))
    payload = bytearray(_valid(kind, floats, draw(st.sampled_from(list(P.Mode)))))
    i = draw(st.integers(0, len(names) - 1))
    fmt = _FLOAT_FORMAT[kind]
    value = draw(st.one_of(_inf, _f64_nan if fmt == "d" else _f32_nan))
    struct.pack_into("<" + fmt, payload, _FLOAT_OFFSET[kind] + i * struct.calcsize(fmt), value)
    return kind, names[i], bytes(payload)


@settings(max_examples=400, deadline=None)
@given(non_finite_frames())
def test_a_non_finite_float_field_is_refused_by_name(frame: tuple[int, str, bytes]) -> None:
    kind, name, payload = frame
    try:
        P.parse(payload)
    except P.NonFiniteFieldError as e:
        assert e.frame_type == kind and name in e.fields and name in str(e)
    else:
        raise AssertionError(f"accepted a frame with a non-finite {name}")
    # Framed and decoded it still reaches the parser as it was (the CRC is not the guard).
    assert StreamDecoder().feed(encode_frame(payload)) == [payload]


@settings(max_examples=200, deadline=None)
@given(non_finite_frames(), st.sampled_from(list(P.Mode)), st.floats(-12, 12, allow_nan=False))
def test_the_device_never_takes_a_non_finite_field_for_a_value(
    frame: tuple[int, str, bytes], mode: int, current: float
) -> None:
    from rip_env.hardware.emulator import Device, DeviceConfig

    dev = Device(DeviceConfig(seed=1, test_commands=True))
    dev.handle(P.pack_command(P.Command(1, 0, current, 0.1, mode)), 0.0)
    P.parse(dev.tick())
    state = (dev.command, dev.held, dev.latched, dev.enabled)
    _, _, payload = frame
    dev.handle(payload, 0.0)
    assert (dev.command, dev.held, dev.latched, dev.enabled) == state
    assert dev.rx_errors == 1 and dev.non_finite == 1
    t = P.parse(dev.tick())
    assert isinstance(t, P.Telemetry) and t.flags & P.Flag.RX_ERROR
    assert math.isfinite(t.current) and math.isfinite(t.extension) and math.isfinite(t.setpoint)
