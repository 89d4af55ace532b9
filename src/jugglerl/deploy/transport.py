"""State and command transports: LCP over UDP, and a deliberately conventional baseline (JSON lines over TCP).

Both carry the same content (``lcp.StateMsg``) and keep only the newest state by sequence number.
Receivers are non-blocking: ``fileno()`` for ``select``, ``drain()`` reads what is waiting (at most
``MAX_DRAIN`` datagrams per call, so a flood cannot stall the control loop). Receivers accept only
the source addresses their :class:`~jugglerl.deploy.security.LinkSecurity` allows (others are
counted as ``source``) and LCP receivers check the MAC tag under its key. Open them by URL through
:mod:`jugglerl.deploy.endpoints`.

The baseline ships state the way a middleware bridge does: one self-describing message per update
(a ``nav_msgs/Odometry``-like JSON object with a header, frame ids, pose and twist with their 6x6
covariances, and the ball as point + twist), newline-delimited over one TCP stream with default
socket options (Nagle on), decoded with ``json.loads``. It is the comparison point for LCP's
latency (``jugglerl deploy bench transport``), not something to deploy: it has no authentication.
"""

from __future__ import annotations

import json
import math
import select
import socket
import time

from jugglerl.deploy.lcp import MAX_DATAGRAM, MSG_STATE, SEQ_MOD, Datagram, NewestFilter, StampClock, StateMsg, pack
from jugglerl.deploy.security import LinkSecurity, allowed_sources, bind_address, resolve_host

MAX_DRAIN = 256
"""Most datagrams one ``drain()`` reads (the rest wait for the next call)."""
MAX_LINE = 8192
"""Longest baseline JSON line kept, bytes."""


def bind_udp(ip: str, port: int, what: str) -> socket.socket:
    """A non-blocking UDP socket bound to ``ip:port`` (no ``SO_REUSEADDR``: no other socket can share the
    port and read its datagrams); ValueError naming ``what`` if the port cannot be bound (in use, not
    permitted, out of range)."""
    if not 0 <= port <= 65535:
        raise ValueError(f"{what}: port {port} is not in 0..65535")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((ip, port))
    except OSError as exc:
        sock.close()
        raise ValueError(f"{what}: cannot bind {ip}:{port}: {exc.strerror or exc}") from None
    sock.setblocking(False)
    return sock


def connect_udp(host: str, port: int, what: str) -> socket.socket:
    """A UDP socket connected to ``host:port`` (a sender); ValueError naming ``what`` on a bad address."""
    if not 1 <= port <= 65535:
        raise ValueError(f"{what}: port {port} is not in 1..65535 (a sender needs the receiver's port)")
    ip = resolve_host(host, what)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.connect((ip, port))
    except OSError as exc:
        sock.close()
        raise ValueError(f"{what}: cannot send to {ip}:{port}: {exc.strerror or exc}") from None
    return sock


class LcpUdpSender:
    """Sends LCP messages to ``host:port`` over UDP with its own sequence counter, tagged under ``key``, each
    stamped with a strictly increasing sender time (``lcp.StampClock``; the receivers' replay guard)."""

    def __init__(self, host: str, port: int, key: bytes | None = None) -> None:
        self.sock = connect_udp(host, port, "LCP sender")
        self.key = key
        self.seq = 0
        self.refused = 0
        self.clock = StampClock()

    def send(self, msg, stamp_ns: int | None = None) -> None:
        """Send ``msg`` (StateMsg or CommandMsg) stamped ``stamp_ns`` (default: the next ``clock`` time); a
        receiver that is not up yet is counted in ``refused``."""
        self.send_raw(pack(msg, self.seq, self.clock() if stamp_ns is None else stamp_ns, self.key))
        self.seq = (self.seq + 1) % SEQ_MOD

    def send_raw(self, data: bytes) -> None:
        try:
            self.sock.send(data)
        except ConnectionRefusedError:  # ICMP port unreachable from an earlier datagram: nobody listening
            self.refused += 1

    def close(self) -> None:
        self.sock.close()


class LcpUdpReceiver:
    """Bound non-blocking UDP socket; keeps the newest valid message of ``msg_type``.

    ``port`` 0 picks a free port (see ``address``). Datagrams from addresses ``security`` does not
    allow, with a bad tag, replayed (``lcp.NewestFilter``'s replay guard, window
    ``security.max_clock_offset``) or otherwise invalid are counted in ``filter.rejected`` and never raise.
    """

    def __init__(self, host: str, port: int, msg_type: int = MSG_STATE,
                 security: LinkSecurity | None = None) -> None:
        security = security or LinkSecurity()
        ip = bind_address(host, "LCP receiver")
        self.allow = allowed_sources(ip, security, "LCP receiver")
        self.sock = bind_udp(ip, port, "LCP receiver")
        self.filter = NewestFilter(msg_type, key=security.key, window_ns=security.window_ns,
                                   started_ns=time.time_ns())
        self.last_rx_ns = 0
        self._buf = bytearray(MAX_DATAGRAM + 1)  # one extra byte detects oversized datagrams

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    @property
    def latest(self) -> Datagram | None:
        return self.filter.latest

    def drain(self, on_message=None) -> int:
        """Read the waiting datagrams (at most ``MAX_DRAIN``); returns how many became the newest.
        ``on_message(dg, rx_wall_ns)`` is called for each accepted one (receive time on CLOCK_REALTIME)."""
        new = 0
        for _ in range(MAX_DRAIN):
            try:
                n, addr = self.sock.recvfrom_into(self._buf)
            except (BlockingIOError, InterruptedError):
                return new
            except OSError:  # e.g. ICMP port unreachable surfacing on a UDP socket
                return new
            rx_ns = time.time_ns()
            if addr[0] not in self.allow:
                self.filter.rejected["source"] += 1
                self.filter.first_errors.setdefault("source", f"from {addr[0]}, which is not an allowed source "
                                                    f"({', '.join(sorted(self.allow))}; --allow)")
                continue
            dg = self.filter.offer(bytes(self._buf[:n]), wall_ns=rx_ns)
            if dg is not None:
                new += 1
                self.last_rx_ns = rx_ns
                if on_message is not None:
                    on_message(dg, rx_ns)
        return new

    def close(self) -> None:
        self.sock.close()


# ------------------------------------------------------------------------------------------------
# Baseline: self-describing JSON over TCP

def _vec(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def state_to_json(msg: StateMsg, seq: int, stamp_ns: int) -> bytes:
    """One baseline message (Odometry-like JSON object + newline)."""
    zero_cov = [0.0] * 36
    w, x, y, z = msg.quat
    header = {"seq": seq, "stamp": {"secs": stamp_ns // 1_000_000_000, "nsecs": stamp_ns % 1_000_000_000},
              "frame_id": "world"}
    obj = {
        "header": header,
        "child_frame_id": "drone/base_link",
        "pose": {"pose": {"position": _vec(msg.pos), "orientation": {"x": x, "y": y, "z": z, "w": w}},
                 "covariance": zero_cov},
        "twist": {"twist": {"linear": _vec(msg.vel), "angular": _vec(msg.omega)}, "covariance": zero_cov},
        "ball": {"header": header, "child_frame_id": "ball", "point": _vec(msg.ball_pos),
                 "twist": {"linear": _vec(msg.ball_vel), "angular": _vec((0.0, 0.0, 0.0))},
                 "covariance": zero_cov},
    }
    return (json.dumps(obj) + "\n").encode()


def state_from_json(line: bytes) -> tuple[StateMsg, int, int]:
    """Parse one baseline message -> (state, seq, stamp_ns); ValueError on anything malformed."""
    try:
        obj = json.loads(line)
        h = obj["header"]
        p, q = obj["pose"]["pose"]["position"], obj["pose"]["pose"]["orientation"]
        tw, b = obj["twist"]["twist"], obj["ball"]

        def v3(d):
            return (float(d["x"]), float(d["y"]), float(d["z"]))

        msg = StateMsg(v3(p), (float(q["w"]), float(q["x"]), float(q["y"]), float(q["z"])), v3(tw["linear"]),
                       v3(tw["angular"]), v3(b["point"]), v3(b["twist"]["linear"]))
        seq = int(h["seq"])
        stamp = int(h["stamp"]["secs"]) * 1_000_000_000 + int(h["stamp"]["nsecs"])
    except (KeyError, TypeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed baseline message: {type(exc).__name__}") from None
    if not all(math.isfinite(v) for v in msg.values()):
        raise ValueError("malformed baseline message: non-finite value")
    return msg, seq, stamp


class BaselineTcpSender:
    """Connects to a :class:`BaselineTcpReceiver` and writes one JSON line per state."""

    def __init__(self, host: str, port: int, timeout: float = 5.0, nodelay: bool = False) -> None:
        give_up = time.monotonic() + timeout
        while True:  # the receiver may not be listening yet
            try:
                self.sock = socket.create_connection((resolve_host(host, "baseline sender"), port),
                                                     timeout=timeout)
                break
            except ConnectionRefusedError:
                if time.monotonic() > give_up:
                    raise
                time.sleep(0.05)
        if nodelay:  # not the default: a tuned variant, measured for comparison
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.seq = 0

    def send(self, msg: StateMsg, stamp_ns: int | None = None) -> None:
        stamp_ns = time.time_ns() if stamp_ns is None else stamp_ns
        self.sock.sendall(state_to_json(msg, self.seq, stamp_ns))
        self.seq += 1

    def close(self) -> None:
        self.sock.close()


class _Counts:
    """Accepted/rejected counters with the interface of ``lcp.NewestFilter`` (for the runtime)."""

    def __init__(self) -> None:
        self.accepted = 0
        self.rejected = {"malformed": 0, "stale_seq": 0, "source": 0}

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


class BaselineTcpReceiver:
    """Listens on ``host:port``, accepts one sender, keeps the newest state by sequence number.

    Same receive interface as :class:`LcpUdpReceiver` (``fileno``, ``drain``, ``latest``, ``filter``),
    so the runtime can run on it (``jugglerl deploy run --state json+tcp://...``).
    """

    def __init__(self, host: str, port: int, security: LinkSecurity | None = None) -> None:
        ip = bind_address(host, "baseline receiver")
        self.allow = allowed_sources(ip, security or LinkSecurity(), "baseline receiver")
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            if not 0 <= port <= 65535:
                raise OSError(0, f"port {port} is not in 0..65535")
            self.server.bind((ip, port))
        except OSError as exc:
            self.server.close()
            raise ValueError(f"baseline receiver: cannot bind {ip}:{port}: {exc.strerror or exc}") from None
        self.server.listen(1)
        self.conn: socket.socket | None = None
        self._pending = b""
        self.latest: Datagram | None = None
        self.filter = _Counts()
        self.last_rx_ns = 0

    @property
    def accepted(self) -> int:
        return self.filter.accepted

    @property
    def address(self) -> tuple[str, int]:
        return self.server.getsockname()

    def accept(self, timeout: float = 5.0) -> None:
        """Wait up to ``timeout`` s for a connection from an allowed address (others are closed and
        counted); TimeoutError if none came."""
        give_up = time.monotonic() + timeout
        while not self._accept_waiting():
            left = give_up - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"baseline receiver: no allowed sender connected within {timeout} s")
            select.select([self.server], [], [], left)

    def _accept_waiting(self) -> bool:
        """Accept the waiting connections without blocking; True once an allowed one is kept."""
        while select.select([self.server], [], [], 0)[0]:
            conn, addr = self.server.accept()
            if addr[0] in self.allow:
                self.conn = conn
                self.conn.setblocking(False)
                return True
            conn.close()
            self.filter.rejected["source"] += 1
        return False

    def fileno(self) -> int:
        return self.conn.fileno() if self.conn is not None else self.server.fileno()

    def drain(self, on_message=None) -> int:
        """Read everything waiting (accepting the sender first if it is connecting); never blocks."""
        if self.conn is None and not self._accept_waiting():
            return 0
        new = 0
        for _ in range(MAX_DRAIN):
            try:
                chunk = self.conn.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if not chunk:
                break
            self._pending += chunk
            if len(self._pending) > MAX_LINE * MAX_DRAIN:  # a flood or a line that never ends: drop it
                self._pending = self._pending[-MAX_LINE:]
        rx_ns = time.time_ns()
        rx_mono = time.monotonic_ns()
        *lines, self._pending = self._pending.split(b"\n")
        for line in lines:
            try:
                msg, seq, stamp = state_from_json(line)
            except ValueError:
                self.filter.rejected["malformed"] += 1
                continue
            if self.latest is not None and seq <= self.latest.seq:
                self.filter.rejected["stale_seq"] += 1
                continue
            self.latest = Datagram(MSG_STATE, seq, stamp, msg, rx_mono)
            self.filter.accepted += 1
            self.last_rx_ns = rx_ns
            new += 1
            if on_message is not None:
                on_message(self.latest, rx_ns)
        return new

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.server.close()
