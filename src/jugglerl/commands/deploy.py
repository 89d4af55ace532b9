"""``jugglerl deploy run|twin|keygen|plot|bench``: the 50 Hz runtime on a drone, its twin, keys, benchmarks."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from jugglerl.commands.options import (
    add_failsafe_args,
    add_json_arg,
    add_preset_arg,
    check_count,
    check_input_file,
    check_output_file,
    check_range,
    failsafe_config,
    path_arg,
    write_json,
)

DAY_S = 86400.0
"""Longest ``--seconds`` of the twin and the benchmarks (a soak is 1800 s)."""
WEEK_S = 7 * DAY_S
"""Longest ``deploy run --seconds``."""


def _add_security(p: argparse.ArgumentParser) -> None:
    p.add_argument("--key", type=path_arg, default=None,
                   help="pre-shared key FILE (64 hex characters, mode 0600; `jugglerl deploy keygen`): LCP datagrams "
                        "are authenticated with it and MAVLink commands signed (default: none, then --no-auth is "
                        "required)")
    p.add_argument("--no-auth", action="store_true",
                   help="run without a key (unauthenticated: anyone who can reach the ports can inject; loopback "
                        "experiments only)")
    p.add_argument("--allow", action="append", default=[], metavar="ADDR",
                   help="source address (unicast IPv4) allowed to send to this process's receivers (repeatable; "
                        "default: only 127.0.0.1 for a loopback bind, required otherwise)")
    p.add_argument("--max-clock-offset-ms", type=float, default=500.0, metavar="MS",
                   help="replay guard: refuse LCP datagrams and signed MAVLink messages whose sender time is more "
                        "than this far from this host's clock (sender and receiver clocks must agree this well: "
                        "NTP/chrony; in (0, 60000]; default 500)")


def _security(args: argparse.Namespace):
    import logging

    from jugglerl.deploy.security import LinkSecurity, check_source_address, read_key_file, resolve_host

    offset = check_range(args.max_clock_offset_ms, "--max-clock-offset-ms", 0.0, 60000.0, unit="ms", low_open=True)
    if args.key is not None and args.no_auth:
        raise ValueError("--key and --no-auth exclude each other")
    if args.key is None and not args.no_auth:
        raise ValueError("--key FILE is required (make one with `jugglerl deploy keygen --out FILE` and give the "
                         "same file to every end); --no-auth runs unauthenticated")
    if args.no_auth:
        logging.getLogger("jugglerl.deploy").warning("--no-auth: LCP is unauthenticated; anyone who can send to "
                                                     "the allowed addresses can command the vehicle")
    allow = tuple(check_source_address(resolve_host(a, "--allow"), "--allow") for a in args.allow)
    key = None
    if args.key is not None:
        try:
            key = read_key_file(check_input_file(args.key, "--key", "key file"))
        except ValueError as exc:
            raise ValueError(f"--key: {exc}") from None
    return LinkSecurity(key, allow, max_clock_offset=offset / 1000.0)


def _endpoint(url: str, registry: dict, flag: str, receiver: bool):
    """The parsed ``url`` of ``flag``; a sender needs a port (a receiver's port 0: any free port, printed)."""
    from jugglerl.deploy.endpoints import parse_endpoint

    try:
        ep = parse_endpoint(url, tuple(registry))
    except ValueError as exc:
        raise ValueError(f"{flag}: {exc}") from None
    if not receiver and ep.port == 0:
        raise ValueError(f"{flag} {url}: port 0; give the receiver's port")
    return ep


def _open(flag: str, opener, url: str, *a, **kw):
    """``opener(url, ...)``; its ValueError / OSError (port in use, bad address) as one line naming ``flag``."""
    try:
        return opener(url, *a, **kw)
    except (ValueError, OSError) as exc:
        raise ValueError(f"{flag} {url}: {exc}") from None


def _bound(endpoint) -> str:
    host, port = endpoint.address[:2]
    return f"{host}:{port}"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("deploy", help="run the ONNX policy on a vehicle (LCP state in, CTBR out) or benchmark it",
                       description="Deployment runtime and its benchmarks; see docs/deploy.md.")
    dsub = p.add_subparsers(dest="deploy_command", metavar="SUBCOMMAND", required=True)

    r = dsub.add_parser("run", help="50 Hz loop: newest LCP state -> policy -> CTBR command",
                        description="Receive LCP state on --state, run the ONNX policy at --control-hz and send CTBR "
                                    "commands to --command (LCP over UDP, or MAVLink SET_ATTITUDE_TARGET). Stale "
                                    "(> --stale-ms) or malformed state, or a non-finite action, sends a level hover. "
                                    "Stops on SIGINT/SIGTERM or after --seconds.")
    r.add_argument("--policy", type=path_arg, required=True, help="policy.onnx written by `jugglerl export`")
    r.add_argument("--state", required=True,
                   help="where to receive state: lcp://BIND_HOST:PORT (LCP v3 over UDP; an explicit interface "
                        "address, never 0.0.0.0), or json+tcp://BIND_HOST:PORT (the baseline, comparisons only)")
    r.add_argument("--command", dest="command_url", required=True,
                   help="where to send commands: lcp://HOST:PORT (LCP) or mavlink://HOST:PORT "
                        "(SET_ATTITUDE_TARGET over UDP, signed with --key)")
    add_preset_arg(r, None, "the one stored in the ONNX file; sets the action mapping")
    r.add_argument("--control-hz", type=float, default=50.0,
                   help="control loop rate in Hz, in [1, 1000] (default 50, the training rate)")
    r.add_argument("--stale-ms", type=float, default=50.0,
                   help="failsafe state-age threshold in ms, in (0, 1000] (default 50)")
    r.add_argument("--seconds", type=float, default=None,
                   help="stop after this many seconds, in (0, 604800] (default: run until SIGINT/SIGTERM)")
    r.add_argument("--telemetry", type=path_arg, default=None, help="per-cycle CSV log FILE (default: none)")
    r.add_argument("--max-thrust", type=float, default=None,
                   help="MAVLink: collective thrust in N that maps to 1.0 (default: 4 rotors at max speed); must be "
                        "finite and put the hover thrust m g at 0.15-0.8 of it")
    r.add_argument("--realtime", type=int, default=0, metavar="PRIO",
                   help="run under SCHED_FIFO at this priority (1-99; needs root/CAP_SYS_NICE; default 0: off)")
    add_failsafe_args(r)
    _add_security(r)
    r.set_defaults(_deploy=_run)

    t = dsub.add_parser("twin", help="real-time simulated vehicle behind LCP (for `deploy run` on loopback)",
                        description="Steps the simulator once per 5 ms sub-step in real time with the newest LCP "
                                    "command and sends the true state as LCP; counts hits like `jugglerl eval`.")
    t.add_argument("--state", required=True,
                   help="where to send state: lcp://HOST:PORT (LCP) or json+tcp://HOST:PORT (baseline JSON); the "
                        "runtime's --state")
    t.add_argument("--command", dest="command_url", required=True,
                   help="where to receive commands (the runtime's --command): lcp://BIND_HOST:PORT (LCP) or "
                        "mavlink://BIND_HOST:PORT (SET_ATTITUDE_TARGET, signed with --key: the twin is the flight "
                        "controller)")
    add_preset_arg(t)
    t.add_argument("--seconds", type=float, default=20.0,
                   help="seconds to run after the first command, in (0, 86400] (default 20)")
    t.add_argument("--release-height", type=float, default=None,
                   help="ball release height in m, in (0, 10] (default: randomised as in the preset)")
    add_json_arg(t, "the counts")
    t.add_argument("--twin", default=None, metavar="PRESET|FILE",
                   help="run the sim-to-real twin (racket, airframe, battery, sensors + deployment estimators; "
                        "docs/twin.md) from this twin preset (paper, ideal) or YAML file, and send the estimated "
                        "state; default: the plain simulator sending the true state")
    t.add_argument("--estimator-mocap-delay-ms", type=float, default=None, metavar="MS",
                   help="--twin: the mocap delay the twin's estimators compensate (fuse each sample at the time it "
                        "was taken), ms in [0, 200]; the true delay is the twin config's sensing.mocap_latency_s "
                        "(default: the twin config's sensing.estimator_mocap_delay_s)")
    t.add_argument("--seed", type=int, default=0, help="--twin: seed of the trial, in [0, 2^32) (default 0)")
    t.add_argument("--time-scale", type=float, default=1.0,
                   help="--twin: simulated s per wall-clock s, in (0, 1] (default 1, real time; e.g. 0.5 on a slow "
                        "machine, "
                        "with `deploy run --control-hz 25 --stale-ms 100`)")
    t.add_argument("--realtime", type=int, default=0, metavar="PRIO",
                   help="run under SCHED_FIFO at this priority (1-99; needs root/CAP_SYS_NICE; default 0: off)")
    _add_security(t)
    t.set_defaults(_deploy=_twin)

    k = dsub.add_parser("keygen", help="write a new pre-shared key file (mode 0600) for --key",
                        description="Writes 32 random bytes as 64 hex characters; give the same file to the state "
                                    "sender, `deploy run` and the command receiver (twin or flight controller).")
    k.add_argument("--out", type=path_arg, required=True, metavar="FILE", help="key FILE to write")
    k.add_argument("--force", action="store_true", help="replace an existing key file")
    k.set_defaults(_deploy=_keygen)

    pl = dsub.add_parser("plot", help="plot a runtime telemetry CSV (timing, state age, actions, commands)",
                         description="Four-panel PNG from `deploy run --telemetry` output.")
    pl.add_argument("telemetry", type=path_arg, help="telemetry CSV written by `jugglerl deploy run --telemetry`")
    pl.add_argument("--out", type=path_arg, required=True, help="output PNG FILE")
    pl.set_defaults(_deploy=_plot)

    b = dsub.add_parser("bench", help="latency benchmarks: onnx, transport (LCP vs baseline), loop jitter",
                        description="Timing benchmarks; results print as a table and optionally as JSON.")
    b.add_argument("what", choices=("onnx", "transport", "loop", "estimation", "closed-loop", "soak"),
                   help="onnx: inference latency at batch 1; transport: LCP/UDP vs JSON/TCP one-way latency and "
                        "staleness seen by a 50 Hz loop; loop: runtime period jitter with a fake vehicle; "
                        "estimation: drone and ball filter velocity RMSE and lag on simulated sensor streams; "
                        "closed-loop: the policy juggling the twin with state over LCP vs the baseline; soak: "
                        "`deploy run` against the continuous twin for --seconds (e.g. 1800): memory, latency per "
                        "minute, failsafe cycles")
    b.add_argument("--policy", type=path_arg, default=None,
                   help="policy.onnx (default: export the shipped policy to a temporary file)")
    b.add_argument("--seconds", type=float, default=60.0,
                   help="duration of transport/loop/closed-loop/soak runs in s, in (0, 86400] (default 60)")
    b.add_argument("--state-hz", type=float, default=200.0,
                   help="transport/loop: rate of the simulated state stream in Hz, in [1, 10000] (default 200)")
    b.add_argument("--repeats", type=int, default=1, help="closed-loop: runs per transport, in [1, 100] (default 1)")
    b.add_argument("--iters", type=int, default=20000,
                   help="onnx: inference calls, in [1, 10000000] (default 20000)")
    b.add_argument("--plot", type=path_arg, default=None,
                   help="transport: write the Fig. 5-style PNG FILE here (default: none)")
    add_json_arg(b, "the numbers")
    b.add_argument("--realtime", type=int, default=0, metavar="PRIO",
                   help="run the benchmark's processes (receiver, sender, runtime) under SCHED_FIFO at this "
                        "priority (default 0: off)")
    b.set_defaults(_deploy=_bench)
    return p


def run(args: argparse.Namespace) -> int:
    return args._deploy(args)


def _run(args: argparse.Namespace) -> int:
    import logging
    import signal

    import torch

    from jugglerl.deploy.endpoints import COMMAND_SINKS, STATE_SOURCES, open_command_sink, open_state_source
    from jugglerl.deploy.export import OnnxPolicy
    from jugglerl.deploy.mavlink_sink import check_max_thrust
    from jugglerl.deploy.realtime import set_realtime
    from jugglerl.deploy.runtime import Runtime, RuntimeConfig
    from jugglerl.task.config import TaskConfig
    from jugglerl.task.interface import max_collective_thrust

    # every argument is checked before anything is loaded, bound or written
    rate = check_range(args.control_hz, "--control-hz", 1.0, 1000.0, unit="Hz")
    stale = check_range(args.stale_ms, "--stale-ms", 0.0, 1000.0, unit="ms", low_open=True)
    seconds = check_range(args.seconds, "--seconds", 0.0, WEEK_S, unit="s", low_open=True)
    if args.max_thrust is not None:
        check_max_thrust(args.max_thrust, what="--max-thrust")
    check_count(args.realtime, "--realtime", 0, 99)
    _endpoint(args.state, STATE_SOURCES, "--state", receiver=True)
    _endpoint(args.command_url, COMMAND_SINKS, "--command", receiver=False)
    security = _security(args)
    policy_path = check_input_file(args.policy, "--policy", "policy file")
    check_output_file(args.telemetry, "--telemetry")
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    from jugglerl.deploy.safety import SafetyConfig

    policy = OnnxPolicy(policy_path)
    task = TaskConfig.preset(args.preset or policy.preset)
    cfg = RuntimeConfig(rate_hz=rate, stale_after=stale / 1000.0, duration=seconds,
                        safety=failsafe_config(args, SafetyConfig(), task))
    hover = task.sim.quad.mass * task.sim.quad.gravity
    max_thrust = max_collective_thrust(task.sim.quad) if args.max_thrust is None else args.max_thrust
    if args.max_thrust is not None:
        check_max_thrust(max_thrust, hover, "--max-thrust")
    set_realtime(args.realtime)
    sink = _open("--command", open_command_sink, args.command_url, security, max_thrust=max_thrust,
                 hover_thrust=hover)
    try:
        source = _open("--state", open_state_source, args.state, security)
    except Exception:
        sink.close()
        raise
    try:
        runtime = Runtime(policy, source, sink, task, cfg, telemetry=args.telemetry)
    except Exception:
        sink.close()
        source.close()
        raise

    def on_signal(signum, _frame):
        logging.getLogger("jugglerl.deploy").info("signal %d: stopping", signum)
        runtime.stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(f"deploy: policy {policy_path} (preset {task.name}), state {args.state} (bound {_bound(source)}), "
          f"command {args.command_url}, {rate:g} Hz", flush=True)
    try:
        summary = runtime.run()
    finally:
        runtime.close()
    print("deploy: stopped, sockets closed:", json.dumps(summary), flush=True)
    return 0


def _twin(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.deploy.endpoints import COMMAND_SOURCES, STATE_SINKS
    from jugglerl.deploy.realtime import set_realtime
    from jugglerl.deploy.twin import SimVehicle, SimVehicleConfig

    seconds = check_range(args.seconds, "--seconds", 0.0, DAY_S, unit="s", low_open=True)
    height = check_range(args.release_height, "--release-height", 0.0, 10.0, unit="m", low_open=True)
    check_count(args.seed, "--seed", 0, 2**32 - 1)
    scale = check_range(args.time_scale, "--time-scale", 0.0, 1.0, low_open=True)
    check_count(args.realtime, "--realtime", 0, 99)
    _endpoint(args.state, STATE_SINKS, "--state", receiver=False)
    _endpoint(args.command_url, COMMAND_SOURCES, "--command", receiver=True)
    check_output_file(args.json, "--json", stdout_ok=True)
    if args.twin is not None:
        from jugglerl.twin.config import TWIN_PRESETS

        if args.twin not in TWIN_PRESETS:
            check_input_file(args.twin, "--twin")
    if args.estimator_mocap_delay_ms is not None:
        if args.twin is None:
            raise ValueError("--estimator-mocap-delay-ms needs --twin (the plain simulator sends the true state)")
        check_range(args.estimator_mocap_delay_ms, "--estimator-mocap-delay-ms", 0.0, 200.0,
                     unit="ms")
    security = _security(args)
    torch.set_num_threads(1)
    cfg = SimVehicleConfig(preset=args.preset, seconds=seconds, release_height=height)
    set_realtime(args.realtime)
    if args.twin is not None:
        from dataclasses import replace

        from jugglerl.twin.config import load_twin
        from jugglerl.twin.realtime import RealtimeConfig, RealtimeTwin

        effects = load_twin(args.twin)
        if args.estimator_mocap_delay_ms is not None:
            effects = replace(effects, sensing=replace(effects.sensing,
                                                       estimator_mocap_delay_s=args.estimator_mocap_delay_ms * 1e-3))
        if args.preset != "real":
            effects = replace(effects, task_preset=args.preset)
        rcfg = RealtimeConfig(seconds=seconds, release_height=height, seed=args.seed, time_scale=scale)
        twin = _open("--command", lambda url, *a: RealtimeTwin(effects, rcfg, args.state, url, *a), args.command_url,
                     security)
    else:
        twin = _open("--command", lambda url, *a: SimVehicle(cfg, args.state, url, *a), args.command_url, security)
    print(f"twin: state -> {args.state}, commands <- {args.command_url} (bound {_bound(twin.rx)}); waiting for the "
          "first command", flush=True)
    try:
        result = twin.run()
    finally:
        twin.close()
    print("twin:", json.dumps(result), flush=True)
    write_json(args.json, result)
    return 0


def _keygen(args: argparse.Namespace) -> int:
    from jugglerl.deploy.security import write_key_file

    path = check_output_file(args.out, "--out", symlink_ok=False)
    try:
        written = write_key_file(path, overwrite=args.force)
    except ValueError as exc:
        raise ValueError(f"--out: {exc}") from None
    print(f"wrote {written} (mode 0600); give this file to every end with --key")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from jugglerl.deploy.telemetry import plot_telemetry

    telemetry = check_input_file(args.telemetry, "telemetry", "telemetry file")
    out = check_output_file(args.out, "--out")
    print(f"wrote {plot_telemetry(telemetry, out)}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    import tempfile

    import torch

    from jugglerl.deploy import bench
    from jugglerl.deploy.realtime import set_realtime

    seconds = check_range(args.seconds, "--seconds", 0.0, DAY_S, unit="s", low_open=True)
    state_hz = check_range(args.state_hz, "--state-hz", 1.0, 10000.0, unit="Hz")
    check_count(args.repeats, "--repeats", 1, 100)
    check_count(args.iters, "--iters", 1, 10_000_000)
    check_count(args.realtime, "--realtime", 0, 99)
    check_input_file(args.policy, "--policy", "policy file")
    check_output_file(args.plot, "--plot")
    check_output_file(args.json, "--json", stdout_ok=True)
    torch.set_num_threads(1)
    set_realtime(args.realtime)  # children (senders, runtimes) inherit or set it themselves
    with tempfile.TemporaryDirectory() as tmp:
        policy = args.policy
        if policy is None and args.what in ("onnx", "loop", "closed-loop", "soak"):
            from jugglerl.deploy.export import export_onnx

            policy = Path(tmp) / "policy.onnx"
            export_onnx("default", policy)
        if args.what == "onnx":
            result = bench.bench_onnx(policy, iters=args.iters)
        elif args.what == "transport":
            result = bench.bench_transport(seconds=seconds, rate_hz=state_hz, plot=args.plot, realtime=args.realtime)
        elif args.what == "closed-loop":
            result = bench.bench_closed_loop(policy, seconds=seconds, repeats=args.repeats)
        elif args.what == "soak":
            from jugglerl.deploy.soak import bench_soak

            result = bench_soak(policy, seconds=seconds, realtime=args.realtime)
        elif args.what == "loop":
            result = bench.bench_loop(policy, seconds=seconds, rate_hz=state_hz, realtime=args.realtime)
        else:
            from jugglerl.estimation.sensor_sim import evaluate_ball_tracker, evaluate_drone_filter

            result = {"bench": "estimation", "drone": evaluate_drone_filter(seconds),
                      "ball": evaluate_ball_tracker(seconds)}
    print(bench.format_result(result))
    if args.plot is not None and args.what == "transport":
        print(f"wrote {args.plot}")
    write_json(args.json, result)
    return 0
