"""Byte framing: CRC-32 for integrity, COBS for frame boundaries, and a stream decoder.

On the wire a frame is ``COBS(payload ‖ CRC32(payload)) ‖ 0x00``, CRC little-endian.

- COBS (the ``cobs`` package, C extension) removes every 0x00 from the encoded frame, so a
  single 0x00 delimits frames and a receiver resynchronises at the next delimiter after any
  corruption, loss or truncation.
- CRC-32 is the IEEE 802.3 polynomial 0x04C11DB7 (reflected) as computed by ``zlib.crc32``:
  stdlib, C speed (about 0.1 µs per frame), maintained with Python itself, and the CRC a
  microcontroller's CRC peripheral or a 1 KiB table computes on the firmware side. With
  32 check bits it detects every burst error up to 32 bits and every error of up to three
  bits in frames of this size (Hamming distance 4 holds far beyond our ≤ 100-byte frames);
  anything else passes with probability about 2⁻³².

The decoder never raises on bad input: it counts what it drops and returns only payloads
whose CRC matched.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

from cobs import cobs

from rip_env.hardware.protocol import MAX_PAYLOAD

DELIMITER = b"\x00"
CRC_SIZE = 4
MAX_ENCODED = MAX_PAYLOAD + CRC_SIZE + (MAX_PAYLOAD + CRC_SIZE) // 254 + 2
"""Longest encoded frame (without its delimiter) that any valid payload produces [bytes]."""

_CRC = struct.Struct("<I")


def encode_frame(payload: bytes) -> bytes:
    """The wire bytes of one frame: ``COBS(payload ‖ CRC32) ‖ 0x00``."""
    return cobs.encode(payload + _CRC.pack(zlib.crc32(payload))) + DELIMITER


def decode_frame(encoded: bytes) -> bytes | None:
    """The payload of one encoded frame (without its delimiter), or ``None`` if it is corrupt."""
    if not CRC_SIZE < len(encoded) <= MAX_ENCODED:
        return None
    try:
        raw = cobs.decode(encoded)
    except cobs.DecodeError:
        return None
    payload = raw[:-CRC_SIZE]
    if len(raw) <= CRC_SIZE or _CRC.unpack_from(raw, len(raw) - CRC_SIZE)[0] != zlib.crc32(payload):
        return None
    return payload


@dataclass
class DecoderCounters:
    """What ``StreamDecoder`` accepted and dropped since it was made."""

    frames: int = 0
    """Frames whose CRC matched."""
    cobs_errors: int = 0
    """Chunks between delimiters that are not valid COBS, or too short to hold a CRC."""
    crc_errors: int = 0
    """Valid COBS whose CRC did not match."""
    oversize: int = 0
    """Runs of bytes longer than any valid frame without a delimiter (line noise, lost sync)."""


class StreamDecoder:
    """Splits a byte stream at delimiters and returns the CRC-checked payloads.

    Bytes may arrive in any pieces: a frame split across reads is reassembled; a run of
    bytes longer than ``MAX_ENCODED`` without a delimiter is dropped up to the next delimiter
    so that the buffer stays bounded.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._discarding = False
        self.counters = DecoderCounters()

    def reset(self) -> None:
        """Forget any partial frame (after reopening a port)."""
        self._buf.clear()
        self._discarding = False

    @property
    def pending(self) -> int:
        """Bytes held of a frame not yet delimited."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[bytes]:
        """Add ``data``; return the payloads of the frames it completed, in order."""
        out: list[bytes] = []
        if DELIMITER not in data:
            self._append(data)
            return out
        chunks = data.split(DELIMITER)
        tail = chunks.pop()
        c = self.counters
        for i, chunk in enumerate(chunks):
            if i == 0:
                if self._discarding:
                    # The rest of an oversize run ends here; resynchronised.
                    self._discarding = False
                    self._buf.clear()
                    continue
                if self._buf:
                    self._buf += chunk
                    if len(self._buf) > MAX_ENCODED:
                        c.oversize += 1
                        self._buf.clear()
                        continue
                    chunk = bytes(self._buf)
                    self._buf.clear()
            if not chunk:
                # Back-to-back delimiters are legal idle fill.
                continue
            if len(chunk) > MAX_ENCODED:
                c.oversize += 1
                continue
            try:
                raw = cobs.decode(chunk)
            except cobs.DecodeError:
                c.cobs_errors += 1
                continue
            if len(raw) <= CRC_SIZE:
                c.cobs_errors += 1
                continue
            payload = raw[:-CRC_SIZE]
            if _CRC.unpack_from(raw, len(raw) - CRC_SIZE)[0] != zlib.crc32(payload):
                c.crc_errors += 1
                continue
            c.frames += 1
            out.append(payload)
        self._append(tail)
        return out

    def _append(self, data: bytes) -> None:
        if self._discarding or not data:
            return
        self._buf += data
        if len(self._buf) > MAX_ENCODED:
            self.counters.oversize += 1
            self._buf.clear()
            self._discarding = True
