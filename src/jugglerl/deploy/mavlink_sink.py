"""MAVLink command sink: ``SET_ATTITUDE_TARGET`` with body rates and normalised thrust (PX4, ArduPilot).

Messages are encoded with pymavlink's MAVLink 2 ``common`` dialect and sent over UDP to the flight
controller or a router (``mavlink://HOST:PORT``; MAVROS / mavlink-router bridge UDP to a serial
link). A ``HEARTBEAT`` (onboard controller) goes out once a second, as PX4 offboard mode expects.

Frames: jugglerl's world is z-up (x forward/north, y left) and its body frame FLU; MAVLink uses
NED / FRD. The two are related by a rotation of pi about x, so body rates become (p, -q, -r) and a
level attitude with jugglerl yaw psi becomes the NED quaternion (cos(-psi/2), 0, 0, sin(-psi/2)).

* CTBR command: ``type_mask`` = ATTITUDE_IGNORE (128), body rates set, thrust = N / ``max_thrust``.
* Hover (failsafe): ``type_mask`` = the three body-rate IGNORE bits (7), level attitude quaternion,
  hover thrust.

Signing: given the pre-shared key (``--key``, 32 bytes), every message is MAVLink 2 signed
(pymavlink's ``MAVLinkSigning``: SHA-256 signature, 48-bit timestamp in 10 us units since
2015-01-01, link id ``MavlinkSinkConfig.link_id``); the timestamp follows the wall clock (it is set to
``max(last + 1, now)`` before every message), so a receiver's replay guard accepts a restarted sink
at once and refuses recorded messages. Give the flight controller the same key (PX4:
``SETUP_SIGNING`` / the ``MAV_x_SIGN`` parameters; ArduPilot: Mission Planner's signing page) and make
it reject unsigned messages; then only the key holder can command the vehicle.

Numbers that reach the flight controller are bounded: ``max_thrust`` must be finite and put the
hover thrust at a plausible fraction of it (``HOVER_FRACTION``, :func:`check_max_thrust`), thrust is
clipped to [0, 1], body rates to +-``max_rate``, and a non-finite command is refused (ValueError).
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field

from jugglerl.deploy.lcp import MODE_HOVER, CommandMsg
from jugglerl.params import QuadParams
from jugglerl.task.interface import max_collective_thrust

TYPE_MASK_CTBR = 128
"""ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE: follow body rates and thrust."""
TYPE_MASK_ATTITUDE = 1 | 2 | 4
"""Body roll/pitch/yaw rate IGNORE bits: follow the attitude quaternion and thrust."""
HOVER_FRACTION = (0.15, 0.8)
"""Plausible hover thrust / max thrust of a multirotor (m g / ``max_thrust``): below, the thrust scale is
so large that every command is near zero throttle; above, the vehicle can hardly climb."""
MAX_THRUST_LIMIT = 10_000.0
"""Largest ``max_thrust`` accepted, N (a heavy-lift octocopter is ~1000 N)."""


def check_max_thrust(max_thrust: float, hover_thrust: float | None = None, what: str = "max_thrust") -> float:
    """``max_thrust`` (N) if it is a finite thrust scale in (0, ``MAX_THRUST_LIMIT``] and, given the vehicle's
    ``hover_thrust`` (m g, N), hover_thrust / max_thrust is within ``HOVER_FRACTION``; ValueError naming
    ``what`` otherwise."""
    try:
        v = float(max_thrust)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number of newtons (got {max_thrust!r})") from None
    if not (math.isfinite(v) and 0 < v <= MAX_THRUST_LIMIT):
        raise ValueError(f"{what} must be a finite thrust in (0, {MAX_THRUST_LIMIT:g}] N (got {max_thrust})")
    if hover_thrust is not None:
        lo, hi = HOVER_FRACTION
        frac = hover_thrust / v
        if not lo <= frac <= hi:
            raise ValueError(f"{what} {v:g} N puts the hover thrust ({hover_thrust:.3g} N, m g) at {frac:.3g} of "
                             f"full throttle; a multirotor hovers at {lo:g}-{hi:g}: give a max thrust between "
                             f"{hover_thrust / hi:.3g} and {hover_thrust / lo:.3g} N")
    return v


@dataclass(frozen=True)
class MavlinkSinkConfig:
    """MAVLink identities and the thrust normalisation."""

    max_thrust: float = field(default_factory=lambda: max_collective_thrust(QuadParams()))
    """Collective thrust (N) that maps to MAVLink thrust 1.0 (default: 4 rotors at Omega_max of the
    default QuadParams, 39.7 N; ``deploy run`` passes the task's airframe)."""
    source_system: int = 1
    """Our MAVLink system id (same vehicle as the flight controller)."""
    source_component: int = 191
    """Our component id (MAV_COMP_ID_ONBOARD_COMPUTER = 191)."""
    target_system: int = 1
    """Flight controller system id."""
    target_component: int = 1
    """Flight controller component id (autopilot = 1)."""
    heartbeat_period: float = 1.0
    """Seconds between HEARTBEATs."""
    link_id: int = 0
    """MAVLink 2 signing link id (0-255)."""
    hover_thrust: float | None = None
    """The vehicle's hover thrust m g, N: if given, ``max_thrust`` is checked against it (``HOVER_FRACTION``)."""
    max_rate: float = 35.0
    """Body rate targets are clipped to +- this, rad/s (2000 deg/s)."""

    def __post_init__(self) -> None:
        check_max_thrust(self.max_thrust, self.hover_thrust, "MavlinkSinkConfig.max_thrust")
        for name in ("source_system", "source_component", "target_system", "target_component", "link_id"):
            if not 0 <= getattr(self, name) <= 255:
                raise ValueError(f"MavlinkSinkConfig.{name} must be in [0, 255]")
        if not (math.isfinite(self.heartbeat_period) and 0 < self.heartbeat_period <= 10):
            raise ValueError(f"MavlinkSinkConfig.heartbeat_period must be in (0, 10] s (got {self.heartbeat_period})")
        if not (math.isfinite(self.max_rate) and 0 < self.max_rate <= 100):
            raise ValueError(f"MavlinkSinkConfig.max_rate must be in (0, 100] rad/s (got {self.max_rate})")


def level_quat_ned(quat_wxyz: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Level attitude (roll = pitch = 0) keeping the yaw of ``quat_wxyz`` (z-up world), as an NED quaternion."""
    w, x, y, z = quat_wxyz
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (math.cos(-yaw / 2.0), 0.0, 0.0, math.sin(-yaw / 2.0))


SIGNING_EPOCH_S = 1420070400
"""2015-01-01T00:00:00Z, the MAVLink 2 signing timestamp epoch."""


def signing_timestamp(now_s: float | None = None) -> int:
    """MAVLink 2 signing timestamp: 10 us units since ``SIGNING_EPOCH_S``."""
    now_s = time.time() if now_s is None else now_s
    return int((now_s - SIGNING_EPOCH_S) * 100_000)


class MavlinkSink:
    """Sends each command as SET_ATTITUDE_TARGET to ``host:port`` over UDP, signed when ``key`` is given."""

    def __init__(self, host: str, port: int, cfg: MavlinkSinkConfig | None = None, key: bytes | None = None) -> None:
        from pymavlink.dialects.v20 import common as mavlink2

        from jugglerl.deploy.security import KEY_BYTES
        from jugglerl.deploy.transport import connect_udp

        self.cfg = cfg or MavlinkSinkConfig()
        self.sock = connect_udp(host, port, "MAVLink sink")
        self._mav = mavlink2.MAVLink(None, srcSystem=self.cfg.source_system, srcComponent=self.cfg.source_component)
        self.signed = key is not None
        if key is not None:
            if len(key) != KEY_BYTES:
                raise ValueError(f"MAVLink signing key must be {KEY_BYTES} bytes (got {len(key)})")
            sig = self._mav.signing
            sig.secret_key = bytes(key)
            sig.link_id = self.cfg.link_id
            sig.timestamp = signing_timestamp()
            sig.sign_outgoing = True
        self._mavlink = mavlink2
        self._t0 = time.monotonic()
        self._last_heartbeat = -math.inf
        self.sent = 0

    def _send(self, msg) -> None:
        if self.signed:  # the signing timestamp follows the wall clock (a receiver's replay guard)
            sig = self._mav.signing
            sig.timestamp = max(sig.timestamp + 1, signing_timestamp())
        with contextlib.suppress(ConnectionRefusedError):  # nobody listening yet (ICMP); keep streaming
            self.sock.send(msg.pack(self._mav))

    def send(self, cmd: CommandMsg) -> None:
        """Send ``cmd`` (see the module docstring); ValueError, and nothing sent, if it holds NaN or inf."""
        if not all(math.isfinite(v) for v in cmd.values()):
            raise ValueError(f"MAVLink sink: refusing to send a non-finite command {cmd}")
        now = time.monotonic()
        m = self._mavlink
        if now - self._last_heartbeat >= self.cfg.heartbeat_period:
            self._send(m.MAVLink_heartbeat_message(m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0,
                                                   m.MAV_STATE_ACTIVE, 3))
            self._last_heartbeat = now
        thrust = min(max(cmd.thrust / self.cfg.max_thrust, 0.0), 1.0)
        boot_ms = int((now - self._t0) * 1000) & 0xFFFFFFFF
        c = self.cfg
        if cmd.mode == MODE_HOVER:
            msg = m.MAVLink_set_attitude_target_message(boot_ms, c.target_system, c.target_component,
                                                        TYPE_MASK_ATTITUDE, level_quat_ned(cmd.quat), 0.0, 0.0, 0.0,
                                                        thrust)
        else:
            p, q, r = (min(max(w, -c.max_rate), c.max_rate) for w in cmd.rates)
            msg = m.MAVLink_set_attitude_target_message(boot_ms, c.target_system, c.target_component,
                                                        TYPE_MASK_CTBR, (1.0, 0.0, 0.0, 0.0), p, -q, -r, thrust)
        self._send(msg)
        self.sent += 1

    def close(self) -> None:
        self.sock.close()
