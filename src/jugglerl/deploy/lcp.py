"""LCP, the lightweight state protocol: versioned, authenticated fixed-layout binary datagrams over UDP.

Every datagram (version 3) is ``header | payload | tag``, little-endian, no padding:

======== ====== =====================================================================
offset   type   field
======== ====== =====================================================================
0        u16    magic ``0x4C4A`` (bytes ``JL``)
2        u8     version (``VERSION`` = 3)
3        u8     message type (``MSG_STATE`` = 1, ``MSG_COMMAND`` = 2)
4        u32    sequence number (per sender, wraps at 2^32; loss statistics and telemetry only)
8        u64    sender time, ns since the Unix epoch (CLOCK_REALTIME), strictly increasing per
                sender (:class:`StampClock`): the replay guard (below)
16       ...    payload, float32, fixed length per type
end-16   16 B   tag: keyed BLAKE2b-128 (RFC 7693) of everything before it under the pre-shared key
======== ====== =====================================================================

The tag is a MAC: it authenticates and checks integrity in one, so without the key a datagram
cannot be forged or altered. Keyed BLAKE2b is a MAC by design (no HMAC construction needed), is in
Python's standard library and in libsodium (``crypto_generichash``) for C peers, and costs ~10 us
less per datagram than HMAC-SHA256 on a cold cache (measured, docs/deploy.md). ``key=None``
(``--no-auth``) computes the unkeyed hash, which still catches corruption (like a checksum) but
authenticates nobody. Versions 1 (CRC-32, no tag) and 2 (no replay guard) are refused with a clear
``version`` error.

Replay guard (like MAVLink 2 signing's timestamp rule): a receiver (:class:`NewestFilter`, one per
bound port and key: one link) accepts a datagram only if its authenticated sender time is strictly
newer than the newest one it accepted (``replay`` otherwise) and within ``window_ns`` of the
receiver's own CLOCK_REALTIME (``stale_stamp`` / ``future_stamp`` otherwise). The first rule refuses
every recorded datagram while the receiver runs, whatever the silence before the replay, and lets a
restarted sender in at once (its clock is past its old stamps); the second covers a receiver restart
(a recording older than the window is refused) and bounds how far a sender's stamps can run ahead
of the receiver (so a sender whose clock was ahead locks itself out for at most the window after a
restart). Sender and receiver clocks must agree within the window (NTP/chrony on the lab network;
one clock on loopback).

STATE payload (19 x f32, 76 B; datagram 108 B), world frame, SI units: drone position (3, m),
attitude quaternion w, x, y, z (4, body->world), linear velocity (3, m/s), body angular velocity
(3, rad/s), ball position (3, m), ball velocity (3, m/s); ``STATE_SLICES`` names each block's columns.

COMMAND payload (8 x f32 + u8 + 3 pad, 36 B; datagram 68 B): collective thrust (N), body rates
(3, rad/s), attitude target quaternion w, x, y, z (4; used in hover mode), mode (``MODE_CTBR`` = 0:
follow thrust and rates; ``MODE_HOVER`` = 1: failsafe, hold the level attitude target at the thrust).

:func:`unpack` validates strictly (length, magic, version, type, tag, finite values, unit
quaternion) and raises :class:`LcpError` with a ``reason`` from ``REJECT_REASONS``.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
import threading
import time
from dataclasses import dataclass

MAGIC = 0x4C4A
VERSION = 3
MSG_STATE = 1
MSG_COMMAND = 2
MODE_CTBR = 0
MODE_HOVER = 1
SEQ_MOD = 1 << 32
TAG_SIZE = 16
"""Bytes of the keyed BLAKE2b tag."""

STATE_SLICES: dict[str, slice] = {
    "pos": slice(0, 3),
    "quat": slice(3, 7),
    "vel": slice(7, 10),
    "omega": slice(10, 13),
    "ball_pos": slice(13, 16),
    "ball_vel": slice(16, 19),
}
"""The STATE payload's 19 floats: ``StateMsg`` field -> its columns, in payload order (= the fields'
order). Every (k, 19) state array (the runtime's input, the twin's true and published states) uses it."""
STATE_DIM = max(s.stop for s in STATE_SLICES.values())
"""Floats in a STATE payload (19)."""
_STATE_BLOCKS = tuple(STATE_SLICES.values())

_HEADER = struct.Struct("<HBBIQ")
_STATE = struct.Struct(f"<{STATE_DIM}f")
_COMMAND = struct.Struct("<8fB3x")
PAYLOADS = {MSG_STATE: _STATE, MSG_COMMAND: _COMMAND}
SIZES = {t: _HEADER.size + p.size + TAG_SIZE for t, p in PAYLOADS.items()}
"""Message type -> datagram size in bytes."""
MAX_DATAGRAM = max(SIZES.values())
_V1_SIZES = {t: _HEADER.size + p.size + 4 for t, p in PAYLOADS.items()}

REJECT_REASONS = ("short", "oversized", "magic", "version", "type", "length", "auth", "non_finite",
                  "bad_quaternion", "bad_mode", "replay", "stale_stamp", "future_stamp", "before_start", "source")
"""Why a datagram was rejected (receivers count each; ``source``: from an address not allowed; ``replay``:
sender time not newer than the newest accepted (a duplicate, reordered or replayed datagram);
``stale_stamp`` / ``future_stamp``: sender time outside the freshness window of the receiver's clock;
``before_start``: sender time before the receiver started)."""
FRESHNESS_REJECTS = ("replay", "stale_stamp", "future_stamp", "before_start")
"""Rejections of authentic, well-formed datagrams that are not the newest: not counted as malformed input."""
DEFAULT_WINDOW_NS = 500_000_000
"""Default freshness window: largest |sender time - receiver time| accepted, ns (``--max-clock-offset-ms``)."""
MAX_WINDOW_NS = 60_000_000_000
"""Largest freshness window allowed (MAVLink 2 signing's new-stream limit, one minute)."""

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
        """The 19 payload floats (``STATE_SLICES`` layout: the fields in declaration order)."""
        return (*self.pos, *self.quat, *self.vel, *self.omega, *self.ball_pos, *self.ball_vel)

    @staticmethod
    def from_values(v: tuple[float, ...]) -> StateMsg:
        """The message of 19 payload floats (``STATE_SLICES`` layout)."""
        return StateMsg(*(tuple(v[s]) for s in _STATE_BLOCKS))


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
    """A decoded datagram: header fields, the message, and when it arrived (receiver clock)."""

    msg_type: int
    """MSG_STATE or MSG_COMMAND."""
    seq: int
    """Sender sequence number (u32)."""
    stamp_ns: int
    """Sender time, ns since the Unix epoch (the sender's CLOCK_REALTIME; strictly increasing per sender)."""
    msg: StateMsg | CommandMsg
    """The payload."""
    rx_ns: int = 0
    """Arrival time on the receiver's monotonic clock, ns (``time.monotonic_ns()``); 0 if not received."""


def _tag(key: bytes | None, body: bytes | memoryview) -> bytes:
    """Keyed BLAKE2b-128 of ``body`` (RFC 7693 MAC mode; unkeyed when ``key`` is None)."""
    return hashlib.blake2b(body, key=key or b"", digest_size=TAG_SIZE).digest()


def pack(msg: StateMsg | CommandMsg, seq: int, stamp_ns: int | None = None, key: bytes | None = None) -> bytes:
    """Encode ``msg`` with sequence number ``seq`` (mod 2^32), timestamp (default now) and the tag under ``key``."""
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
    return body + _tag(key, body)


def _check_quat(q: tuple[float, ...]) -> None:
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > QUAT_TOLERANCE:
        raise LcpError("bad_quaternion", f"|q| = {norm:.6g}, expected 1")


def unpack(data: bytes, expect_type: int | None = None, key: bytes | None = None, rx_ns: int = 0) -> Datagram:
    """Decode and validate one datagram; raises :class:`LcpError` (never anything else) on bad input."""
    n = len(data)
    if n < _HEADER.size + 4:
        raise LcpError("short", f"{n} bytes, a header and tag need {_HEADER.size + TAG_SIZE}")
    if n > MAX_DATAGRAM:
        raise LcpError("oversized", f"{n} bytes, the largest message is {MAX_DATAGRAM}")
    magic, version, mtype, seq, stamp = _HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise LcpError("magic", f"magic 0x{magic:04x}, expected 0x{MAGIC:04x}")
    if version != VERSION:
        hint = {1: f" (LCP v1 has no authentication: upgrade the sender to v{VERSION} and give both ends the same "
                   "key file)",
                2: f" (LCP v2 has no replay guard: upgrade the sender to v{VERSION}, whose sender times strictly "
                   "increase)"}.get(version, "")
        raise LcpError("version", f"version {version}, this end speaks {VERSION}{hint}")
    if n < _HEADER.size + TAG_SIZE:
        raise LcpError("short", f"{n} bytes, a header and tag need {_HEADER.size + TAG_SIZE}")
    if mtype not in PAYLOADS or (expect_type is not None and mtype != expect_type):
        raise LcpError("type", f"message type {mtype}" + (f", expected {expect_type}" if expect_type else ""))
    if n != SIZES[mtype]:
        raise LcpError("length", f"{n} bytes for message type {mtype}, expected {SIZES[mtype]}")
    body = memoryview(data)[: n - TAG_SIZE]
    if not hmac.compare_digest(_tag(key, body), bytes(memoryview(data)[n - TAG_SIZE:])):
        raise LcpError("auth", "tag mismatch: wrong key, no key, or altered in transit")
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
    return Datagram(mtype, seq, stamp, msg, rx_ns)


def seq_newer(seq: int, last: int) -> bool:
    """Serial-number order (RFC 1982 style, u32): is ``seq`` newer than ``last``?"""
    d = (seq - last) % SEQ_MOD
    return 0 < d < SEQ_MOD // 2


class StampClock:
    """A sender's timestamps: CLOCK_REALTIME in ns, strictly increasing (``max(now, last + 1)``), so that no
    two datagrams of one sender carry the same or a decreasing sender time (the receivers' replay guard)."""

    def __init__(self) -> None:
        self._last = 0
        self._lock = threading.Lock()

    def __call__(self) -> int:
        with self._lock:
            self._last = max(time.time_ns(), self._last + 1)
            return self._last


class NewestFilter:
    """Keeps the newest valid datagram of one link; counts every rejection by reason.

    A datagram is taken when it is valid (:func:`unpack`: tag under ``key``, format, values) and its
    sender time is strictly newer than the newest taken one and within ``window_ns`` of the
    receiver's CLOCK_REALTIME (the replay guard of the module docstring). Sequence numbers decide
    nothing: a restarted sender (sequence from 0) is taken at once, a recorded datagram never is.
    ``rx_ns`` (monotonic, the failsafe's clock) and ``wall_ns`` (CLOCK_REALTIME, the window's clock)
    are the arrival times, default now.
    """

    def __init__(self, expect_type: int, key: bytes | None = None, window_ns: int = DEFAULT_WINDOW_NS,
                 started_ns: int | None = None) -> None:
        """``started_ns``: the receiver's CLOCK_REALTIME when it started (the UDP receivers pass their start):
        a datagram stamped before it was recorded before this receiver existed, and is refused
        (``before_start``) even inside the window; None: no such bound."""
        if not 0 < window_ns <= MAX_WINDOW_NS:
            raise ValueError(f"NewestFilter.window_ns must be in (0, {MAX_WINDOW_NS}] (got {window_ns})")
        self.started_ns = started_ns
        self.expect_type = expect_type
        self.key = key
        self.window_ns = int(window_ns)
        self.latest: Datagram | None = None
        self.accepted = 0
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.first_errors: dict[str, str] = {}
        """Reason -> the message of its first rejection (for a one-time log line)."""

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        self.first_errors.setdefault(reason, f"LCP datagram rejected ({reason}): {detail}")

    def offer(self, data: bytes, rx_ns: int | None = None, wall_ns: int | None = None) -> Datagram | None:
        """Validate ``data`` (arrived at ``rx_ns`` monotonic / ``wall_ns`` realtime, default now); returns the
        datagram if it became the newest, else None (and counts why)."""
        rx_ns = time.monotonic_ns() if rx_ns is None else rx_ns
        wall_ns = time.time_ns() if wall_ns is None else wall_ns
        try:
            dg = unpack(data, self.expect_type, self.key, rx_ns)
        except LcpError as exc:
            self.rejected[exc.reason] += 1
            self.first_errors.setdefault(exc.reason, str(exc))
            return None
        last = self.latest
        if last is not None and dg.stamp_ns <= last.stamp_ns:
            self.rejected["replay"] += 1  # duplicates and reordering are normal: no log line
            return None
        if self.started_ns is not None and dg.stamp_ns < self.started_ns:
            self._reject("before_start", f"sender time {(self.started_ns - dg.stamp_ns) / 1e9:.3f} s before this "
                                         "receiver started: recorded earlier (a replay), or a sender clock behind")
            return None
        offset = dg.stamp_ns - wall_ns
        if offset < -self.window_ns:
            self._reject("stale_stamp", f"sender time {-offset / 1e9:.3f} s behind this host's clock (window "
                                        f"{self.window_ns / 1e9:g} s: a replay, or unsynchronised clocks)")
            return None
        if offset > self.window_ns:
            self._reject("future_stamp", f"sender time {offset / 1e9:.3f} s ahead of this host's clock (window "
                                         f"{self.window_ns / 1e9:g} s: synchronise the clocks, NTP/chrony)")
            return None
        self.latest = dg
        self.accepted += 1
        return dg
