"""Property-based tests of the stream decoder: random and mutated byte streams.

Properties: the decoder never raises; it returns every frame intact however the stream is
chunked; on a mutated stream every payload it accepts is one that was sent (no corrupted
frame gets through), in order, and every frame the mutations did not touch still arrives.
"""

from __future__ import annotations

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
