"""The seeded malformed-input corpus (``rip_env.hardware.corpus``, 6 200 cases) against the
three receivers: the stream decoder and parser, the bridge (fed by a scripted device in
lockstep) and the emulator process (the whole corpus streamed over one TCP connection).

Acceptance (issue 12): 0 crashes, 0 hangs, 0 corrupt or non-finite frames accepted, every
non-finite frame counted, and a well-behaved client is served afterwards.
"""

from __future__ import annotations

import math
import socket
import time
from collections import Counter
from collections.abc import Iterator

import numpy as np
import pytest

from rip_env.hardware import protocol as P
from rip_env.hardware.bridge import HardwareBackend
from rip_env.hardware.corpus import CATEGORIES, Case, corpus
from rip_env.hardware.faults import EmulatorProcess, ScriptedDevice, emulator_process
from rip_env.hardware.framing import MAX_ENCODED, StreamDecoder, encode_frame

pytestmark = pytest.mark.usefixtures("device_core")

UPRIGHT = np.array([0.0, 0.0, 0.02, 0.0])
FAST = {"place": "emulator", "settle_time": 0.005, "timeout": 1.0}
BATCH = 4
"""Cases written before each good telemetry frame in the bridge test (each between delimiters)."""


@pytest.fixture(scope="module")
def cases() -> list[Case]:
    return corpus()


def test_corpus_has_every_category_and_enough_cases(cases: list[Case]) -> None:
    n = Counter(c.category for c in cases)
    assert len(cases) >= 5000
    assert set(n) == set(CATEGORIES) and min(n.values()) >= 100
    # Every float field of every frame type with each non-finite value.
    seen = set()
    for c in cases:
        if c.category == "non-finite":
            try:
                P.parse(StreamDecoder().feed(c.wire)[0])
            except P.NonFiniteFieldError as e:
                seen |= {(e.frame_type, f) for f in e.fields}
    assert seen == {(k, f) for k, fs in P.FLOAT_FIELDS.items() for f in fs}
    assert corpus() == cases  # seeded


def test_decoder_and_parser_accept_nothing(cases: list[Case]) -> None:
    d = StreamDecoder()
    good = P.pack_command(P.Command(1, 0, 0.5, 0.1, P.Mode.ENABLE))
    for c in cases:
        counted = d.counters.cobs_errors + d.counters.crc_errors + d.counters.oversize
        out = d.feed(c.wire)
        assert len(out) == c.crc_valid, c
        for payload in out:
            if c.other_major:
                h = P.parse(payload)
                assert isinstance(h, P.Hello) and h.version_major != P.PROTOCOL_VERSION[0]
                continue
            err = P.NonFiniteFieldError if c.category == "non-finite" else P.MalformedFrameError
            with pytest.raises(err):
                P.parse(payload)
            if c.category != "non-finite":
                with pytest.raises(P.MalformedFrameError) as info:
                    P.parse(payload)
                assert not isinstance(info.value, P.NonFiniteFieldError)
        if c.category != "zeros" and not out:
            # Whatever is dropped is counted.
            assert d.counters.cobs_errors + d.counters.crc_errors + d.counters.oversize > counted, c
        assert d.pending <= MAX_ENCODED
        # The next good frame decodes: the receiver is back in sync.
        assert d.feed(encode_frame(good)) == [good]


def _expected_host_counts(cases: list[Case]) -> dict[str, int]:
    """What the bridge must count for the corpus, from the decoder and parser alone."""
    d = StreamDecoder()
    non_finite = malformed = 0
    for c in cases:
        for payload in d.feed(c.wire):
            try:
                P.parse(payload)
                malformed += 1  # a HELLO of another major
            except P.NonFiniteFieldError:
                non_finite += 1
            except P.MalformedFrameError:
                malformed += 1
    return {"non_finite": non_finite, "malformed": malformed, "crc_errors": d.counters.crc_errors,
            "framing_errors": d.counters.cobs_errors, "oversize": d.counters.oversize}


def test_bridge_survives_the_corpus_and_counts_it(cases: list[Case]) -> None:
    expected = _expected_host_counts(cases)
    assert expected["non_finite"] == sum(c.category == "non-finite" for c in cases)
    with ScriptedDevice() as d, HardwareBackend(1e-3, d.url, log_path=None, **FAST) as b:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        before = b.counters.snapshot()
        prev = b.step(0.0, 0.0)
        for k in range(0, len(cases), BATCH):
            for c in cases[k:k + BATCH]:
                d.inject(c.wire)
            m = b.step(0.0, 0.0)
            # The sample after the cases is the device's next one, finite, one period on.
            assert m.time == pytest.approx(prev.time + 1e-3), cases[k:k + BATCH]
            assert all(math.isfinite(v) for v in m[:5]), cases[k:k + BATCH]
            prev = m
        after = b.counters.snapshot()
        got = {k: after[k] - before[k] for k in expected}
        assert got == expected
        assert after["dropped"] == after["duplicates"] == after["out_of_order"] == after["timeouts"] == 0
        assert after["device_resets"] == 0
        assert b._last is not None and d.sent[-1].seq == b._last.seq
    assert d.error is None


@pytest.fixture(scope="module")
def emulator(device_core: str) -> Iterator[EmulatorProcess]:
    with emulator_process("--tcp", "0", "--test-commands", "--seed", "3", "--watchdog-ms", "500") as e:
        yield e


def _expected_device_rx_errors(stream: bytes) -> int:
    """Chunks the device must count as rx errors: every one the decoder drops, and every
    CRC-valid payload (none is a frame a device acts on)."""
    d = StreamDecoder()
    payloads = d.feed(stream)
    return d.counters.cobs_errors + d.counters.crc_errors + d.counters.oversize + len(payloads)


def test_emulator_process_survives_the_corpus_and_serves_a_good_client_after(
    cases: list[Case], emulator: EmulatorProcess
) -> None:
    stream = b"".join(c.wire for c in cases)
    expected = _expected_device_rx_errors(stream)
    port = int(emulator.url.rsplit(":", 1)[1])
    dec = StreamDecoder()
    seen: list[P.Telemetry] = []
    with socket.create_connection(("127.0.0.1", port), timeout=5.0) as s:
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.sendall(stream)
        # Read the device's telemetry until it reports every chunk counted (hang check 20 s).
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            data = s.recv(65536)
            assert data, "the emulator closed the connection (it died?)"
            for payload in dec.feed(data):
                f = P.parse(payload)
                if isinstance(f, P.Telemetry):
                    seen.append(f)
            if seen and seen[-1].rx_errors == expected % 65536:
                break
        assert seen and seen[-1].rx_errors == expected % 65536
        # It kept its clock: the samples it sent are consecutive, their values finite.
        assert [t.seq for t in seen] == list(range(seen[0].seq, seen[0].seq + len(seen)))
        assert all(math.isfinite(t.current) and math.isfinite(t.extension) for t in seen)
        assert not any(t.flags & P.Flag.ENABLED for t in seen)  # nothing in it enabled the motor
    assert emulator.process.poll() is None
    with HardwareBackend(1e-3, emulator.url, log_path=None, **FAST) as b:
        b.reset(np.random.default_rng(0), UPRIGHT, 0.0)
        for _ in range(50):
            b.step(0.0, 0.0)
        assert b.counters.non_finite == b.counters.malformed == 0
