"""One way to open a transport: a URL scheme looked up in one registry, with one :class:`LinkSecurity`.

``deploy run``, the twin, the fake vehicle and the deploy benchmarks all open their sockets here,
so authentication and source filtering are applied in one place.

========== ================================= ======================================================
scheme     roles                             what
========== ================================= ======================================================
lcp        state source/sink, command        LCP v3 over UDP (MAC-tagged, ``deploy/lcp.py``)
           source/sink
json+tcp   state source/sink                 baseline JSON lines over TCP (comparisons only; no
                                             authentication, source filtering only)
mavlink    command sink/source               MAVLink 2 SET_ATTITUDE_TARGET over UDP, signed with
                                             the key (``deploy/mavlink_sink.py``; the source, the
                                             twin as flight controller: ``deploy/mavlink_source.py``)
========== ================================= ======================================================

URLs are ``scheme://HOST:PORT``; receivers bind HOST (an explicit interface, never a wildcard),
senders send to it. A new transport is one class with the role's Protocol and one registry line; a
scheme that is not in a role's registry is a ``ValueError`` listing the role's valid schemes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol
from urllib.parse import urlparse

from jugglerl.deploy.lcp import MSG_COMMAND, MSG_STATE, CommandMsg, Datagram, StateMsg
from jugglerl.deploy.security import LinkSecurity


class Source(Protocol):
    """A non-blocking receiver of the newest message (state or command).

    ``latest``: the newest accepted ``lcp.Datagram`` (``rx_ns``: its arrival, receiver monotonic
    clock) or None; ``filter``: counters ``accepted``, ``rejected`` (reason -> count) and
    ``rejected_total``.
    """

    latest: Datagram | None
    filter: object

    def fileno(self) -> int:
        """For ``select``."""

    def drain(self, on_message: Callable[[Datagram, int], None] | None = None) -> int:
        """Read what is waiting without blocking; returns how many messages became the newest."""

    def close(self) -> None:
        """Close the socket."""


StateSource = Source
"""What ``deploy run`` reads state from."""
CommandSource = Source
"""What the twin reads commands from."""


class StateSink(Protocol):
    """Sends vehicle state (the twin, the fake vehicle, a mocap bridge)."""

    def send(self, msg: StateMsg, stamp_ns: int | None = None) -> None:
        """Send one state (``stamp_ns``: sender timestamp, default now)."""

    def close(self) -> None:
        """Close the socket."""


class CommandSink(Protocol):
    """Sends commands to the vehicle (``deploy run``)."""

    def send(self, cmd: CommandMsg) -> None:
        """Send one command."""

    def close(self) -> None:
        """Close the socket."""


@dataclass(frozen=True)
class Endpoint:
    """A parsed ``scheme://HOST:PORT`` URL."""

    scheme: str
    """A registry scheme (``lcp``, ``json+tcp``, ``mavlink``)."""
    host: str
    """Host name or IP (bound by receivers, sent to by senders)."""
    port: int
    """Port number (0 for a receiver: any free port)."""
    url: str
    """The original string."""


def parse_endpoint(url: str, schemes: tuple[str, ...] | list[str]) -> Endpoint:
    """Parse ``scheme://HOST:PORT``; ValueError naming the bad part and the valid schemes."""
    u = urlparse(url)
    valid = ", ".join(f"{s}://HOST:PORT" for s in schemes)
    if u.scheme not in schemes:
        raise ValueError(f"endpoint {url!r}: scheme must be one of {valid}")
    try:
        port = u.port
    except ValueError:
        port = None
    if u.hostname and ":" in u.hostname:
        raise ValueError(f"endpoint {url!r}: IPv6 addresses are not supported; give an IPv4 address or name")
    if not u.hostname or port is None or u.path not in ("", "/") or u.query or u.fragment or u.username:
        raise ValueError(f"endpoint {url!r}: expected {u.scheme}://HOST:PORT (PORT in 0..65535)")
    return Endpoint(u.scheme, u.hostname, port, url)


# ------------------------------------------------------------------------------------------------
# the registry: scheme -> factory(endpoint, security, **options), per role

def _lcp_source(msg_type: int):
    def make(ep: Endpoint, sec: LinkSecurity, **_: object) -> Source:
        from jugglerl.deploy.transport import LcpUdpReceiver

        return LcpUdpReceiver(ep.host, ep.port, msg_type, sec)

    return make


def _lcp_sender(ep: Endpoint, sec: LinkSecurity, **_: object):
    from jugglerl.deploy.transport import LcpUdpSender

    return LcpUdpSender(ep.host, ep.port, key=sec.key)


def _lcp_command_sink(ep: Endpoint, sec: LinkSecurity, **_: object) -> CommandSink:
    from jugglerl.deploy.runtime import LcpCommandSink

    return LcpCommandSink(ep.host, ep.port, key=sec.key)


def _json_source(ep: Endpoint, sec: LinkSecurity, **_: object) -> Source:
    from jugglerl.deploy.transport import BaselineTcpReceiver

    return BaselineTcpReceiver(ep.host, ep.port, sec)


def _json_sink(ep: Endpoint, sec: LinkSecurity, timeout: float = 5.0, nodelay: bool = False,
               **_: object) -> StateSink:
    from jugglerl.deploy.transport import BaselineTcpSender

    return BaselineTcpSender(ep.host, ep.port, timeout=timeout, nodelay=nodelay)


def _mavlink_sink(ep: Endpoint, sec: LinkSecurity, max_thrust: float | None = None,
                  hover_thrust: float | None = None, **_: object) -> CommandSink:
    from jugglerl.deploy.mavlink_sink import MavlinkSink, MavlinkSinkConfig

    cfg = MavlinkSinkConfig(hover_thrust=hover_thrust)
    if max_thrust is not None:
        cfg = MavlinkSinkConfig(max_thrust=max_thrust, hover_thrust=hover_thrust)
    return MavlinkSink(ep.host, ep.port, cfg, key=sec.key)


def _mavlink_source(ep: Endpoint, sec: LinkSecurity, max_thrust: float | None = None, **_: object) -> Source:
    from jugglerl.deploy.mavlink_sink import MavlinkSinkConfig
    from jugglerl.deploy.mavlink_source import MavlinkCommandReceiver

    thrust = MavlinkSinkConfig().max_thrust if max_thrust is None else max_thrust
    return MavlinkCommandReceiver(ep.host, ep.port, max_thrust=thrust, security=sec)


STATE_SOURCES: dict[str, Callable[..., Source]] = {"lcp": _lcp_source(MSG_STATE), "json+tcp": _json_source}
"""Scheme -> state receiver factory (``deploy run --state``)."""
STATE_SINKS: dict[str, Callable[..., StateSink]] = {"lcp": _lcp_sender, "json+tcp": _json_sink}
"""Scheme -> state sender factory (the twin's and the fake vehicle's ``--state``)."""
COMMAND_SINKS: dict[str, Callable[..., CommandSink]] = {"lcp": _lcp_command_sink, "mavlink": _mavlink_sink}
"""Scheme -> command sender factory (``deploy run --command``)."""
COMMAND_SOURCES: dict[str, Callable[..., Source]] = {"lcp": _lcp_source(MSG_COMMAND), "mavlink": _mavlink_source}
"""Scheme -> command receiver factory (the twin's ``--command``)."""


def _open(registry: dict, url: str, security: LinkSecurity | None, options: dict):
    ep = parse_endpoint(url, tuple(registry))
    return registry[ep.scheme](ep, security or LinkSecurity(), **options)


def open_state_source(url: str, security: LinkSecurity | None = None, **options) -> Source:
    """Bind a state receiver for ``url`` (``lcp://``, ``json+tcp://``)."""
    return _open(STATE_SOURCES, url, security, options)


def open_state_sink(url: str, security: LinkSecurity | None = None, **options) -> StateSink:
    """A state sender to ``url`` (``lcp://``, ``json+tcp://``; options: ``timeout``, ``nodelay``)."""
    return _open(STATE_SINKS, url, security, options)


def open_command_sink(url: str, security: LinkSecurity | None = None, **options) -> CommandSink:
    """A command sender to ``url`` (``lcp://``, ``mavlink://``; options ``max_thrust`` and ``hover_thrust``, the
    vehicle's m g that ``max_thrust`` is checked against, for MAVLink)."""
    return _open(COMMAND_SINKS, url, security, options)


def open_command_source(url: str, security: LinkSecurity | None = None, **options) -> Source:
    """Bind a command receiver for ``url`` (``lcp://``, ``mavlink://``; option ``max_thrust`` for MAVLink)."""
    return _open(COMMAND_SOURCES, url, security, options)
