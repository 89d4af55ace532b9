"""Real time vs lockstep on the same twin config: the real-time twin (this process) flies against
`jugglerl deploy run` (a real process) over LCP on loopback; its short trial must show the statistics
the lockstep runs show for the same config."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from jugglerl.deploy.security import LinkSecurity, read_key_file, write_key_file
from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import twin_preset, with_changes
from jugglerl.twin.lockstep import run_lockstep
from jugglerl.twin.realtime import RealtimeConfig, RealtimeTwin

pytestmark = pytest.mark.slow

SECONDS = 6.0
SCALE = 0.25
"""Slow motion: the twin steps 5 ms of simulated time per 20 ms of wall time (this 2-core machine is
shared; a sub-step takes 3-6 ms of CPU under load), and `deploy run` ticks at 12.5 Hz with a 200 ms
stale threshold: the same simulated timing, through the same processes and sockets."""
RUNTIME_TIMING = ("--control-hz", str(50 * SCALE), "--stale-ms", str(50 / SCALE))


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


KEY_FILE = write_key_file(Path(tempfile.mkdtemp()) / "lcp.key")
SECURITY = LinkSecurity(read_key_file(KEY_FILE))
"""Both ends share this key: LCP tags and MAVLink 2 signatures are checked."""


def _runtime(onnx_path, state_port: int, command: str) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen([sys.executable, "-m", "jugglerl.cli", "deploy", "run", "--policy", str(onnx_path),
                             "--state", f"lcp://127.0.0.1:{state_port}", "--command", command, "--key", str(KEY_FILE),
                             *RUNTIME_TIMING],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)


def _config():
    # every effect on except the airframe perturbation (the shipped policy loses most trials to it),
    # so a 6 s trial survives and the two modes can be compared on hit statistics
    return replace(with_changes(twin_preset("paper"), vehicle={"enabled": False}), trial_cap_s=SECONDS)


def test_real_time_and_lockstep_agree_within_noise(onnx_path, onnx_policy):
    cfg = _config()
    task = TaskConfig.preset("real")
    task = replace(task, release_height=1.65, dr=replace(task.dr, ball_z=()))
    lock = run_lockstep(cfg, task, lambda i: onnx_policy, 4, seed=0)
    lock_hits = np.array([r.successful_hits for r in lock], float)
    lock_apex = np.mean([z for r in lock for z in r.apex_z])

    sport, cport = _free_udp_port(), _free_udp_port()
    proc = _runtime(onnx_path, sport, f"lcp://127.0.0.1:{cport}")
    rcfg = RealtimeConfig(seconds=SECONDS, release_height=1.65, seed=0, time_scale=SCALE)
    twin = RealtimeTwin(cfg, rcfg, f"lcp://127.0.0.1:{sport}", f"lcp://127.0.0.1:{cport}", SECURITY)
    try:
        rt = twin.run()
    finally:
        twin.close()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
    if rt["late_steps"] > 0.2 * SECONDS / 0.005:
        # a twin that cannot keep its sub-step deadlines runs slower than the wall-clock runtime assumes:
        # then there is nothing to compare (each sub-step needs ~3-6 ms of CPU on this machine)
        pytest.skip(f"machine too loaded to pace the twin in real time ({rt['late_steps']} late sub-steps)")
    assert all(r.end == "trial_cap" for r in lock) and rt["end"] == "trial_cap"
    # hits in 6 s: one real-time trial within the lockstep trials' spread (+- 3 hits of slack for noise)
    assert lock_hits.min() - 3 <= rt["successful_hits"] <= lock_hits.max() + 3
    assert rt["successful_hits"] >= 4
    assert abs(rt["mean_apex_m"] - lock_apex) < 0.06


def test_mavlink_closed_loop_the_twin_is_the_flight_controller(onnx_path):
    """`deploy run --command mavlink://...` flies the real-time twin, which decodes SET_ATTITUDE_TARGET."""
    cfg = replace(twin_preset("ideal"), trial_cap_s=4.0)
    sport, cport = _free_udp_port(), _free_udp_port()
    proc = _runtime(onnx_path, sport, f"mavlink://127.0.0.1:{cport}")
    rcfg = RealtimeConfig(seconds=4.0, release_height=1.65, seed=0, time_scale=SCALE)
    twin = RealtimeTwin(cfg, rcfg, f"lcp://127.0.0.1:{sport}", f"mavlink://127.0.0.1:{cport}", SECURITY)
    try:
        rt = twin.run()
        heartbeats, accepted = twin.rx.heartbeats, twin.rx.filter.accepted
    finally:
        twin.close()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
    assert accepted >= 100 and heartbeats >= 1  # 12.5 Hz SET_ATTITUDE_TARGET for 16 s + 1 Hz HEARTBEAT
    if rt["late_steps"] > 0.2 * 4.0 / 0.005:
        pytest.skip(f"machine too loaded to pace the twin in real time ({rt['late_steps']} late sub-steps)")
    assert rt["end"] == "trial_cap" and rt["successful_hits"] >= 3  # juggles through the MAVLink path
