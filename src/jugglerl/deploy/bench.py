"""Deployment benchmarks (``jugglerl deploy bench onnx|transport|loop``). Library code: returns dicts.

* ``bench_onnx``: onnxruntime latency of one batch-1 call, and of a whole control cycle's compute
  (observation + inference + CTBR mapping).
* ``bench_transport``: a fake vehicle in another process streams state at ``rate_hz`` over LCP/UDP,
  then over the baseline JSON/TCP, for ``seconds`` each; this process runs a 50 Hz loop that drains
  the socket as the runtime does and records the one-way latency of every message (receive time -
  sender timestamp, one host, one clock) and the staleness of the newest state at each 50 Hz tick.
* ``bench_loop``: the real runtime (ONNX policy, LCP sink) fed by a fake vehicle process; period
  jitter |period - 1/50 s|, lateness after each deadline, state age, compute time.
"""

from __future__ import annotations

import multiprocessing as mp
import select
import tempfile
import time
from pathlib import Path

import numpy as np

from jugglerl.deploy.fake_vehicle import FakeVehicle, FakeVehicleConfig
from jugglerl.deploy.telemetry import percentiles


def _us(stats: dict) -> dict:
    return {k: (v * 1e6 if k != "n" else v) for k, v in stats.items()}


def bench_onnx(policy_path: Path, iters: int = 20000, seed: int = 0) -> dict:
    """Latency (µs) of one batch-1 onnxruntime call and of one control cycle's compute."""
    import torch

    from jugglerl.deploy.export import OnnxPolicy
    from jugglerl.deploy.fake_vehicle import scripted_state
    from jugglerl.deploy.runtime import state_observation
    from jugglerl.task.bounce_memory import StreamObservation
    from jugglerl.task.config import TaskConfig
    from jugglerl.task.interface import action_to_ctbr

    policy = OnnxPolicy(policy_path)
    task = TaskConfig.preset(policy.preset)
    # the runtime's observation builder (24-d, + the bounce memory for policies trained with it)
    observation = StreamObservation(getattr(policy, "bounce_features", False), 0.02, task.sim.quad.gravity,
                                    apex_features=getattr(policy, "apex_features", False))
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(iters, 1, observation.width)).astype(np.float32)
    for i in range(200):
        policy(obs[i])
    infer = np.empty(iters)
    for i in range(iters):
        t = time.perf_counter_ns()
        policy(obs[i])
        infer[i] = time.perf_counter_ns() - t
    cfg = FakeVehicleConfig()
    cycle = np.empty(min(iters, 5000))
    for i in range(cycle.size):
        msg = scripted_state(i * 0.02, cfg)
        t = time.perf_counter_ns()
        a = policy(observation(state_observation(msg)))
        action_to_ctbr(torch.from_numpy(a), task)
        cycle[i] = time.perf_counter_ns() - t
    return {"bench": "onnx", "policy": str(policy_path), "iters": iters,
            "inference_us": _us(percentiles(infer * 1e-9)), "cycle_compute_us": _us(percentiles(cycle * 1e-9))}


def _sender_main(kind: str, port: int, seconds: float, rate_hz: float, realtime: int = 0,
                 key: bytes | None = None) -> None:
    from jugglerl.deploy.endpoints import open_state_sink
    from jugglerl.deploy.realtime import set_realtime
    from jugglerl.deploy.security import LinkSecurity

    set_realtime(realtime)
    scheme = "lcp" if kind == "lcp" else "json+tcp"
    sender = open_state_sink(f"{scheme}://127.0.0.1:{port}", LinkSecurity(key), nodelay=kind == "baseline_nodelay")
    try:
        FakeVehicle(sender, FakeVehicleConfig(rate_hz=rate_hz), seconds=seconds).run()
    finally:
        sender.close()


def _receive(kind: str, seconds: float, rate_hz: float, loop_hz: float = 50.0, realtime: int = 0) -> dict:
    import secrets

    from jugglerl.deploy.endpoints import open_state_source
    from jugglerl.deploy.security import KEY_BYTES, LinkSecurity

    key = secrets.token_bytes(KEY_BYTES)  # LCP is measured as deployed: authenticated
    rx = open_state_source(("lcp" if kind == "lcp" else "json+tcp") + "://127.0.0.1:0", LinkSecurity(key))
    port = rx.address[1]
    ctx = mp.get_context("spawn")
    proc = ctx.Process(target=_sender_main, args=(kind, port, seconds, rate_hz, realtime, key), daemon=True)
    proc.start()
    if kind != "lcp":
        rx.accept(timeout=30.0)
    lat, sent_t, sent_v = [], [], []

    def on_msg(dg, rx_ns):
        lat.append(rx_ns - dg.stamp_ns)
        sent_t.append(dg.stamp_ns)
        sent_v.append(dg.msg.vel[0])

    # wait for the first message, then run the 50 Hz loop for `seconds`
    while not lat:
        select.select([rx], [], [], 1.0)
        rx.drain(on_msg)
        if not proc.is_alive() and not lat:
            raise RuntimeError(f"{kind} sender exited before sending")
    period = 1.0 / loop_hz
    t0 = time.monotonic()
    ticks_t, ticks_v, stale = [], [], []
    k = 1
    while proc.is_alive() or k == 1:
        deadline = t0 + k * period
        while (timeout := deadline - time.monotonic()) > 0:
            ready, _, _ = select.select([rx], [], [], timeout)
            if ready:
                rx.drain(on_msg)
        rx.drain(on_msg)
        now = time.time_ns()
        dg = rx.latest
        stale.append(now - dg.stamp_ns)
        ticks_t.append(now)
        ticks_v.append(dg.msg.vel[0])
        k += 1
        if deadline - t0 > seconds + 1.0:
            break
    proc.join(timeout=5.0)
    rx.drain(on_msg)
    rx.close()
    stale_s = np.array(stale[:-25], dtype=float) * 1e-9  # drop the ticks after the sender stopped
    return {"messages": len(lat), "latency_us": _us(percentiles(np.array(lat) * 1e-9, (50, 99, 99.9))),
            "staleness_50hz_us": _us(percentiles(stale_s, (50, 99))),
            "_trace": (np.array(sent_t), np.array(sent_v), np.array(ticks_t), np.array(ticks_v))}


def bench_transport(seconds: float = 60.0, rate_hz: float = 200.0, plot: Path | None = None,
                    realtime: int = 0) -> dict:
    """LCP/UDP vs the baseline JSON/TCP on loopback (see module docstring); ``realtime``: SCHED_FIFO
    priority of the sender processes (set the receiver's with ``realtime.set_realtime``)."""
    from jugglerl.deploy.realtime import scheduler_name

    out = {"bench": "transport", "seconds": seconds, "rate_hz": rate_hz, "scheduler": scheduler_name()}
    traces = {}
    for kind in ("lcp", "baseline", "baseline_nodelay"):
        res = _receive(kind, seconds, rate_hz, realtime=realtime)
        traces[kind] = res.pop("_trace")
        out[kind] = res
    lcp_p99 = out["lcp"]["latency_us"]["p99"]
    out["p99_ratio_baseline_over_lcp"] = out["baseline"]["latency_us"]["p99"] / lcp_p99
    out["p99_ratio_nodelay_over_lcp"] = out["baseline_nodelay"]["latency_us"]["p99"] / lcp_p99
    if plot is not None:
        plot_velocity_traces(traces, plot)
    return out


def plot_velocity_traces(traces: dict, path: Path, window_s: float = 2.0) -> None:
    """Fig. 5-style plot: the drone x velocity as sent and as seen by the 50 Hz loop, per transport."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, (kind, label) in zip(axes, (("lcp", "LCP over UDP"), ("baseline", "baseline JSON over TCP")),
                                 strict=True):
        st, sv, tt, tv = traces[kind]
        start = st[0] + 5_000_000_000 if st.size and (st[-1] - st[0]) > 8e9 else st[0]
        sm = (st >= start) & (st <= start + window_s * 1e9)
        tm = (tt >= start) & (tt <= start + window_s * 1e9)
        ax.plot((st[sm] - start) * 1e-9, sv[sm], ".", ms=2.5, color="0.5", label="sent (200 Hz)")
        ax.step((tt[tm] - start) * 1e-9, tv[tm], where="post", color="C0" if kind == "lcp" else "C3",
                label="seen by the 50 Hz loop")
        ax.set_ylabel("drone v_x (m/s)")
        ax.set_title(label, fontsize=10)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def bench_loop(policy_path: Path, seconds: float = 60.0, rate_hz: float = 200.0, realtime: int = 0) -> dict:
    """Runtime loop timing with the ONNX policy, fed at ``rate_hz`` by a fake vehicle process
    (``realtime``: its SCHED_FIFO priority; the runtime runs in the calling process)."""
    import secrets

    from jugglerl.deploy.endpoints import open_command_sink, open_command_source, open_state_source
    from jugglerl.deploy.export import OnnxPolicy
    from jugglerl.deploy.realtime import scheduler_name
    from jugglerl.deploy.runtime import Runtime, RuntimeConfig
    from jugglerl.deploy.security import KEY_BYTES, LinkSecurity
    from jugglerl.deploy.telemetry import read_telemetry
    from jugglerl.task.config import TaskConfig

    policy = OnnxPolicy(policy_path)
    sec = LinkSecurity(secrets.token_bytes(KEY_BYTES))
    source = open_state_source("lcp://127.0.0.1:0", sec)
    sink_rx = open_command_source("lcp://127.0.0.1:0", sec)  # never read: the kernel drops what overflows
    sink = open_command_sink(f"lcp://127.0.0.1:{sink_rx.address[1]}", sec)
    ctx = mp.get_context("spawn")
    proc = ctx.Process(target=_sender_main, args=("lcp", source.address[1], seconds + 3.0, rate_hz, realtime,
                                                  sec.key), daemon=True)
    proc.start()
    while source.latest is None:
        select.select([source], [], [], 1.0)
        source.drain()
    with tempfile.TemporaryDirectory() as tmp:
        tel = Path(tmp) / "telemetry.csv"
        rt = Runtime(policy, source, sink, TaskConfig.preset(policy.preset), RuntimeConfig(duration=seconds),
                     telemetry=tel)
        try:
            summary = rt.run()
        finally:
            rt.close()
            sink_rx.close()
        t = read_telemetry(tel)
    proc.join(timeout=10.0)
    nominal = 1.0 / 50.0
    return {"bench": "loop", "seconds": seconds, "scheduler": scheduler_name(), "summary": summary,
            "period_jitter_us": _us(percentiles(np.abs(t["period_s"] - nominal))),
            "lateness_us": _us(percentiles(t["late_s"])), "state_age_us": _us(percentiles(t["state_age_s"])),
            "compute_us": _us(percentiles(t["compute_s"])),
            "drift_us": float((t["wake_s"][-1] - t["wake_s"][0] - (t["cycle"][-1] - t["cycle"][0]) * nominal) * 1e6)}


def format_result(r: dict) -> str:
    """Human-readable lines of a bench result (nested dicts flattened to dotted names)."""
    lines = [f"deploy bench {r['bench']}"]

    def walk(prefix: str, d: dict) -> None:
        flat = []
        for k, v in d.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            elif k != "bench":
                flat.append(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}")
        if flat:
            lines.append(f"  {prefix.rstrip('.') or 'run'}: " + "  ".join(flat))

    walk("", r)
    return "\n".join(lines)


def _free_port(kind: int) -> int:
    import socket

    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def bench_closed_loop(policy_path: Path, seconds: float = 60.0, repeats: int = 1) -> dict:
    """The twin in this process, ``jugglerl deploy run`` in a child process, state over LCP/UDP and then
    over the baseline JSON/TCP; successful hits per run and the state age the runtime saw."""
    import os
    import signal
    import socket
    import subprocess
    import sys

    from jugglerl.deploy.security import LinkSecurity, read_key_file, write_key_file
    from jugglerl.deploy.telemetry import read_telemetry
    from jugglerl.deploy.twin import SimVehicle, SimVehicleConfig

    out: dict = {"bench": "closed_loop", "seconds": seconds, "repeats": repeats}
    for kind in ("lcp", "baseline"):
        runs = []
        for _ in range(repeats):
            sport = _free_port(socket.SOCK_DGRAM if kind == "lcp" else socket.SOCK_STREAM)
            cport = _free_port(socket.SOCK_DGRAM)
            scheme = "lcp" if kind == "lcp" else "json+tcp"
            with tempfile.TemporaryDirectory() as tmp:
                tel, key = Path(tmp) / "t.csv", write_key_file(Path(tmp) / "lcp.key")
                cmd = [sys.executable, "-m", "jugglerl.cli", "deploy", "run", "--policy", str(policy_path),
                       "--state", f"{scheme}://127.0.0.1:{sport}", "--command", f"lcp://127.0.0.1:{cport}",
                       "--telemetry", str(tel), "--key", str(key)]
                proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                        env=dict(os.environ, OMP_NUM_THREADS="1"))
                twin = SimVehicle(SimVehicleConfig(seconds=seconds), f"{scheme}://127.0.0.1:{sport}",
                                  f"lcp://127.0.0.1:{cport}", LinkSecurity(read_key_file(key)))
                try:
                    res = twin.run()
                finally:
                    twin.close()
                    proc.send_signal(signal.SIGTERM)
                    proc.wait(timeout=30)
                t = read_telemetry(tel)
            live = t["failsafe"] == 0
            runs.append({"successful_hits": res["successful_hits"], "hits": res["hits"], "end": res["end"],
                         "seconds": res["seconds"], "twin_late_steps": res["late_steps"],
                         "state_age_us": _us(percentiles(t["state_age_s"][live]))})
        hits = np.array([r["successful_hits"] for r in runs], dtype=float)
        out[kind] = {"mean_successful_hits": float(hits.mean()), "runs": runs}
    return out
