"""Every frame type refuses a payload of the wrong length, too long as well as too short.

``rip_env.hardware.protocol.parse`` documents that a CRC-checked payload of the wrong length
for its type raises ``MalformedFrameError`` (which the bridge and the emulator count and skip).
Over-long payloads matter most: a ``struct.error`` from unpacking one would escape both.
One test sends them through the real framing (CRC-32 + COBS), so they arrive CRC-valid.
"""

from __future__ import annotations

import pytest

from rip_env.hardware import protocol as P
from rip_env.hardware.framing import StreamDecoder, encode_frame

TELEMETRY = P.Telemetry(7, 0xBEEF, 7000, -12, 2047, 1.5, 0.25, 1.25, 6, 1, 0, 150, 1, 2, 3)
HELLO = P.Hello(P.MAGIC, 1, 0, 0, 0xDEADBEEF, b"rip-emulator".ljust(16, b"\0"), 4096, 4096,
                10.0, 3.14, 0.6, 1000.0, 0.02)

VALID: dict[str, bytes] = {
    "hello_request": P.pack_hello_request(),
    "hello": P.pack_hello(HELLO),
    "telemetry": P.pack_telemetry(TELEMETRY),
    "command": P.pack_command(P.Command(1, 0, 0.5, 0.1, P.Mode.ENABLE)),
    "busy": P.pack_busy(P.Busy(P.MAGIC, 1, 1, b"rip-emulator".ljust(16, b"\0"))),
    "emulator": P.pack_emulator(P.EmulatorCommand(P.EmulatorOp.PLACE, (0.0, 0.0, 0.1, 0.0), 0.2)),
}


def test_every_frame_type_is_covered() -> None:
    assert {p[0] for p in VALID.values()} == set(P.FRAME_SIZES) == {int(t) for t in P.FrameType}
    for payload in VALID.values():
        assert len(payload) == P.FRAME_SIZES[payload[0]]
        P.parse(payload)  # the valid ones parse


@pytest.mark.parametrize("name", sorted(VALID))
@pytest.mark.parametrize("extra", [1, 2, 7, 64])
def test_over_long_payload_is_malformed(name: str, extra: int) -> None:
    payload = VALID[name] + bytes(range(1, extra + 1))
    size = P.FRAME_SIZES[payload[0]]
    with pytest.raises(P.MalformedFrameError, match=f"expected {size} bytes, found {size + extra}"):
        P.parse(payload)


@pytest.mark.parametrize("name", sorted(VALID))
def test_over_long_frames_off_the_wire_are_malformed_or_dropped(name: str) -> None:
    # Through the real framing (CRC-32 + COBS): every over-long payload the stream decoder
    # delivers (its CRC is good) must be refused by parse; longer ones the decoder drops as
    # oversize before parse sees them.
    delivered = 0
    for extra in range(1, 2 * P.MAX_PAYLOAD):
        decoder = StreamDecoder()
        frames = decoder.feed(encode_frame(VALID[name] + bytes(extra)))
        if not frames:
            assert decoder.counters.oversize == 1
            break
        assert len(frames) == 1
        with pytest.raises(P.MalformedFrameError, match="bytes, found"):
            P.parse(frames[0])
        delivered += 1
    else:
        pytest.fail("the decoder never dropped an oversize frame")
    assert delivered >= 1


@pytest.mark.parametrize("name", sorted(VALID))
@pytest.mark.parametrize("short", [1, 2])
def test_short_payload_is_malformed(name: str, short: int) -> None:
    payload = VALID[name][:-short]
    size = P.FRAME_SIZES[payload[0]]
    with pytest.raises(P.MalformedFrameError, match=f"expected {size} bytes, found {size - short}"):
        P.parse(payload)


def test_type_byte_alone_is_malformed_for_every_type() -> None:
    for kind, size in P.FRAME_SIZES.items():
        with pytest.raises(P.MalformedFrameError, match=f"expected {size} bytes, found 1"):
            P.parse(bytes([kind]))
