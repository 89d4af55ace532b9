"""LCP: round trips, strict validation, and fuzzed bad input (hypothesis)."""

from __future__ import annotations

import hashlib
import math
import socket
import struct
import time
import zlib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jugglerl.deploy.endpoints import parse_endpoint
from jugglerl.deploy.lcp import (
    DEFAULT_WINDOW_NS,
    MAX_DATAGRAM,
    MODE_HOVER,
    MSG_COMMAND,
    MSG_STATE,
    SEQ_MOD,
    SIZES,
    STATE_DIM,
    STATE_SLICES,
    CommandMsg,
    LcpError,
    NewestFilter,
    StateMsg,
    pack,
    seq_newer,
    unpack,
)
from jugglerl.deploy.transport import LcpUdpReceiver, LcpUdpSender, state_from_json, state_to_json

STATE = StateMsg((0.1, -0.2, 1.0), (1.0, 0.0, 0.0, 0.0), (0.5, 0.0, -0.1), (0.0, 0.2, 0.0), (0.0, 0.05, 1.6),
                 (0.0, 0.0, -3.0))
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _refix_crc(data: bytes) -> bytes:
    """Re-tag an altered datagram (no key), so that the field under test is what fails."""
    body = data[:-16]
    return body + hashlib.blake2b(body, digest_size=16).digest()


def test_state_and_command_round_trip_with_fixed_sizes():
    d = unpack(pack(STATE, 7, 123456789))
    assert (d.msg_type, d.seq, d.stamp_ns) == (MSG_STATE, 7, 123456789)
    for a, b in zip(d.msg.values(), STATE.values(), strict=True):
        assert math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-7)
    cmd = CommandMsg(12.5, (0.1, -0.2, 0.3), (0.9238795, 0.0, 0.0, 0.3826834), MODE_HOVER)
    dc = unpack(pack(cmd, SEQ_MOD + 3))
    assert dc.msg_type == MSG_COMMAND and dc.seq == 3 and dc.msg.mode == MODE_HOVER
    assert math.isclose(dc.msg.thrust, 12.5)
    assert len(pack(STATE, 0)) == SIZES[MSG_STATE] == 108
    assert len(pack(cmd, 0)) == SIZES[MSG_COMMAND] == 68


def test_state_slices_tile_the_19_payload_floats_in_field_order():
    import dataclasses

    assert list(STATE_SLICES) == [f.name for f in dataclasses.fields(StateMsg)]
    stop = 0
    for name, s in STATE_SLICES.items():
        assert s.start == stop and s.step is None and s.stop - s.start == len(getattr(STATE, name)), name
        stop = s.stop
    assert stop == STATE_DIM == 19
    values = STATE.values()
    assert len(values) == STATE_DIM
    for name, s in STATE_SLICES.items():
        assert values[s] == getattr(STATE, name), name
    assert StateMsg.from_values(values) == STATE


@pytest.mark.parametrize(("mutate", "reason"), [
    (lambda b: b[:40], "length"),
    (lambda b: b[:20], "short"),
    (lambda b: b[:10], "short"),
    (lambda b: b + b"\0" * 40, "oversized"),
    (lambda b: _refix_crc(b"XX" + b[2:]), "magic"),
    (lambda b: _refix_crc(b[:2] + bytes([9]) + b[3:]), "version"),
    (lambda b: _refix_crc(b[:3] + bytes([77]) + b[4:]), "type"),
    (lambda b: b[:-1] + bytes([b[-1] ^ 1]), "auth"),
    (lambda b: b[:30] + bytes([b[30] ^ 1]) + b[31:], "auth"),
    (lambda b: _refix_crc(b[:16] + struct.pack("<f", float("nan")) + b[20:]), "non_finite"),
    (lambda b: _refix_crc(b[:28] + struct.pack("<f", 2.0) + b[32:]), "bad_quaternion"),
])
def test_each_kind_of_bad_datagram_is_rejected_with_its_reason(mutate, reason):
    with pytest.raises(LcpError) as exc:
        unpack(mutate(pack(STATE, 1)))
    assert exc.value.reason == reason
    f = NewestFilter(MSG_STATE)
    assert f.offer(mutate(pack(STATE, 1))) is None
    assert f.rejected[reason] == 1 and f.latest is None


def test_expected_type_and_sequence_wrap():
    with pytest.raises(LcpError, match="type"):
        unpack(pack(CommandMsg(1.0, (0.0, 0.0, 0.0)), 0), expect_type=MSG_STATE)
    assert seq_newer(0, SEQ_MOD - 1) and not seq_newer(SEQ_MOD - 1, 0)
    assert not seq_newer(5, 5)


@FUZZ
@given(st.binary(min_size=0, max_size=200))
def test_random_bytes_are_rejected_and_counted(data):
    f = NewestFilter(MSG_STATE)
    assert f.offer(data) is None
    assert f.rejected_total == 1


@FUZZ
@given(st.integers(0, SEQ_MOD - 1), st.data())
def test_truncated_oversized_and_bit_flipped_datagrams_are_rejected(seq, data):
    good = pack(STATE, seq)
    cut = data.draw(st.integers(0, len(good) - 1))
    extra = data.draw(st.binary(min_size=1, max_size=MAX_DATAGRAM))
    bit = data.draw(st.integers(0, 8 * len(good) - 1))
    flipped = bytearray(good)
    flipped[bit // 8] ^= 1 << (bit % 8)
    f = NewestFilter(MSG_STATE)
    for bad in (good[:cut], good + extra, bytes(flipped)):
        assert f.offer(bad) is None
    assert f.rejected_total == 3 and f.accepted == 0
    assert f.offer(good) is not None  # the intact one still passes


@FUZZ
@given(st.lists(st.integers(0, 60), min_size=1, max_size=40))
def test_reordered_and_duplicated_sequences_never_replace_newer_state(seqs):
    f = NewestFilter(MSG_STATE)
    t = 1_700_000_000 * 10**9
    newest = -1
    for s in seqs:  # a sender's datagram s is stamped t + s; they arrive reordered and duplicated
        f.offer(pack(STATE, s, stamp_ns=t + s), rx_ns=10**9, wall_ns=t + 10**6)
        newest = max(newest, s)
        assert f.latest.seq == newest  # always the highest seen so far
    assert f.accepted + f.rejected["replay"] == len(seqs)
    assert f.accepted == len({s for i, s in enumerate(seqs) if s > max(seqs[:i], default=-1)})


def test_restarted_sender_is_taken_at_once_and_recorded_datagrams_never():
    f = NewestFilter(MSG_STATE, window_ns=DEFAULT_WINDOW_NS)
    t = 1_700_000_000 * 10**9  # sender and receiver wall clock (one host)
    f.offer(pack(STATE, 1000, stamp_ns=t), rx_ns=t, wall_ns=t)
    assert f.offer(pack(STATE, 3, stamp_ns=t - 10**6), rx_ns=t + 10**6, wall_ns=t + 10**6) is None  # older
    assert f.rejected["replay"] == 1
    # a restarted sender (sequence from 0, its clock past its old stamps) is taken at the first datagram
    assert f.offer(pack(STATE, 0, stamp_ns=t + 10**7), rx_ns=t + 10**7, wall_ns=t + 10**7) is not None
    # recorded datagrams (older sender times) never take over, however many and after any silence
    for s in range(100, 110):
        assert f.offer(pack(STATE, s + 10**6, stamp_ns=t + s), rx_ns=t + 10**10, wall_ns=t + 10**10) is None
    assert f.latest.seq == 0 and f.rejected["replay"] == 11
    # a datagram further from this host's clock than the window is refused (stale, or from the future)
    late = t + 10**10
    assert f.offer(pack(STATE, 1, stamp_ns=late - DEFAULT_WINDOW_NS - 1), rx_ns=late, wall_ns=late) is None
    assert f.offer(pack(STATE, 1, stamp_ns=late + DEFAULT_WINDOW_NS + 1), rx_ns=late, wall_ns=late) is None
    assert f.rejected["stale_stamp"] == 1 and f.rejected["future_stamp"] == 1
    assert "window" in f.first_errors["stale_stamp"] and "synchronise" in f.first_errors["future_stamp"]
    assert f.offer(pack(STATE, 1, stamp_ns=late - DEFAULT_WINDOW_NS), rx_ns=late, wall_ns=late) is not None


def test_v2_peer_gets_a_clear_version_error():
    body = struct.pack("<HBBIQ", 0x4C4A, 2, MSG_STATE, 1, time.time_ns()) + struct.pack("<19f", *STATE.values())
    v2 = body + hashlib.blake2b(body, digest_size=16).digest()
    with pytest.raises(LcpError, match="v2 has no replay guard") as exc:
        unpack(v2)
    assert exc.value.reason == "version" and len(v2) == SIZES[MSG_STATE]


def test_v1_peer_gets_a_clear_version_error_and_wrong_keys_are_rejected():
    body = struct.pack("<HBBIQ", 0x4C4A, 1, MSG_STATE, 1, 0) + struct.pack("<19f", *STATE.values())
    v1 = body + struct.pack("<I", zlib.crc32(body))
    with pytest.raises(LcpError, match="v1 has no authentication") as exc:
        unpack(v1)
    assert exc.value.reason == "version"
    key, other = b"k" * 32, b"o" * 32
    assert unpack(pack(STATE, 1, key=key), key=key).seq == 1
    for data, k in ((pack(STATE, 1, key=other), key), (pack(STATE, 1), key), (pack(STATE, 1, key=key), None)):
        with pytest.raises(LcpError) as exc:
            unpack(data, key=k)
        assert exc.value.reason == "auth"


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.binary(min_size=0, max_size=120), min_size=1, max_size=30))
def test_receive_loop_survives_garbage_on_a_real_socket(junk):
    rx = LcpUdpReceiver("127.0.0.1", 0)
    tx = LcpUdpSender("127.0.0.1", rx.address[1])
    try:
        for j in junk:
            tx.send_raw(j)
        valid = pack(STATE, 0, tx.clock())
        tx.send_raw(valid)  # seq 0, valid
        tx.send_raw(valid)  # duplicate
        deadline = time.monotonic() + 2.0
        while rx.filter.accepted + rx.filter.rejected_total < len(junk) + 2 and time.monotonic() < deadline:
            rx.drain()
        assert rx.filter.accepted == 1 and rx.latest.seq == 0
        assert rx.filter.rejected_total == len(junk) + 1
    finally:
        tx.close()
        rx.close()


def test_oversized_udp_datagram_is_rejected_not_truncated_into_validity():
    rx = LcpUdpReceiver("127.0.0.1", 0)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.sendto(pack(STATE, 1) + b"\x00" * 500, rx.address)
        deadline = time.monotonic() + 2.0
        while rx.filter.rejected_total == 0 and time.monotonic() < deadline:
            rx.drain()
        assert rx.filter.rejected["oversized"] == 1 and rx.latest is None
    finally:
        s.close()
        rx.close()


def test_baseline_json_round_trip_and_malformed_lines():
    msg, seq, stamp = state_from_json(state_to_json(STATE, 5, 1_234_567_890_123))
    assert seq == 5 and stamp == 1_234_567_890_123 and msg.values() == pytest.approx(STATE.values())
    for bad in (b"{", b"[]", b'{"header": 1}', b"\xff\xfe"):
        with pytest.raises(ValueError, match="malformed"):
            state_from_json(bad)


def test_endpoint_parsing():
    ep = parse_endpoint("lcp://127.0.0.1:9000", ("lcp",))
    assert (ep.host, ep.port) == ("127.0.0.1", 9000)
    with pytest.raises(ValueError, match=r"scheme must be one of lcp://HOST:PORT"):
        parse_endpoint("udp://x:1", ("lcp",))
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_endpoint("lcp://nohost", ("lcp",))


def test_baseline_tcp_receiver_is_non_blocking_and_keeps_the_newest():
    from jugglerl.deploy.transport import BaselineTcpReceiver, BaselineTcpSender

    rx = BaselineTcpReceiver("127.0.0.1", 0)
    try:
        assert rx.drain() == 0 and rx.latest is None  # nobody connected: returns at once
        tx = BaselineTcpSender("127.0.0.1", rx.address[1])
        tx.send(STATE)
        tx.send(STATE)
        tx.sock.sendall(b"not json\n")
        tx.sock.sendall(state_to_json(STATE, 0, 1))  # an old sequence number
        deadline = time.monotonic() + 3.0
        while rx.filter.accepted + rx.filter.rejected_total < 4 and time.monotonic() < deadline:
            rx.drain()
        assert rx.latest.seq == 1 and rx.filter.accepted == 2
        assert rx.filter.rejected == {"malformed": 1, "stale_seq": 1, "source": 0}
        tx.close()
    finally:
        rx.close()
