"""Real time vs lockstep on the same twin config: the real-time twin (this process) flies against
`jugglerl deploy run` (a real process) over LCP on loopback; its short trial must show the statistics
the lockstep runs show for the same config."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import twin_preset, with_changes
from jugglerl.twin.lockstep import run_lockstep
from jugglerl.twin.realtime import RealtimeConfig, RealtimeTwin

pytestmark = pytest.mark.slow

SECONDS = 6.0


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _config():
    # every effect on except the airframe perturbation (the shipped policy loses most trials to it),
    # so a 6 s trial survives and the two modes can be compared on hit statistics
    return replace(with_changes(twin_preset("paper"), vehicle={"enabled": False}), trial_cap_s=SECONDS)


def test_real_time_and_lockstep_agree_within_noise(twin_onnx_path, onnx_policy):
    cfg = _config()
    task = TaskConfig.preset("real")
    task = replace(task, release_height=1.65, dr=replace(task.dr, ball_z=()))
    lock = run_lockstep(cfg, task, lambda i: onnx_policy, 4, seed=0)
    lock_hits = np.array([r.successful_hits for r in lock], float)
    lock_apex = np.mean([z for r in lock for z in r.apex_z])

    sport, cport = _free_udp_port(), _free_udp_port()
    env = dict(os.environ, OMP_NUM_THREADS="1")
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen([sys.executable, "-m", "jugglerl.cli", "deploy", "run", "--policy", str(twin_onnx_path),
                             "--state", f"udp://127.0.0.1:{sport}", "--command", f"udp://127.0.0.1:{cport}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    twin = RealtimeTwin(cfg, RealtimeConfig(seconds=SECONDS, release_height=1.65, seed=0), ("127.0.0.1", sport),
                        ("127.0.0.1", cport))
    try:
        rt = twin.run()
    finally:
        twin.close()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
    if rt["late_steps"] > 0.2 * SECONDS / 0.005:
        # a real-time twin that cannot keep its 5 ms sub-steps runs slow motion against a wall-clock
        # runtime: then there is nothing to compare (this needs ~3 ms per sub-step of one free core)
        pytest.skip(f"machine too loaded to pace the twin in real time ({rt['late_steps']} late sub-steps)")
    assert all(r.end == "trial_cap" for r in lock) and rt["end"] == "trial_cap"
    # hits in 6 s: one real-time trial within the lockstep trials' spread (+- 3 hits of slack for noise)
    assert lock_hits.min() - 3 <= rt["successful_hits"] <= lock_hits.max() + 3
    assert rt["successful_hits"] >= 4
    assert abs(rt["mean_apex_m"] - lock_apex) < 0.06
