"""The twin soak (``jugglerl deploy bench soak``): ``deploy run`` against the twin for a long time.

The twin runs in this process in continuous mode (a dropped ball is released again), ``jugglerl
deploy run`` in a child process with telemetry, both over authenticated LCP on loopback. Reported:
the runtime's resident memory sampled every ``sample_s`` (first and last sample after a warm-up, and
the slope), per-window percentiles of the state age, cycle lateness and compute time (so drift over
the run shows), and every failsafe cycle with its reason while the twin was streaming (silence
after the twin stops is excluded). A healthy soak has flat memory, stable windows, and no failsafe
cycles at all.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from jugglerl.deploy.telemetry import percentiles, read_telemetry


def _rss_mib(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def bench_soak(policy_path: Path, seconds: float = 1800.0, window_s: float = 60.0, sample_s: float = 5.0,
               warmup_s: float = 30.0, realtime: int = 0) -> dict:
    """Soak the runtime against the twin for ``seconds`` (see the module docstring); ``realtime``:
    SCHED_FIFO priority of the runtime process (set the twin's, this process, with ``set_realtime``)."""
    from jugglerl.deploy.security import LinkSecurity, read_key_file, write_key_file
    from jugglerl.deploy.twin import SimVehicle, SimVehicleConfig

    if not 0 < seconds < float("inf") or not window_s > 0 or not sample_s > 0:
        raise ValueError(f"soak: seconds ({seconds}), window_s ({window_s}) and sample_s ({sample_s}) must be "
                         "finite numbers > 0")
    window_s = min(window_s, seconds)
    sport, cport = _free_udp_port(), _free_udp_port()
    with tempfile.TemporaryDirectory() as tmp:
        tel, key = Path(tmp) / "telemetry.csv", write_key_file(Path(tmp) / "lcp.key")
        cmd = [sys.executable, "-m", "jugglerl.cli", "deploy", "run", "--policy", str(policy_path),
               "--state", f"lcp://127.0.0.1:{sport}", "--command", f"lcp://127.0.0.1:{cport}",
               "--telemetry", str(tel), "--key", str(key), "--realtime", str(realtime)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env=dict(os.environ, OMP_NUM_THREADS="1"))
        twin = SimVehicle(SimVehicleConfig(seconds=seconds, continuous=True), f"lcp://127.0.0.1:{sport}",
                          f"lcp://127.0.0.1:{cport}", LinkSecurity(read_key_file(key)))
        samples: list[tuple[float, float]] = []
        halt = threading.Event()

        def sample() -> None:
            while not halt.wait(sample_s):
                rss = _rss_mib(proc.pid)
                if rss is not None:
                    samples.append((time.monotonic(), rss))

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        try:
            res = twin.run()
            t_start, t_end = twin.t0, time.monotonic()
        finally:
            halt.set()
            twin.close()
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
        t = read_telemetry(tel)
    live = (t["wake_s"] >= t_start) & (t["wake_s"] <= t_end)
    wake = t["wake_s"][live] - t_start
    windows = []
    for w0 in np.arange(0.0, wake.max() if wake.size else 0.0, window_s):
        m = live.copy()
        m[live] = (wake >= w0) & (wake < w0 + window_s)
        ok = m & (t["failsafe"] == 0)
        windows.append({"start_s": float(w0), "cycles": int(m.sum()), "failsafe": int((m & (t["failsafe"] == 1)).sum()),
                        "state_age_us": {k: v * 1e6 for k, v in percentiles(t["state_age_s"][ok], (50, 99)).items()
                                         if k != "n"},
                        "late_us_p99": float(np.percentile(t["late_s"][m], 99) * 1e6) if m.any() else None,
                        "compute_us_p99": float(np.percentile(t["compute_s"][m], 99) * 1e6) if m.any() else None})
    reasons: dict[str, int] = {}
    for r in t["reason"][live & (t["failsafe"] == 1)]:
        reasons[str(r)] = reasons.get(str(r), 0) + 1
    after = [(ts - t_start, rss) for ts, rss in samples if ts - t_start >= warmup_s]
    slope = float(np.polyfit([a for a, _ in after], [b for _, b in after], 1)[0] * 60.0) if len(after) >= 3 else None
    from jugglerl.deploy.realtime import scheduler_name

    return {"bench": "soak", "seconds": seconds, "scheduler": scheduler_name(), "twin": res, "cycles": int(live.sum()),
            "failsafe_cycles": int((live & (t["failsafe"] == 1)).sum()), "failsafe_reasons": reasons,
            "rss_mib": {"first_after_warmup": after[0][1] if after else None,
                        "last": after[-1][1] if after else None, "max": max((b for _, b in samples), default=None),
                        "slope_mib_per_min": slope, "samples": len(samples)},
            "windows": windows}
