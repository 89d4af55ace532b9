"""End to end on loopback: a vehicle (the simulator twin, or a scripted fake) streams LCP state and
`jugglerl deploy run` (a real process) answers with commands over LCP/UDP or MAVLink; failsafe on
silence; clean SIGTERM/SIGINT."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from jugglerl.cli import main
from jugglerl.deploy.fake_vehicle import FakeVehicle
from jugglerl.deploy.lcp import MODE_HOVER
from jugglerl.deploy.security import LinkSecurity, read_key_file, write_key_file
from jugglerl.deploy.telemetry import read_telemetry
from jugglerl.deploy.transport import LcpUdpSender


@pytest.fixture()
def key_file(tmp_path):
    return write_key_file(tmp_path / "lcp.key")


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _listener() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    return s


def _start_runtime(onnx_path, state_port: int, command: str, key_file, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "jugglerl.cli", "deploy", "run", "--policy", str(onnx_path),
           "--state", f"lcp://127.0.0.1:{state_port}", "--command", command, "--key", str(key_file), *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _collect(sock: socket.socket, seconds: float) -> list[bytes]:
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        with contextlib.suppress(TimeoutError):
            out.append(sock.recv(2048))
    return out


def _wait_first(sock: socket.socket, proc: subprocess.Popen, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            sock.recv(2048)
            return
        except TimeoutError:
            assert proc.poll() is None, proc.communicate()[1]
    raise AssertionError("runtime sent nothing")


@pytest.mark.slow
def test_policy_juggles_the_twin_over_lcp_then_failsafe_and_sigterm(onnx_path, tmp_path, key_file):
    """Twin (simulator behind LCP) <-> `deploy run` (a real process) over loopback: the exported policy
    keeps juggling; when the twin goes silent the runtime hovers; SIGTERM stops it cleanly."""
    from jugglerl.deploy.twin import SimVehicle, SimVehicleConfig

    state_port, cmd_rx = _free_udp_port(), _listener()
    cmd_port = cmd_rx.getsockname()[1]
    cmd_rx.close()  # the twin binds the command port
    tel = tmp_path / "telemetry.csv"
    twin = SimVehicle(SimVehicleConfig(seconds=3.0), f"lcp://127.0.0.1:{state_port}", f"lcp://127.0.0.1:{cmd_port}",
                      LinkSecurity(read_key_file(key_file)))
    proc = _start_runtime(onnx_path, state_port, f"lcp://127.0.0.1:{cmd_port}", key_file, "--telemetry", str(tel))
    try:
        result = twin.run()
        commands = twin.rx.filter.accepted
        twin.close()
        time.sleep(0.3)  # silence: the runtime's state goes stale
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=15)
    finally:
        twin.close()
        if proc.poll() is None:
            proc.kill()
    assert result["end"] == "time_out", result  # ball neither dropped nor lost for 3 s
    assert result["hits"] >= 2 and result["wrong_hits"] == 0, result
    assert commands >= 100  # 50 Hz for 3 s
    assert proc.returncode == 0, err
    assert "sockets closed" in out
    assert "failsafe: stale" in err
    t = read_telemetry(tel)
    ok = t["failsafe"] == 0
    assert ok.sum() >= 100 and (t["state_age_s"][ok] < 0.05).all()
    # the command is the training action mapping of the logged action
    assert abs(t["thrust_n"][ok] - (t["a0"][ok] + 1) / 2 * 15.0 * 1.09).max() < 1e-4
    assert t["reason"][-1] == "stale" and t["mode"][-1] == MODE_HOVER
    # the state port is free again
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", state_port))
    s.close()


@pytest.mark.slow
def test_mavlink_sink_end_to_end_signed(onnx_path, key_file):
    from pymavlink.dialects.v20 import common as mavlink2

    state_port, mav_rx = _free_udp_port(), _listener()
    key = read_key_file(key_file)
    proc = _start_runtime(onnx_path, state_port, f"mavlink://127.0.0.1:{mav_rx.getsockname()[1]}", key_file,
                          "--seconds", "20")
    vehicle = FakeVehicle(LcpUdpSender("127.0.0.1", state_port, key=key))
    try:
        vehicle.start()
        _wait_first(mav_rx, proc)
        live = _collect(mav_rx, 1.0)
        vehicle.stop()
        vehicle.join()
        silent = _collect(mav_rx, 0.5)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=15)
    finally:
        vehicle.stop()
        mav_rx.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    # the flight controller's side: the same key, unsigned messages refused
    parser = mavlink2.MAVLink(None)
    parser.signing.secret_key = key
    parser.signing.allow_unsigned_callback = lambda _mav, _msg_id: False

    def decode(datagrams):
        msgs = []
        for d in datagrams:
            msgs += parser.parse_buffer(d) or []
        return msgs

    live_msgs, silent_msgs = decode(live), decode(silent)
    targets = [m for m in live_msgs if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert len(targets) >= 25
    assert any(m.get_type() == "HEARTBEAT" for m in live_msgs + silent_msgs)
    ctbr = [m for m in targets if m.type_mask == 128]
    assert len(ctbr) >= 0.75 * len(targets)  # the rest: stale while a loaded 2-core CI box delays the sender
    assert all(0.0 <= m.thrust <= 1.0 for m in targets)
    assert max(abs(m.body_roll_rate) for m in ctbr) <= 3.1416
    hover = [m for m in silent_msgs if m.get_type() == "SET_ATTITUDE_TARGET"][-1]
    assert hover.type_mask == 7 and abs(hover.q[0] - 1.0) < 1e-6  # level, yaw 0
    assert abs(hover.thrust - 1.09 * 9.81 / (4 * 5.39e-6 * 1356.6**2)) < 1e-5
    assert parser.signing.goodsig_count == len(live_msgs) + len(silent_msgs) and parser.signing.badsig_count == 0
    # a flight controller with another key accepts none of them
    wrong = mavlink2.MAVLink(None)
    wrong.signing.secret_key = b"x" * 32
    wrong.signing.allow_unsigned_callback = lambda _mav, _msg_id: False
    got = []
    for d in live:
        with contextlib.suppress(mavlink2.MAVError):
            got += wrong.parse_buffer(d) or []
    assert not [m for m in got if m.get_type() != "BAD_DATA"] and wrong.signing.badsig_count > 0


def test_bad_policy_file_fails_at_start_up(tmp_path, wrong_width_onnx, capsys, key_file):
    base = ["deploy", "run", "--state", "lcp://127.0.0.1:0", "--command", "lcp://127.0.0.1:9", "--key", str(key_file)]
    assert main([*base, "--policy", str(tmp_path / "missing.onnx")]) == 2
    assert "policy file not found" in capsys.readouterr().err
    assert main([*base, "--policy", str(wrong_width_onnx)]) == 2
    assert "width 23" in capsys.readouterr().err
    assert main(["deploy", "run", "--policy", str(wrong_width_onnx), "--state", "http://x:1",
                 "--command", "lcp://127.0.0.1:9", "--key", str(key_file)]) == 2
    assert "scheme" in capsys.readouterr().err
