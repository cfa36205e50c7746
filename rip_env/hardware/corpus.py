"""The seeded malformed-input corpus: byte strings no receiver of protocol v1 may accept.

``corpus(seed)`` returns ``Case``s in the categories below (6 200 with the default counts).
Each case is what a receiver might read between two good frames; send it with a delimiter
before and after (``wire``) so that it cannot merge with its neighbours. None of them holds a
frame a receiver may act on: every payload that passes the CRC (``Case.crc_valid`` of them)
must still be refused by ``protocol.parse`` (``MalformedFrameError``; ``NonFiniteFieldError``
for the ``non-finite`` category), except a HELLO of another protocol major (``other_major``),
which parses (so that a host can say which version the device speaks) and which the receiver
refuses.

==================  ====================================================================
category            what
==================  ====================================================================
``random``          uniform random bytes, 1-200 long (delimiters included)
``truncated``       a valid frame of each type cut short at a random length
``bad-crc``         a valid payload with a wrong CRC (one bit of the CRC, or a random one)
``bad-type``        CRC-valid payload whose type byte is no frame type
``bad-length``      CRC-valid payload of a known type, one or more bytes short or long
``bad-version``     CRC-valid HELLO announcing another protocol major, or bad magic
``bad-enum``        CRC-valid COMMAND with an unknown mode, EMULATOR with an unknown op
``oversize``        runs longer than any frame: noise without delimiters, and CRC-valid
                    COBS frames of payloads longer than the largest frame
``zeros``           floods of 0x00 (idle fill; nothing to decode)
``bit-flip``        a valid frame with 1-3 bits flipped (the CRC must catch it)
``non-finite``      CRC-valid frames of every type with NaN, +inf or −inf (and NaN with
                    payload bits) in each of its float fields, the other fields random
==================  ====================================================================

The valid frames the corruptions start from use random field values of every frame type.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np
from cobs import cobs

from rip_env.hardware import protocol as P
from rip_env.hardware.framing import DELIMITER, MAX_ENCODED, encode_frame

CATEGORIES = (
    "random", "truncated", "bad-crc", "bad-type", "bad-length", "bad-version", "bad-enum",
    "oversize", "zeros", "bit-flip", "non-finite",
)
COUNTS: dict[str, int] = {
    "random": 1000, "truncated": 600, "bad-crc": 600, "bad-type": 300, "bad-length": 500,
    "bad-version": 150, "bad-enum": 150, "oversize": 200, "zeros": 100, "bit-flip": 1500,
    "non-finite": 1100,
}
"""Cases per category (6 200 in all)."""

_NAN_PAYLOAD = struct.unpack("<d", struct.pack("<Q", 0x7FF0_0000_0000_0001))[0]
NON_FINITE = (math.nan, math.inf, -math.inf, -math.nan, _NAN_PAYLOAD)
"""The values the ``non-finite`` category puts in float fields (a signalling NaN last)."""


@dataclass(frozen=True)
class Case:
    """One malformed input."""

    category: str
    data: bytes
    """The bytes, without surrounding delimiters."""
    crc_valid: int = 0
    """How many CRC-valid payloads ``data`` holds (a decoder returns exactly these)."""
    other_major: bool = False
    """The payload is a well-formed HELLO of another protocol major."""

    @property
    def wire(self) -> bytes:
        """``data`` between delimiters, as a receiver sees it between two good frames."""
        return DELIMITER + self.data + DELIMITER


def _crc_frame(payload: bytes) -> bytes:
    """``payload`` framed with a correct CRC, without the delimiter."""
    return encode_frame(payload)[:-1]


def _random_frame(rng: np.random.Generator, kind: int) -> bytes:
    """A valid payload of frame type ``kind`` with random fields."""
    u32 = lambda: int(rng.integers(0, 2**32))  # noqa: E731 - local shorthand
    f = lambda: float(rng.normal(0.0, 3.0))  # noqa: E731
    if kind == P.FrameType.HELLO_REQUEST:
        return P.pack_hello_request((1, int(rng.integers(0, 256))))
    if kind == P.FrameType.HELLO:
        return P.pack_hello(P.Hello(
            P.MAGIC, 1, int(rng.integers(0, 256)), int(rng.integers(0, 2)), u32(),
            bytes(rng.integers(1, 128, 16, dtype=np.uint8)), int(rng.integers(1, 100_000)),
            int(rng.integers(1, 100_000)), abs(f()) + 0.1, abs(f()) + 0.1, abs(f()) + 0.1,
            1000.0, 0.02))
    if kind == P.FrameType.TELEMETRY:
        return P.pack_telemetry(P.Telemetry(
            u32(), int(rng.integers(0, 2**16)), int(rng.integers(0, 2**63)),
            int(rng.integers(-2**31, 2**31)), int(rng.integers(-2**31, 2**31)), f(), f(), f(),
            u32(), int(rng.integers(0, 2**16)), int(rng.integers(0, 4)), int(rng.integers(0, 2**16)),
            int(rng.integers(0, 2**16)), int(rng.integers(0, 2**16)), int(rng.integers(0, 2**16))))
    if kind == P.FrameType.COMMAND:
        return P.pack_command(P.Command(u32(), u32(), f(), f(), int(rng.integers(0, 4))))
    if kind == P.FrameType.BUSY:
        return P.pack_busy(P.Busy(P.MAGIC, 1, 1, bytes(16)))
    return P.pack_emulator(P.EmulatorCommand(
        int(rng.integers(1, 4)), (f(), f(), f(), f()), f()))


_KINDS = tuple(int(k) for k in P.FrameType)
_FLOAT_FORMATS = {P.FrameType.HELLO: "d", P.FrameType.TELEMETRY: "f", P.FrameType.COMMAND: "f",
                  P.FrameType.EMULATOR: "d"}
_FLOAT_OFFSETS = {P.FrameType.HELLO: (37, 45, 53, 61, 69), P.FrameType.TELEMETRY: (23, 27, 31),
                  P.FrameType.COMMAND: (9, 13), P.FrameType.EMULATOR: (2, 10, 18, 26, 34)}
"""Byte offsets of each float field (``docs/protocol.md``), in ``protocol.FLOAT_FIELDS`` order."""


def _with_float(payload: bytes, kind: int, index: int, value: float) -> bytes:
    b = bytearray(payload)
    struct.pack_into("<" + _FLOAT_FORMATS[kind], b, _FLOAT_OFFSETS[kind][index], value)
    return bytes(b)


def non_finite_cases(rng: np.random.Generator, n: int) -> list[Case]:
    """``n`` CRC-valid frames with a non-finite value in one float field (or several), cycling
    through every (frame type, field, value) so each combination occurs."""
    combos = [(k, i, v) for k in _FLOAT_OFFSETS for i in range(len(_FLOAT_OFFSETS[k]))
              for v in NON_FINITE]
    out = []
    for j in range(n):
        kind, index, value = combos[j % len(combos)]
        payload = _with_float(_random_frame(rng, kind), kind, index, value)
        if j >= len(combos) and rng.random() < 0.25:
            # Sometimes a second field too.
            other = int(rng.integers(0, len(_FLOAT_OFFSETS[kind])))
            payload = _with_float(payload, kind, other, NON_FINITE[int(rng.integers(0, len(NON_FINITE)))])
        out.append(Case("non-finite", _crc_frame(payload), 1))
    return out


def corpus(seed: int = 12, counts: dict[str, int] | None = None) -> list[Case]:
    """The corpus for ``seed``: ``counts[category]`` cases of each category (``COUNTS``)."""
    rng = np.random.default_rng(seed)
    counts = COUNTS if counts is None else counts
    cases: list[Case] = []

    def kind() -> int:
        return _KINDS[int(rng.integers(0, len(_KINDS)))]

    for _ in range(counts.get("random", 0)):
        cases.append(Case("random", bytes(rng.integers(0, 256, int(rng.integers(1, 201)), dtype=np.uint8))))
    for _ in range(counts.get("truncated", 0)):
        frame = _crc_frame(_random_frame(rng, kind()))
        cases.append(Case("truncated", frame[: int(rng.integers(1, len(frame)))]))
    for _ in range(counts.get("bad-crc", 0)):
        payload = _random_frame(rng, kind())
        crc = zlib.crc32(payload)
        bad = crc ^ (1 << int(rng.integers(0, 32))) if rng.random() < 0.5 else int(rng.integers(0, 2**32))
        if bad == crc:
            bad ^= 1
        cases.append(Case("bad-crc", cobs.encode(payload + struct.pack("<I", bad))))
    known = set(_KINDS)
    unknown = [k for k in range(256) if k not in known]
    for _ in range(counts.get("bad-type", 0)):
        body = bytes(rng.integers(0, 256, int(rng.integers(0, P.MAX_PAYLOAD)), dtype=np.uint8))
        cases.append(Case("bad-type", _crc_frame(bytes([unknown[int(rng.integers(0, len(unknown)))]]) + body), 1))
    for _ in range(counts.get("bad-length", 0)):
        payload = _random_frame(rng, kind())
        delta = int(rng.integers(1, 12)) * (1 if rng.random() < 0.5 else -1)
        if delta < 0:
            payload = payload[: max(1, len(payload) + delta)]
        else:
            payload += bytes(rng.integers(0, 256, delta, dtype=np.uint8))
        frame = _crc_frame(payload)
        cases.append(Case("bad-length", frame, int(len(frame) <= MAX_ENCODED)))
    for j in range(counts.get("bad-version", 0)):
        b = bytearray(_random_frame(rng, P.FrameType.HELLO if j % 3 else P.FrameType.HELLO_REQUEST))
        if j % 3 == 1:
            b[5] = int(rng.choice([0, *range(2, 256)]))  # another major
        else:
            b[1:5] = bytes(rng.integers(0, 256, 4, dtype=np.uint8))  # bad magic
            if bytes(b[1:5]) == P.MAGIC:
                b[1] ^= 1
        cases.append(Case("bad-version", _crc_frame(bytes(b)), 1, other_major=j % 3 == 1))
    for j in range(counts.get("bad-enum", 0)):
        if j % 2:
            b = bytearray(_random_frame(rng, P.FrameType.COMMAND))
            b[17] = int(rng.integers(4, 256))
        else:
            b = bytearray(_random_frame(rng, P.FrameType.EMULATOR))
            b[1] = int(rng.choice([0, *range(4, 256)]))
        cases.append(Case("bad-enum", _crc_frame(bytes(b)), 1))
    for j in range(counts.get("oversize", 0)):
        if j % 2:
            n = int(rng.integers(MAX_ENCODED + 1, 4 * MAX_ENCODED))
            cases.append(Case("oversize", bytes(rng.integers(1, 256, n, dtype=np.uint8))))
        else:
            # A well-formed, CRC-valid frame too long for any type: dropped by length.
            body = bytes(rng.integers(0, 256, int(rng.integers(P.MAX_PAYLOAD + 1, 400)), dtype=np.uint8))
            cases.append(Case("oversize", _crc_frame(bytes([kind()]) + body)))
    for _ in range(counts.get("zeros", 0)):
        cases.append(Case("zeros", bytes(int(rng.integers(1, 2000)))))
    for _ in range(counts.get("bit-flip", 0)):
        frame = bytearray(_crc_frame(_random_frame(rng, kind())))
        # 1-3 distinct bits (a bit flipped twice would give the valid frame back).
        bits = rng.choice(8 * len(frame), size=int(rng.integers(1, 4)), replace=False)
        for bit in bits:
            frame[int(bit) // 8] ^= 1 << (int(bit) % 8)
        cases.append(Case("bit-flip", bytes(frame)))
    cases += non_finite_cases(rng, counts.get("non-finite", 0))
    return cases
