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
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

from jugglerl.deploy.lcp import MODE_CTBR, MODE_HOVER, MSG_COMMAND, CommandMsg, Datagram
from jugglerl.deploy.mavlink_sink import TYPE_MASK_ATTITUDE, TYPE_MASK_CTBR, MavlinkSinkConfig
from jugglerl.deploy.security import LinkSecurity, allowed_sources, bind_address


class _Counts:
    def __init__(self) -> None:
        self.accepted = 0
        self.rejected = {"malformed": 0, "unsupported_type_mask": 0, "source": 0}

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
        ip = bind_address(host, "MAVLink command receiver")
        self.allow = allowed_sources(ip, security, "MAVLink command receiver")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((ip, port))
        self.sock.setblocking(False)
        self._parser = mavlink2.MAVLink(None)
        if security.key is not None:  # as a flight controller with signing on: unsigned messages are refused
            self._parser.signing.secret_key = security.key
            self._parser.signing.allow_unsigned_callback = lambda _mav, _msg_id: False
        self.max_thrust = max_thrust
        self.latest: Datagram | None = None
        self.filter = _Counts()
        self.heartbeats = 0

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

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
            try:
                msgs = self._parser.parse_buffer(data) or []
            except Exception:  # pymavlink raises its own error types on bad bytes
                self.filter.rejected["malformed"] += 1
                continue
            for m in msgs:
                kind = m.get_type()
                if kind == "BAD_DATA":  # e.g. a bad or missing signature
                    self.filter.rejected["malformed"] += 1
                    continue
                if kind == "HEARTBEAT":
                    self.heartbeats += 1
                elif kind == "SET_ATTITUDE_TARGET":
                    cmd = self._to_command(m)
                    if cmd is None:
                        self.filter.rejected["unsupported_type_mask"] += 1
                        continue
                    seq = 1 if self.latest is None else self.latest.seq + 1
                    self.latest = Datagram(MSG_COMMAND, seq, 0, cmd, time.monotonic_ns())
                    self.filter.accepted += 1
                    n += 1
                    if on_message is not None:
                        on_message(self.latest, time.time_ns())

    def close(self) -> None:
        self.sock.close()
