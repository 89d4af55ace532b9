"""LCP, the lightweight state protocol: versioned fixed-layout binary datagrams over UDP.

Every datagram is ``header | payload | crc``, little-endian, no padding:

======== ====== =====================================================================
offset   type   field
======== ====== =====================================================================
0        u16    magic ``0x4C4A`` (bytes ``JL``)
2        u8     version (``VERSION``)
3        u8     message type (``MSG_STATE`` = 1, ``MSG_COMMAND`` = 2)
4        u32    sequence number (per sender, wraps at 2^32)
8        u64    sender timestamp, ns (``time.time_ns()``: CLOCK_REALTIME, comparable across
                hosts with synchronised clocks, exact on one host)
16       ...    payload, float32, fixed length per type
end-4    u32    CRC-32 (zlib) of everything before it
======== ====== =====================================================================

STATE payload (19 x f32, 76 B; datagram 96 B), world frame, SI units: drone position (3, m),
attitude quaternion w, x, y, z (4, body->world), linear velocity (3, m/s), body angular velocity
(3, rad/s), ball position (3, m), ball velocity (3, m/s).

COMMAND payload (8 x f32 + u8 + 3 pad, 36 B; datagram 56 B): collective thrust (N), body rates
(3, rad/s), attitude target quaternion w, x, y, z (4; used in hover mode), mode (``MODE_CTBR`` = 0:
follow thrust and rates; ``MODE_HOVER`` = 1: failsafe, hold the level attitude target at the thrust).

:func:`unpack` validates strictly (length, magic, version, type, CRC, finite values, unit
quaternion) and raises :class:`LcpError` with a ``reason`` from ``REJECT_REASONS``.
"""

from __future__ import annotations

import math
import struct
import time
import zlib
from dataclasses import dataclass

MAGIC = 0x4C4A
VERSION = 1
MSG_STATE = 1
MSG_COMMAND = 2
MODE_CTBR = 0
MODE_HOVER = 1
SEQ_MOD = 1 << 32

_HEADER = struct.Struct("<HBBIQ")
_STATE = struct.Struct("<19f")
_COMMAND = struct.Struct("<8fB3x")
_CRC = struct.Struct("<I")
PAYLOADS = {MSG_STATE: _STATE, MSG_COMMAND: _COMMAND}
SIZES = {t: _HEADER.size + p.size + _CRC.size for t, p in PAYLOADS.items()}
"""Message type -> datagram size in bytes."""
MAX_DATAGRAM = max(SIZES.values())

REJECT_REASONS = ("short", "oversized", "magic", "version", "type", "length", "crc", "non_finite",
                  "bad_quaternion", "bad_mode", "stale_seq", "duplicate_seq")
"""Why a datagram was rejected (receivers count each)."""

QUAT_TOLERANCE = 1e-3
"""Allowed | |q| - 1 | of a received quaternion (float32 rounding is ~1e-7)."""


class LcpError(ValueError):
    """A datagram that failed validation; ``reason`` is one of ``REJECT_REASONS``."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"LCP datagram rejected ({reason}): {detail}")
        self.reason = reason


@dataclass(frozen=True)
class StateMsg:
    """What the policy needs: drone pose and twist, ball position and velocity (world, SI)."""

    pos: tuple[float, float, float]
    """Drone position, m."""
    quat: tuple[float, float, float, float]
    """Drone attitude quaternion (w, x, y, z), body->world."""
    vel: tuple[float, float, float]
    """Drone linear velocity, m/s."""
    omega: tuple[float, float, float]
    """Drone body angular velocity, rad/s."""
    ball_pos: tuple[float, float, float]
    """Ball position, m."""
    ball_vel: tuple[float, float, float]
    """Ball velocity, m/s."""

    def values(self) -> tuple[float, ...]:
        return (*self.pos, *self.quat, *self.vel, *self.omega, *self.ball_pos, *self.ball_vel)

    @staticmethod
    def from_values(v: tuple[float, ...]) -> StateMsg:
        return StateMsg(tuple(v[0:3]), tuple(v[3:7]), tuple(v[7:10]), tuple(v[10:13]), tuple(v[13:16]),
                        tuple(v[16:19]))


@dataclass(frozen=True)
class CommandMsg:
    """A CTBR command, or the failsafe level-attitude hover."""

    thrust: float
    """Collective thrust, N."""
    rates: tuple[float, float, float]
    """Body rate targets, rad/s (zero in hover mode)."""
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """Attitude target (w, x, y, z) for hover mode (level, keeping yaw)."""
    mode: int = MODE_CTBR
    """MODE_CTBR or MODE_HOVER."""

    def values(self) -> tuple[float, ...]:
        return (self.thrust, *self.rates, *self.quat)


@dataclass(frozen=True)
class Datagram:
    """A decoded datagram: header fields and the message."""

    msg_type: int
    """MSG_STATE or MSG_COMMAND."""
    seq: int
    """Sender sequence number (u32)."""
    stamp_ns: int
    """Sender timestamp, ns (CLOCK_REALTIME)."""
    msg: StateMsg | CommandMsg
    """The payload."""


def pack(msg: StateMsg | CommandMsg, seq: int, stamp_ns: int | None = None) -> bytes:
    """Encode ``msg`` with sequence number ``seq`` (taken mod 2^32) and timestamp (default now)."""
    stamp_ns = time.time_ns() if stamp_ns is None else stamp_ns
    if not 0 <= stamp_ns < (1 << 64):
        raise ValueError(f"stamp_ns must fit in u64 (got {stamp_ns})")
    if isinstance(msg, StateMsg):
        mtype, payload = MSG_STATE, _STATE.pack(*msg.values())
    elif isinstance(msg, CommandMsg):
        if msg.mode not in (MODE_CTBR, MODE_HOVER):
            raise ValueError(f"CommandMsg.mode must be MODE_CTBR or MODE_HOVER (got {msg.mode})")
        mtype, payload = MSG_COMMAND, _COMMAND.pack(*msg.values(), msg.mode)
    else:
        raise ValueError(f"cannot pack {type(msg).__name__}; expected StateMsg or CommandMsg")
    body = _HEADER.pack(MAGIC, VERSION, mtype, seq % SEQ_MOD, stamp_ns) + payload
    return body + _CRC.pack(zlib.crc32(body))


def _check_quat(q: tuple[float, ...]) -> None:
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > QUAT_TOLERANCE:
        raise LcpError("bad_quaternion", f"|q| = {norm:.6g}, expected 1")


def unpack(data: bytes, expect_type: int | None = None) -> Datagram:
    """Decode and validate one datagram; raises :class:`LcpError` (never anything else) on bad input."""
    n = len(data)
    if n < _HEADER.size + _CRC.size:
        raise LcpError("short", f"{n} bytes, a header and CRC need {_HEADER.size + _CRC.size}")
    if n > MAX_DATAGRAM:
        raise LcpError("oversized", f"{n} bytes, the largest message is {MAX_DATAGRAM}")
    magic, version, mtype, seq, stamp = _HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise LcpError("magic", f"magic 0x{magic:04x}, expected 0x{MAGIC:04x}")
    if version != VERSION:
        raise LcpError("version", f"version {version}, this end speaks {VERSION}")
    if mtype not in PAYLOADS or (expect_type is not None and mtype != expect_type):
        raise LcpError("type", f"message type {mtype}" + (f", expected {expect_type}" if expect_type else ""))
    if n != SIZES[mtype]:
        raise LcpError("length", f"{n} bytes for message type {mtype}, expected {SIZES[mtype]}")
    (crc,) = _CRC.unpack_from(data, n - _CRC.size)
    if zlib.crc32(memoryview(data)[: n - _CRC.size]) != crc:
        raise LcpError("crc", "checksum mismatch")
    values = PAYLOADS[mtype].unpack_from(data, _HEADER.size)
    floats = values if mtype == MSG_STATE else values[:8]
    if not all(math.isfinite(v) for v in floats):
        raise LcpError("non_finite", "payload holds NaN or inf")
    if mtype == MSG_STATE:
        msg: StateMsg | CommandMsg = StateMsg.from_values(values)
        _check_quat(msg.quat)
    else:
        mode = values[8]
        if mode not in (MODE_CTBR, MODE_HOVER):
            raise LcpError("bad_mode", f"command mode {mode}")
        msg = CommandMsg(values[0], tuple(values[1:4]), tuple(values[4:8]), mode)
        _check_quat(msg.quat)
    return Datagram(mtype, seq, stamp, msg)


def seq_newer(seq: int, last: int) -> bool:
    """Serial-number order (RFC 1982 style, u32): is ``seq`` newer than ``last``?"""
    d = (seq - last) % SEQ_MOD
    return 0 < d < SEQ_MOD // 2


RESTART_GAP_NS = 1_000_000_000
"""A sequence number that goes back is taken as a sender restart when its timestamp is this much newer."""


class NewestFilter:
    """Keeps the newest valid datagram by sequence number; counts every rejection by reason.

    Out-of-order and duplicate sequence numbers never replace newer state. A sender restart
    (sequence going back with a timestamp ``RESTART_GAP_NS`` newer than the kept one) is accepted.
    """

    def __init__(self, expect_type: int) -> None:
        self.expect_type = expect_type
        self.latest: Datagram | None = None
        self.accepted = 0
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def offer(self, data: bytes) -> Datagram | None:
        """Validate ``data``; returns the datagram if it became the newest, else None (and counts why)."""
        try:
            dg = unpack(data, self.expect_type)
        except LcpError as exc:
            self.rejected[exc.reason] += 1
            return None
        last = self.latest
        if last is not None and not seq_newer(dg.seq, last.seq):
            restart = dg.stamp_ns > last.stamp_ns + RESTART_GAP_NS
            if not restart:
                self.rejected["duplicate_seq" if dg.seq == last.seq else "stale_seq"] += 1
                return None
        self.latest = dg
        self.accepted += 1
        return dg
