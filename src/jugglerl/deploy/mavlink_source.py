"""MAVLink command source: receives SET_ATTITUDE_TARGET, as PX4 offboard would (the twin as the flight controller).

``jugglerl deploy run --command mavlink://HOST:PORT`` sends body rates + normalised thrust
(``deploy.mavlink_sink``); :class:`MavlinkCommandReceiver` binds that port (``mavlink://BIND:PORT``,
a command source of the ``deploy.endpoints`` registry), parses the datagrams with pymavlink, turns
each SET_ATTITUDE_TARGET back into a ``CommandMsg`` in jugglerl's frames and keeps the newest one,
with the receive interface of every command source (``fileno``, ``drain``, ``latest``, ``filter``).
Frames: NED/FRD -> z-up/FLU is a rotation of pi about x, so body rates (p, q, r) become (p, -q, -r)
and a quaternion (w, x, y, z) becomes (w, x, -y, -z). Thrust = MAVLink thrust x ``max_thrust`` (the
sink's normalisation). Type mask 128 (attitude ignored) is flown as CTBR; 7 (rates ignored) as the
attitude hold of the failsafe hover. Other messages (HEARTBEAT) are counted and ignored.

Signing (with a key): unsigned messages are refused, and the signature is checked before anything
else. Replay guard, the same rule as LCP's (``deploy.lcp``): per MAVLink 2 stream (link id, system,
component) the signing timestamp must be strictly newer than the stream's last accepted one
(``replay``) and within the freshness window (``LinkSecurity.max_clock_offset``) of this host's clock
(``stale_stamp`` / ``future_stamp``); pymavlink's own check (which records a stream's timestamp
before verifying the signature, and accepts any new stream after a receiver start) is replaced.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
import time
from collections.abc import Callable

from jugglerl.deploy.lcp import MODE_CTBR, MODE_HOVER, MSG_COMMAND, CommandMsg, Datagram
from jugglerl.deploy.mavlink_sink import (
    TYPE_MASK_ATTITUDE,
    TYPE_MASK_CTBR,
    MavlinkSinkConfig,
    check_max_thrust,
    signing_timestamp,
)
from jugglerl.deploy.security import LinkSecurity, allowed_sources, bind_address
from jugglerl.deploy.transport import bind_udp

_SIGN_TIME = struct.Struct("<IH")


class _Counts:
    def __init__(self) -> None:
        self.accepted = 0
        self.rejected = {"malformed": 0, "auth": 0, "replay": 0, "stale_stamp": 0, "future_stamp": 0, "before_start": 0,
                         "unsupported_type_mask": 0, "non_finite": 0, "source": 0}

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


class MavlinkCommandReceiver:
    """SET_ATTITUDE_TARGET on UDP ``host:port`` -> newest ``CommandMsg`` (see module docstring).

    ``latest``: an ``lcp.Datagram`` of type ``MSG_COMMAND`` with a running ``seq`` (1, 2, ...), no sender
    stamp (0) and its arrival time ``rx_ns`` (monotonic), or None before the first command.
    """

    def __init__(self, host: str, port: int, max_thrust: float = MavlinkSinkConfig().max_thrust,
                 security: LinkSecurity | None = None) -> None:
        from pymavlink.dialects.v20 import common as mavlink2

        security = security or LinkSecurity()
        self.max_thrust = check_max_thrust(max_thrust, what="MAVLink command receiver max_thrust")
        ip = bind_address(host, "MAVLink command receiver")
        self.allow = allowed_sources(ip, security, "MAVLink command receiver")
        self.sock = bind_udp(ip, port, "MAVLink command receiver")
        self._parser = mavlink2.MAVLink(None)
        self._header_len = mavlink2.HEADER_LEN_V1 + 2
        self._key = security.key
        self._window = max(1, security.window_ns // 10_000)  # signing timestamps count 10 us
        self._streams: dict[tuple[int, int, int], int] = {}
        self._started = signing_timestamp()
        """Signing time when this receiver started: a message stamped before it was recorded earlier."""
        self._why: str | None = None
        if security.key is not None:  # as a flight controller with signing on: unsigned messages are refused
            self._parser.signing.secret_key = security.key
            self._parser.signing.allow_unsigned_callback = lambda _mav, _msg_id: False
            self._parser.check_signature = self._check_signature
        self.latest: Datagram | None = None
        self.filter = _Counts()
        self.heartbeats = 0

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def _reset_parser(self) -> None:
        p = self._parser
        p.buf, p.buf_index, p.expected_length, p.have_prefix_error = bytearray(), 0, self._header_len, False

    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """The signature, then the replay guard (module docstring); the reason of a refusal in ``_why``."""
        digest = hashlib.sha256(self._key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            self._why = "auth"
            return False
        tlow, thigh = _SIGN_TIME.unpack(bytes(msgbuf[-12:-6]))
        stamp = tlow + (thigh << 32)
        stream = (msgbuf[-13], src_system, src_component)
        last = self._streams.get(stream)
        now = signing_timestamp()
        if last is not None and stamp <= last:
            self._why = "replay"
            return False
        if stamp < self._started:
            self._why = "before_start"
            return False
        if stamp < now - self._window:
            self._why = "stale_stamp"
            return False
        if stamp > now + self._window:
            self._why = "future_stamp"
            return False
        self._streams[stream] = stamp
        return True

    def _to_command(self, m) -> CommandMsg | None:
        thrust = float(m.thrust) * self.max_thrust
        if m.type_mask == TYPE_MASK_CTBR:
            return CommandMsg(thrust, (float(m.body_roll_rate), -float(m.body_pitch_rate), -float(m.body_yaw_rate)),
                              (1.0, 0.0, 0.0, 0.0), MODE_CTBR)
        if m.type_mask == TYPE_MASK_ATTITUDE:
            w, x, y, z = (float(v) for v in m.q)
            return CommandMsg(thrust, (0.0, 0.0, 0.0), (w, x, -y, -z), MODE_HOVER)
        return None

    def drain(self, on_message: Callable[[Datagram, int], None] | None = None) -> int:
        """Read every waiting datagram; returns how many commands were accepted. ``on_message(dg, rx_wall_ns)``
        is called for each accepted one (receive time on CLOCK_REALTIME)."""
        n = 0
        while True:
            try:
                data, addr = self.sock.recvfrom(4096)
            except BlockingIOError:
                return n
            if addr[0] not in self.allow:
                self.filter.rejected["source"] += 1
                continue
            self._why = None
            self._reset_parser()  # a datagram holds whole messages: no bytes carry over from the last one
            try:
                msgs = self._parser.parse_buffer(data) or []
            except Exception:  # pymavlink raises its own error types on bad bytes
                self.filter.rejected[self._why or "malformed"] += 1
                continue
            for m in msgs:
                kind = m.get_type()
                if kind == "BAD_DATA":  # e.g. a bad or missing signature, a replay
                    self.filter.rejected[self._why or "malformed"] += 1
                    self._why = None
                    continue
                if kind == "HEARTBEAT":
                    self.heartbeats += 1
                elif kind == "SET_ATTITUDE_TARGET":
                    cmd = self._to_command(m)
                    if cmd is None:
                        self.filter.rejected["unsupported_type_mask"] += 1
                        continue
                    if not all(math.isfinite(v) for v in cmd.values()):
                        self.filter.rejected["non_finite"] += 1
                        continue
                    seq = 1 if self.latest is None else self.latest.seq + 1
                    self.latest = Datagram(MSG_COMMAND, seq, 0, cmd, time.monotonic_ns())
                    self.filter.accepted += 1
                    n += 1
                    if on_message is not None:
                        on_message(self.latest, time.time_ns())

    def close(self) -> None:
        self.sock.close()
