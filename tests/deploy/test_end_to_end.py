"""End to end on loopback: a scripted fake vehicle streams LCP state, `jugglerl deploy run` (a real
process) answers with commands over LCP/UDP or MAVLink; failsafe on silence; clean SIGTERM."""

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
from jugglerl.deploy.lcp import MODE_CTBR, MODE_HOVER, MSG_COMMAND, unpack
from jugglerl.deploy.telemetry import read_telemetry
from jugglerl.deploy.transport import LcpUdpSender

pytestmark = pytest.mark.slow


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


def _start_runtime(onnx_path, state_port: int, command: str, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "jugglerl.cli", "deploy", "run", "--policy", str(onnx_path),
           "--state", f"udp://127.0.0.1:{state_port}", "--command", command, *extra]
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


def test_lcp_sink_end_to_end_failsafe_and_sigterm(onnx_path, tmp_path):
    state_port, cmd_rx = _free_udp_port(), _listener()
    tel = tmp_path / "telemetry.csv"
    proc = _start_runtime(onnx_path, state_port, f"udp://127.0.0.1:{cmd_rx.getsockname()[1]}", "--telemetry", str(tel))
    vehicle = FakeVehicle(LcpUdpSender("127.0.0.1", state_port))
    try:
        vehicle.start()
        _wait_first(cmd_rx, proc)
        live = [unpack(d, MSG_COMMAND) for d in _collect(cmd_rx, 1.0)]
        vehicle.stop()
        vehicle.join()
        silent = [unpack(d, MSG_COMMAND) for d in _collect(cmd_rx, 0.5)]
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=15)
    finally:
        vehicle.stop()
        cmd_rx.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "sockets closed" in out
    assert len(live) >= 25  # 50 Hz for 1 s, with room for a loaded CI machine
    assert sum(c.msg.mode == MODE_CTBR for c in live) >= 0.9 * len(live)
    seqs = [c.seq for c in live + silent]
    assert seqs == sorted(seqs)
    assert silent[-1].msg.mode == MODE_HOVER  # state stopped: level hover
    assert "failsafe: stale" in err
    t = read_telemetry(tel)
    ok = t["failsafe"] == 0
    assert ok.sum() >= 25 and (t["state_age_s"][ok] < 0.05).all()
    # the command is the training action mapping of the logged action
    assert abs(t["thrust_n"][ok] - (t["a0"][ok] + 1) / 2 * 15.0 * 1.09).max() < 1e-4
    assert "stale" in set(t["reason"])
    # the state port is free again
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", state_port))
    s.close()


def test_mavlink_sink_end_to_end(onnx_path):
    from pymavlink.dialects.v20 import common as mavlink2

    state_port, mav_rx = _free_udp_port(), _listener()
    proc = _start_runtime(onnx_path, state_port, f"mavlink://udp:127.0.0.1:{mav_rx.getsockname()[1]}",
                          "--duration", "20")
    vehicle = FakeVehicle(LcpUdpSender("127.0.0.1", state_port))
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
    parser = mavlink2.MAVLink(None)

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
    assert len(ctbr) >= 0.9 * len(targets)
    assert all(0.0 <= m.thrust <= 1.0 for m in targets)
    assert max(abs(m.body_roll_rate) for m in ctbr) <= 3.1416
    hover = [m for m in silent_msgs if m.get_type() == "SET_ATTITUDE_TARGET"][-1]
    assert hover.type_mask == 7 and abs(hover.q[0] - 1.0) < 1e-6  # level, yaw 0
    assert abs(hover.thrust - 1.09 * 9.81 / (4 * 5.39e-6 * 1356.6**2)) < 1e-5


def test_bad_policy_file_fails_at_start_up(tmp_path, wrong_width_onnx, capsys):
    base = ["deploy", "run", "--state", "udp://127.0.0.1:0", "--command", "udp://127.0.0.1:9"]
    assert main([*base, "--policy", str(tmp_path / "missing.onnx")]) == 2
    assert "policy file not found" in capsys.readouterr().err
    assert main([*base, "--policy", str(wrong_width_onnx)]) == 2
    assert "width 23" in capsys.readouterr().err
    assert main(["deploy", "run", "--policy", str(wrong_width_onnx), "--state", "tcp://x:1",
                 "--command", "udp://127.0.0.1:9"]) == 2
    assert "scheme" in capsys.readouterr().err


def test_policy_juggles_the_twin_through_the_whole_stack(onnx_path):
    """Twin (simulator behind LCP) <-> `deploy run` over loopback: the exported policy keeps juggling."""
    from jugglerl.deploy.twin import Twin, TwinConfig

    state_port, cmd_port = _free_udp_port(), _free_udp_port()
    twin = Twin(TwinConfig(seconds=3.0), ("127.0.0.1", state_port), ("127.0.0.1", cmd_port))
    proc = _start_runtime(onnx_path, state_port, f"udp://127.0.0.1:{cmd_port}", "--duration", "40")
    try:
        result = twin.run()
    finally:
        twin.close()
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=15)
    assert result["end"] == "time_out", result  # ball neither dropped nor lost for 3 s
    assert result["hits"] >= 2 and result["wrong_hits"] == 0
    assert proc.returncode == 0
