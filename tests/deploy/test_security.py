"""Who can command the vehicle: source filtering, authentication, the twin's command port, keys, binds."""

from __future__ import annotations

import os
import socket
import time

import pytest

from jugglerl.cli import main
from jugglerl.deploy.lcp import MSG_COMMAND, CommandMsg, StateMsg, pack
from jugglerl.deploy.transport import LcpUdpReceiver

STATE = StateMsg((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                 (0.0, 0.0, 1.6), (0.0, 0.0, -2.0))
KEY = bytes(range(32))


def _sock_from(ip: str) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((ip, 0))
    return s


def _drain_for(rx, seconds: float = 0.3) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rx.drain()
        time.sleep(0.005)


def test_valid_state_from_another_address_is_refused_by_default():
    """A loopback receiver accepts only 127.0.0.1: another local address (another process) is refused."""
    rx = LcpUdpReceiver("127.0.0.1", 0)
    other = _sock_from("127.0.0.2")
    try:
        other.sendto(pack(STATE, 1), rx.address)
        _drain_for(rx)
        assert rx.latest is None
        assert rx.filter.rejected["source"] == 1
    finally:
        other.close()
        rx.close()


def test_forged_and_flooded_datagrams_never_replace_the_keyed_stream():
    from jugglerl.deploy.security import LinkSecurity

    rx = LcpUdpReceiver("127.0.0.1", 0, security=LinkSecurity(KEY))
    real, attacker = _sock_from("127.0.0.1"), _sock_from("127.0.0.1")
    try:
        real.sendto(pack(STATE, 1, key=KEY), rx.address)
        evil = StateMsg((1.5, 1.5, 3.0), STATE.quat, STATE.vel, STATE.omega, STATE.ball_pos, STATE.ball_vel)
        for burst in range(20):  # a flood of well-formed states without the key (or with another one)
            for seq in range(100):
                attacker.sendto(pack(evil, 10**6 + 100 * burst + seq, key=None if seq % 2 else b"x" * 32),
                                rx.address)
            real.sendto(pack(STATE, 2 + burst, key=KEY), rx.address)
            _drain_for(rx, 0.02)
            assert rx.latest.msg.pos == STATE.pos
        _drain_for(rx, 0.2)
        assert rx.latest.seq == 21 and rx.filter.accepted == 21
        assert rx.filter.rejected["auth"] == 2000
    finally:
        real.close()
        attacker.close()
        rx.close()


def test_drain_is_bounded_so_a_flood_cannot_stall_the_loop():
    from jugglerl.deploy.transport import MAX_DRAIN

    rx = LcpUdpReceiver("127.0.0.1", 0)
    s = _sock_from("127.0.0.1")
    try:
        for _ in range(MAX_DRAIN + 50):
            s.sendto(b"junk", rx.address)
        time.sleep(0.1)
        rx.drain()
        assert rx.filter.rejected_total == MAX_DRAIN
    finally:
        s.close()
        rx.close()


def test_twin_command_port_takes_only_authenticated_commands_from_allowed_addresses():
    from jugglerl.deploy.security import LinkSecurity
    from jugglerl.deploy.twin import SimVehicle, SimVehicleConfig

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    state_port = probe.getsockname()[1]
    twin = SimVehicle(SimVehicleConfig(seconds=1.0), f"lcp://127.0.0.1:{state_port}", "lcp://127.0.0.1:0",
                      LinkSecurity(KEY))
    cmd = CommandMsg(50.0, (3.0, 3.0, 0.0))
    s1, s2 = _sock_from("127.0.0.1"), _sock_from("127.0.0.2")
    try:
        addr = twin.rx.address
        s1.sendto(pack(cmd, 1), addr)  # no key
        s1.sendto(pack(cmd, 2, key=b"y" * 32), addr)  # wrong key
        s2.sendto(pack(cmd, 3, key=KEY), addr)  # right key, address not allowed
        _drain_for(twin.rx)
        assert twin.rx.latest is None
        assert twin.rx.filter.rejected["auth"] == 2 and twin.rx.filter.rejected["source"] == 1
        s1.sendto(pack(cmd, 4, key=KEY), addr)
        _drain_for(twin.rx)
        assert twin.rx.latest is not None and twin.rx.latest.msg_type == MSG_COMMAND
    finally:
        s1.close()
        s2.close()
        probe.close()
        twin.close()


def test_binds_are_explicit_and_non_loopback_receivers_need_their_senders_named():
    from jugglerl.deploy.endpoints import open_state_source
    from jugglerl.deploy.security import LinkSecurity

    for url in ("lcp://0.0.0.0:0", "json+tcp://0.0.0.0:0"):
        with pytest.raises(ValueError, match="refusing to bind 0.0.0.0"):
            open_state_source(url)
    LcpUdpReceiver("127.0.0.1", 0).close()  # loopback: fine
    with pytest.raises(ValueError, match="--allow"):
        open_state_source(f"lcp://{_non_loopback_ip()}:0")
    with pytest.raises(ValueError, match="cannot resolve host"):
        open_state_source("lcp://no-such-host.invalid:9000")
    with pytest.raises(ValueError, match="not an IP"):
        LinkSecurity(allow=("drone.local",))


def _non_loopback_ip() -> str:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.connect(("10.255.255.255", 1))  # no packet is sent; picks the outgoing interface
        ip = s.getsockname()[0]
    except OSError:
        ip = "127.0.0.1"
    finally:
        s.close()
    if ip.startswith("127."):
        pytest.skip("no non-loopback interface")
    return ip


def test_key_files_are_checked(tmp_path):
    from jugglerl.deploy.security import KEY_BYTES, read_key_file, write_key_file

    path = write_key_file(tmp_path / "k")
    assert os.stat(path).st_mode & 0o777 == 0o600 and len(read_key_file(path)) == KEY_BYTES
    with pytest.raises(FileExistsError):
        write_key_file(path)
    os.chmod(path, 0o644)
    with pytest.raises(ValueError, match="chmod 600"):
        read_key_file(path)
    short = tmp_path / "short"
    short.write_text("abcd")
    os.chmod(short, 0o600)
    with pytest.raises(ValueError, match="64 hex"):
        read_key_file(short)


def test_cli_requires_a_key_and_keygen_writes_one(tmp_path, capsys):
    base = ["deploy", "run", "--policy", str(tmp_path / "p.onnx"), "--state", "lcp://127.0.0.1:0",
            "--command", "lcp://127.0.0.1:9"]
    assert main(base) == 2
    err = capsys.readouterr().err
    assert "--key FILE is required" in err and err.count("\n") == 1
    assert main(["deploy", "keygen", "--out", str(tmp_path / "lcp.key")]) == 0
    assert main(["deploy", "keygen", "--out", str(tmp_path / "lcp.key")]) == 2  # no silent overwrite
    capsys.readouterr()
    assert main([*base, "--key", str(tmp_path / "lcp.key"), "--no-auth"]) == 2
    assert main(["deploy", "run", "--policy", "p.onnx", "--state", "udp://127.0.0.1:0", "--command",
                 "lcp://127.0.0.1:9", "--no-auth"]) == 2
    assert "lcp://HOST:PORT, json+tcp://HOST:PORT" in capsys.readouterr().err


def test_runtime_says_once_why_datagrams_are_rejected(onnx_path, caplog):
    import logging
    import struct
    import zlib

    from jugglerl.deploy.export import OnnxPolicy
    from jugglerl.deploy.runtime import Runtime
    from jugglerl.task.config import TaskConfig

    class Sink:
        def send(self, cmd):
            pass

        def close(self):
            pass

    rx = LcpUdpReceiver("127.0.0.1", 0)
    rt = Runtime(OnnxPolicy(onnx_path), rx, Sink(), TaskConfig.preset("real"))
    s = _sock_from("127.0.0.1")
    try:
        body = struct.pack("<HBBIQ", 0x4C4A, 1, 1, 1, 0) + struct.pack("<19f", *STATE.values())
        for _ in range(3):
            s.sendto(body + struct.pack("<I", zlib.crc32(body)), rx.address)  # a v1 peer
        _drain_for(rx)
        with caplog.at_level(logging.WARNING, logger="jugglerl.deploy"):
            rt.cycle()
            rt.cycle()
        lines = [r.getMessage() for r in caplog.records if "rejected" in r.getMessage()]
        assert len(lines) == 1 and "LCP v1 has no authentication" in lines[0]
    finally:
        s.close()
        rt.close()


def _tap() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _recorded(tap: socket.socket) -> list[bytes]:
    time.sleep(0.05)
    out = []
    while True:
        try:
            out.append(tap.recv(4096))
        except BlockingIOError:
            return out


@pytest.mark.parametrize("scheme", ["lcp", "mavlink"])
def test_twin_command_port_refuses_replayed_commands_and_takes_a_restarted_runtime(scheme):
    """An attacker records the runtime's commands and replays them to the twin after the runtime stops, and
    while a restarted runtime (LCP: sequence from 0; MAVLink: a new signing session) streams: every replay is
    refused, the restarted runtime is taken at once."""
    from jugglerl.deploy.endpoints import open_command_sink
    from jugglerl.deploy.security import LinkSecurity
    from jugglerl.deploy.twin import SimVehicle, SimVehicleConfig

    probe = _tap()
    twin = SimVehicle(SimVehicleConfig(seconds=1.0), f"lcp://127.0.0.1:{probe.getsockname()[1]}",
                      f"{scheme}://127.0.0.1:0", LinkSecurity(KEY))
    tap, attacker = _tap(), _sock_from("127.0.0.1")
    sec = LinkSecurity(KEY)
    try:
        first = open_command_sink(f"{scheme}://127.0.0.1:{tap.getsockname()[1]}", sec)  # recorded by the attacker
        for i in range(20):
            first.send(CommandMsg(10.0 + i, (0.1, 0.0, 0.0)))
        first.close()
        recording = _recorded(tap)
        assert len(recording) >= 20
        live = open_command_sink(f"{scheme}://127.0.0.1:{twin.rx.address[1]}", sec)
        live.send(CommandMsg(5.0, (0.0, 0.0, 0.2)))
        _drain_for(twin.rx, 0.05)
        assert twin.rx.latest.msg.thrust == pytest.approx(5.0)
        for data in recording:  # replayed after the recorded runtime stopped
            attacker.sendto(data, twin.rx.address)
        _drain_for(twin.rx, 0.1)
        assert twin.rx.latest.msg.thrust == pytest.approx(5.0)
        live.close()
        restarted = open_command_sink(f"{scheme}://127.0.0.1:{twin.rx.address[1]}", sec)
        for i, data in enumerate(recording):  # interleaved with a restarted runtime
            attacker.sendto(data, twin.rx.address)
            restarted.send(CommandMsg(6.0 + i, (0.0, 0.0, 0.3)))
            _drain_for(twin.rx, 0.002)
            assert twin.rx.latest.msg.rates[2] == pytest.approx(0.3, abs=1e-6)
        restarted.close()
        assert twin.rx.filter.rejected["replay"] >= 2 * len(recording) - 2  # a HEARTBEAT may pass once per stream
        assert twin.rx.filter.accepted >= len(recording) + 1
    finally:
        for s in (probe, tap, attacker):
            s.close()
        twin.close()


def test_mavlink_command_port_checks_the_signature_before_the_timestamp_and_refuses_old_streams():
    """A restarted flight controller (the twin's MAVLink port) refuses a recording older than the freshness
    window, and a message with a forged signature and a far-future timestamp cannot lock the real stream out
    (pymavlink's own check records the timestamp before it verifies the signature)."""
    from jugglerl.deploy.mavlink_sink import MavlinkSink
    from jugglerl.deploy.mavlink_source import MavlinkCommandReceiver
    from jugglerl.deploy.security import LinkSecurity

    tap, attacker = _tap(), _sock_from("127.0.0.1")
    old = MavlinkSink("127.0.0.1", tap.getsockname()[1], key=KEY)
    for _ in range(5):
        old.send(CommandMsg(9.0, (0.0, 0.0, 0.0)))
    old.close()
    recording = _recorded(tap)
    time.sleep(0.06)
    rx = MavlinkCommandReceiver("127.0.0.1", 0, security=LinkSecurity(KEY, max_clock_offset=0.05))
    try:
        for data in recording:
            attacker.sendto(data, rx.address)
        _drain_for(rx, 0.05)
        assert rx.latest is None and rx.filter.rejected["before_start"] == len(recording)  # recorded before it started
        forged = bytearray(recording[-1])
        forged[-12:-6] = (2**47).to_bytes(6, "little")  # far-future timestamp, signature no longer valid
        attacker.sendto(bytes(forged), rx.address)
        live = MavlinkSink("127.0.0.1", rx.address[1], key=KEY)
        live.send(CommandMsg(7.0, (0.0, 0.0, 0.0)))
        _drain_for(rx, 0.05)
        assert rx.filter.rejected["auth"] == 1
        assert rx.latest is not None and rx.latest.msg.thrust == pytest.approx(7.0, rel=1e-5)
        live.close()
    finally:
        tap.close()
        attacker.close()
        rx.close()
