"""The transport registry: every role opens its transports by URL scheme, and names the valid ones."""

from __future__ import annotations

import math
import time

import pytest

from jugglerl.deploy.endpoints import (
    COMMAND_SINKS,
    COMMAND_SOURCES,
    STATE_SINKS,
    STATE_SOURCES,
    open_command_sink,
    open_command_source,
    open_state_sink,
    open_state_source,
)
from jugglerl.deploy.lcp import MODE_CTBR, MODE_HOVER, MSG_COMMAND, CommandMsg, Datagram
from jugglerl.deploy.security import LinkSecurity

KEY = bytes(range(32))


@pytest.mark.parametrize(("opener", "registry"), [
    (open_state_source, STATE_SOURCES), (open_state_sink, STATE_SINKS),
    (open_command_sink, COMMAND_SINKS), (open_command_source, COMMAND_SOURCES)])
def test_unknown_scheme_fails_naming_the_roles_valid_schemes(opener, registry):
    with pytest.raises(ValueError) as err:
        opener("udp://127.0.0.1:1")
    for scheme in registry:
        assert f"{scheme}://HOST:PORT" in str(err.value)


def test_registries_list_every_transport_of_each_role():
    assert set(STATE_SOURCES) == set(STATE_SINKS) == {"lcp", "json+tcp"}
    assert set(COMMAND_SINKS) == set(COMMAND_SOURCES) == {"lcp", "mavlink"}


def _drain_until(rx, n: int, seconds: float = 2.0) -> None:
    give_up = time.monotonic() + seconds
    while rx.filter.accepted < n and time.monotonic() < give_up:
        rx.drain()
        time.sleep(0.005)


def test_mavlink_command_source_decodes_what_the_mavlink_sink_sends_signed():
    """``mavlink://`` as a command source (the twin as flight controller) through the registry: CTBR and the
    hover's level attitude come back in jugglerl's frames; unsigned or wrongly signed messages are refused."""
    sec = LinkSecurity(KEY)
    rx = open_command_source("mavlink://127.0.0.1:0", sec, max_thrust=40.0)
    port = rx.address[1]
    sink = open_command_sink(f"mavlink://127.0.0.1:{port}", sec, max_thrust=40.0)
    seen: list[Datagram] = []
    try:
        assert rx.latest is None
        sink.send(CommandMsg(12.0, (0.5, -0.25, 1.0)))
        _drain_until(rx, 1)
        assert rx.drain(lambda dg, _ns: seen.append(dg)) == 0  # nothing new
        dg = rx.latest
        assert isinstance(dg, Datagram) and dg.msg_type == MSG_COMMAND and dg.seq == 1 and dg.rx_ns > 0
        assert dg.msg.mode == MODE_CTBR and dg.msg.thrust == pytest.approx(12.0, rel=1e-6)
        assert dg.msg.rates == pytest.approx((0.5, -0.25, 1.0), rel=1e-6)
        yaw = 0.7
        sink.send(CommandMsg(10.0, (0.0, 0.0, 0.0), (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)), MODE_HOVER))
        give_up = time.monotonic() + 2.0
        while not seen and time.monotonic() < give_up:
            rx.drain(lambda dg, _ns: seen.append(dg))
            time.sleep(0.005)
        assert seen and seen[-1] is rx.latest and rx.latest.seq == 2
        assert rx.latest.msg.mode == MODE_HOVER
        assert rx.latest.msg.quat == pytest.approx((math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)), abs=1e-6)
        assert rx.heartbeats >= 1
        for bad in (LinkSecurity(), LinkSecurity(b"y" * 32)):  # unsigned, wrong key
            other = open_command_sink(f"mavlink://127.0.0.1:{port}", bad, max_thrust=40.0)
            other.send(CommandMsg(30.0, (3.0, 3.0, 3.0)))
            other.close()
        time.sleep(0.05)
        rx.drain()
        assert rx.latest.seq == 2 and rx.filter.rejected["malformed"] >= 2
    finally:
        sink.close()
        rx.close()
