"""``jugglerl sysid``: calibrate the simulator from logs (thrust, restitution, drag), make synthetic logs,
write the default parameter file. See docs/sysid.md for the workflow."""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace
from pathlib import Path

from jugglerl.commands.options import (
    add_json_arg,
    add_preset_arg,
    check_count,
    check_input_file,
    check_output_file,
    check_range,
    path_arg,
    show_path,
    write_json,
)
from jugglerl.sysid.limits import (
    MASS_RANGE_KG,
    MAX_MIN_BOUNCES,
    MAX_NOISE_M,
    MAX_SAMPLES,
    MAX_SEEDS,
    MAX_SEGMENTS,
    OMEGA_MAX_RANGE_RAD_S,
    OUTER_RADIUS_RANGE_M,
    RATE_RANGE_HZ,
)

PARAMS_DEFAULT = "default: the twin preset's physics, the paper's values with the racket annulus to 10 cm"
"""What every sysid tool uses when --params is not given (``_base``)."""

def _check_log(path: Path, flag: str) -> None:
    """An input log: a readable file, or a folder that is a ROS 2 bag (:func:`check_input_file`)."""
    check_input_file(path, flag, "log", folder_ok=True)
    if path.is_dir():
        from jugglerl.sysid.log_import import is_rosbag

        if not is_rosbag(path):
            raise ValueError(f"{flag} {show_path(path)} is a folder but not a ROS 2 bag (no metadata.yaml)")


def _check_topics(args: argparse.Namespace) -> None:
    from jugglerl.sysid.log_import import MAX_TOPIC_CHARS, valid_topic

    for role in ("quad", "ball", "throttle"):
        topic = getattr(args, f"{role}_topic")
        if not valid_topic(topic):
            raise ValueError(f"--{role}-topic {show_path(repr(topic))} is not a ROS 2 topic name (e.g. /quad/pose: "
                             f"letters, digits, _ and single slashes, no leading digit, at most "
                             f"{MAX_TOPIC_CHARS} characters)")


def _check_common(args: argparse.Namespace) -> None:
    """The flags every fitting tool shares (--log, --params, --out, --json, topics), before any work."""
    for path in args.log:
        _check_log(path, "--log")
    for path in getattr(args, "step_log", None) or []:
        _check_log(path, "--step-log")
    check_input_file(args.params, "--params")
    check_output_file(args.out, "--out")
    check_output_file(args.json, "--json", stdout_ok=True)
    _check_topics(args)


def _topic_args(p: argparse.ArgumentParser) -> None:
    """--quad-topic / --ball-topic / --throttle-topic: the ROS 2 bag topics of each stream."""
    from jugglerl.sysid.log_import import DEFAULT_TOPICS

    for role, what in (("quad", "drone pose (PoseStamped, PoseWithCovarianceStamped, TransformStamped, Odometry)"),
                       ("ball", "ball position (as --quad-topic, or PointStamped)"),
                       ("throttle", "collective throttle 0..1 (std_msgs Float32/Float64)")):
        p.add_argument(f"--{role}-topic", default=DEFAULT_TOPICS[role], metavar="TOPIC",
                       help=f"ROS 2 bags: topic of the {what} (default {DEFAULT_TOPICS[role]})")


def _common(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--log", type=path_arg, nargs="+", required=True, metavar="FILE",
                   help=f"log(s) with {what}: CSV (format: docs/sysid.md), PX4 ULog (.ulg) or ROS 2 bag (folder, "
                        ".db3 or .mcap); several are used together")
    _topic_args(p)
    p.add_argument("--params", type=path_arg, default=None, metavar="FILE",
                   help=f"parameter file with the measured values the fit needs ({PARAMS_DEFAULT})")
    p.add_argument("--out", type=path_arg, default=None, metavar="FILE",
                   help="write the --params file with the fitted values to this YAML FILE (may be the --params "
                        "file) (default: none, print only)")
    add_json_arg(p)


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("sysid", help="system identification: calibrate the simulator's parameters from logs",
                       description="Fit physical parameters from mocap/flight logs and write a parameter file "
                                   "that train/eval/play load with --params (docs/sysid.md).")
    tools = p.add_subparsers(dest="tool", metavar="TOOL", required=True)

    t = tools.add_parser("thrust", help="k_f from hover throttle and mass; T_m from a throttle-step log",
                         description="k_f = m (g + a_z) / (4 mean(throttle cos tilt) omega_max^2) over hover "
                                     "segments (the paper's method); optionally the motor time constant T_m "
                                     "from throttle steps.")
    _common(t, "throttle, drone height and attitude while hovering")
    t.add_argument("--step-log", type=path_arg, nargs="+", default=None, metavar="FILE",
                   help="log(s) with open-loop throttle steps to fit the motor time constant T_m (default: none)")
    t.add_argument("--mass", type=float, default=None,
                   help=f"measured total mass in kg, {MASS_RANGE_KG[0]:g} to {MASS_RANGE_KG[1]:g} (default: --params)")
    t.add_argument("--omega-max", type=float, default=None,
                   help=f"maximum rotor speed in rad/s, {OMEGA_MAX_RANGE_RAD_S[0]:g} to {OMEGA_MAX_RANGE_RAD_S[1]:g} "
                        "(default: --params)")

    r = tools.add_parser("restitution", help="restitution zones from drop tests + heat-map PNG",
                         description="Detect bounces of balls dropped on the hovering racket, estimate e per "
                                     "bounce from the relative normal velocity (drag, recoil by momentum), fit "
                                     "the sweet-spot radius and e_sweet/e_outer, draw a Fig. 4-style heat map.")
    _common(r, "the ball marker and the drone pose during drop tests")
    r.add_argument("--outer-radius", type=float, default=None,
                   help=f"physical racket radius in m, {OUTER_RADIUS_RANGE_M[0]:g} to {OUTER_RADIUS_RANGE_M[1]:g} "
                        "(default: --params racket.outer_radius)")
    r.add_argument("--plot", type=path_arg, default=None, metavar="FILE",
                   help="heat-map PNG FILE (default: next to --out as <out>_heatmap.png; none without --out)")
    r.add_argument("--min-bounces", type=int, default=10,
                   help=f"fewest usable bounces to accept, 6 to {MAX_MIN_BOUNCES} (default 10)")

    d = tools.add_parser("drag", help="ball drag coefficient C_d from free-flight tracks",
                         description="Find free-flight ball tracks (|a + g| small) and fit p'' = g - k|v|v; "
                                     "C_d = 2 m k / (rho pi r^2) with the ball mass, radius and air density "
                                     "from --params.")
    _common(d, "the ball marker in free flight (throws)")

    s = tools.add_parser("synth", help="synthetic logs from the simulator with known parameters",
                         description="Simulate hover, throttle-step, drop-test or throw segments and write a "
                                     "log with mocap noise, dropouts and the given rate.")
    s.add_argument("kind", choices=("hover", "step", "drop", "throw"), help="what the log records")
    s.add_argument("--out", type=path_arg, required=True, metavar="FILE", help="CSV log to write")
    s.add_argument("--params", type=path_arg, default=None, metavar="FILE", help=f"true parameters ({PARAMS_DEFAULT})")
    s.add_argument("--segments", type=int, default=None,
                   help=f"segments: drops, throws, step runs or hover runs, 1 to {MAX_SEGMENTS}, at most "
                        f"{MAX_SAMPLES:,} samples in all (default hover 4, step 4, drop 80, throw 8)")
    s.add_argument("--seed", type=int, default=0, help="seed, >= 0 (default 0)")
    s.add_argument("--noise", type=float, default=0.001,
                   help=f"mocap position noise std in m, 0 to {MAX_NOISE_M:g} (default 0.001)")
    s.add_argument("--mocap-hz", type=float, default=120.0,
                   help=f"mocap sample rate in Hz, {RATE_RANGE_HZ[0]:g} to {RATE_RANGE_HZ[1]:g} (default 120)")
    s.add_argument("--dropout", type=float, default=0.02,
                   help="fraction of lost mocap samples, 0 to < 0.5 (default 0.02)")

    a = tools.add_parser("accuracy", help="recovery errors of the tools on synthetic logs (several seeds)",
                         description="Simulate hover, step, drop and throw logs with known parameters for each "
                                     "seed, fit them, and print the errors against the truth and the targets.")
    a.add_argument("--seeds", type=int, default=5, help=f"seeds 0..N-1, N from 1 to {MAX_SEEDS} (default 5)")
    a.add_argument("--params", type=path_arg, default=None, metavar="FILE", help=f"true parameters ({PARAMS_DEFAULT})")
    a.add_argument("--noise", type=float, default=0.001,
                   help=f"mocap position noise std in m, 0 to {MAX_NOISE_M:g} (default 0.001)")
    add_json_arg(a, "the errors")

    c = tools.add_parser("convert", help="a PX4 ULog or ROS 2 bag -> the CSV log format",
                         description="Read a PX4 ULog (.ulg) or a ROS 2 bag and write it in the CSV log format "
                                     "every sysid tool reads (column mapping: docs/sysid.md).")
    c.add_argument("--log", type=path_arg, required=True, metavar="FILE", help="the ULog file or ROS 2 bag")
    c.add_argument("--out", type=path_arg, required=True, metavar="FILE", help="CSV FILE to write")
    _topic_args(c)

    q = tools.add_parser("params", help="write a parameter file (the paper's values or a preset's)",
                         description="Write the physical parameters of a preset as a commented YAML file.")
    q.add_argument("--out", type=path_arg, required=True, metavar="FILE", help="YAML FILE to write")
    add_preset_arg(q, None, "the paper's values")
    return p


def _base(path: Path | None):
    """The --params file, or (the same default for every sysid tool) the twin preset's physics."""
    from jugglerl.params_file import load_params
    from jugglerl.task.config import TaskConfig

    return TaskConfig.preset("twin").sim if path is None else load_params(path)


def _topics(args: argparse.Namespace) -> dict[str, str]:
    return {role: getattr(args, f"{role}_topic") for role in ("quad", "ball", "throttle")}


def _logs(paths: list[Path], args: argparse.Namespace):
    from jugglerl.sysid.log_format import concat_logs
    from jugglerl.sysid.log_import import read_any_log

    return concat_logs([read_any_log(p, _topics(args)) for p in paths])


def _convert(args: argparse.Namespace) -> int:
    import numpy as np

    from jugglerl.sysid.log_format import write_log
    from jugglerl.sysid.log_import import read_any_log

    _check_log(args.log, "--log")
    check_output_file(args.out, "--out")
    _check_topics(args)
    log = read_any_log(args.log, _topics(args))
    write_log(args.out, log)
    counts = ", ".join(f"{name} {int(np.isfinite(values).sum())}" for name, values in log.columns.items())
    print(f"wrote {args.out}: {len(log)} rows, {log.t[-1]:.1f} s; samples per column: {counts}")
    return 0


def _history(path: Path | None) -> list[str]:
    if path is None or not path.is_file():
        return []
    return [line[2:] for line in path.read_text().splitlines() if line.startswith("# sysid ")]


def _write(args: argparse.Namespace, sim, note: str, result: dict) -> None:
    from jugglerl.params_file import save_params

    if args.out is not None:
        stamp = time.strftime("%Y-%m-%d %H:%M")
        logs = ", ".join(str(p) for p in [*args.log, *(getattr(args, "step_log", None) or [])])
        header = "\n".join([*_history(args.params), f"sysid {args.tool} {stamp}: {note} (logs: {logs})"])
        save_params(args.out, sim, header)
        print(f"wrote {args.out}")
    write_json(args.json, result)


def _thrust(args: argparse.Namespace) -> int:
    from jugglerl.sysid.thrust import fit_motor_time_constant, fit_thrust

    _check_common(args)
    sim = _base(args.params)
    quad = sim.quad
    mass = quad.mass if args.mass is None else args.mass
    omega_max = quad.omega_max if args.omega_max is None else args.omega_max
    check_range(mass, "--mass" if args.mass is not None else "quad.mass of --params", *MASS_RANGE_KG, unit="kg")
    check_range(omega_max, "--omega-max" if args.omega_max is not None else "quad.omega_max of --params",
                *OMEGA_MAX_RANGE_RAD_S, unit="rad/s")
    fit = fit_thrust(_logs(args.log, args), mass, omega_max, quad.gravity)
    print(f"k_f = {fit.k_f:.4e} N/(rad/s)^2   (f_max {fit.f_max:.3f} N per rotor, hover throttle "
          f"{fit.hover_throttle:.4f}; {fit.duration_s:.1f} s of hover in {fit.segments} segments; mass {mass:g} kg, "
          f"omega_max {omega_max:g} rad/s)")
    changes = {"mass": mass, "omega_max": omega_max, "k_f": float(fit.k_f)}
    result = {"k_f": fit.k_f, "f_max": fit.f_max, "hover_throttle": fit.hover_throttle,
              "hover_s": fit.duration_s, "mass": mass, "omega_max": omega_max}
    note = f"k_f {fit.k_f:.4e}"
    if args.step_log:
        motor = fit_motor_time_constant(_logs(args.step_log, args))
        print(f"T_m = {motor.time_constant:.4f} s   ({motor.steps} throttle steps, height rms "
              f"{motor.rms_m * 1000:.2f} mm)")
        changes["motor_time_constant"] = float(motor.time_constant)
        result.update(motor_time_constant=motor.time_constant, steps=motor.steps)
        note += f", T_m {motor.time_constant:.4f} s"
    _write(args, replace(sim, quad=replace(quad, **changes)), note, result)
    return 0


def _restitution(args: argparse.Namespace) -> int:
    from jugglerl.sysid.heatmap import plot_restitution_heatmap
    from jugglerl.sysid.restitution import RestitutionConfig, fit_restitution

    _check_common(args)
    check_range(args.outer_radius, "--outer-radius", *OUTER_RADIUS_RANGE_M, unit="m")
    check_count(args.min_bounces, "--min-bounces", 6, MAX_MIN_BOUNCES)
    plot = args.plot
    if plot is None and args.out is not None:
        plot = args.out.with_name(f"{args.out.stem}_heatmap.png")
    check_output_file(plot, "--plot" if args.plot is not None else "--out (its heat map)")
    if plot is not None:
        from jugglerl.sysid.heatmap import IMAGE_SUFFIXES

        if plot.suffix.lower() not in IMAGE_SUFFIXES:
            raise ValueError(f"--plot {show_path(plot)}: give an image FILE ending in .png (or "
                             f"{', '.join(x for x in IMAGE_SUFFIXES if x != '.png')})")
    sim = _base(args.params)
    if args.outer_radius is not None:
        sim = replace(sim, racket=replace(sim.racket, outer_radius=args.outer_radius,
                                          sweet_radius=min(sim.racket.sweet_radius, args.outer_radius)))
    fit = fit_restitution(_logs(args.log, args), sim, RestitutionConfig(min_bounces=args.min_bounces))
    print(f"sweet-spot radius = {fit.sweet_radius * 100:.2f} cm   e_sweet = {fit.e_sweet:.3f} +- "
          f"{fit.e_sweet_std:.4f} ({fit.n_sweet} bounces)   e_outer = {fit.e_outer:.3f} +- {fit.e_outer_std:.4f} "
          f"({fit.n_outer} bounces); {fit.rejected} candidate bounces rejected")
    if fit.outside:
        print(f"note: {fit.outside} bounce-like minima beyond racket.outer_radius + 2 cm were ignored; if they "
              f"are racket hits, pass the physical racket radius with --outer-radius")
    if fit.sweet_radius > sim.racket.outer_radius:
        raise ValueError(f"fitted sweet-spot radius {fit.sweet_radius:.4f} m exceeds racket.outer_radius "
                         f"{sim.racket.outer_radius} m: pass the physical racket radius with --outer-radius")
    if plot is not None:
        print(f"heat map: {plot_restitution_heatmap(fit, sim.racket.outer_radius, plot)}")
    racket = replace(sim.racket, sweet_radius=fit.sweet_radius, e_sweet=fit.e_sweet, e_outer=fit.e_outer)
    result = {"sweet_radius": fit.sweet_radius, "e_sweet": fit.e_sweet, "e_outer": fit.e_outer,
              "e_sweet_std": fit.e_sweet_std, "e_outer_std": fit.e_outer_std, "n_sweet": fit.n_sweet,
              "n_outer": fit.n_outer, "rejected": fit.rejected, "outside": fit.outside,
              "bounces": [{"t": b.t, "x": b.x, "y": b.y, "e": b.e, "speed_in": b.speed_in} for b in fit.bounces]}
    note = f"sweet_radius {fit.sweet_radius:.4f} m, e_sweet {fit.e_sweet:.3f}, e_outer {fit.e_outer:.3f}"
    _write(args, replace(sim, racket=racket), note, result)
    return 0


def _drag(args: argparse.Namespace) -> int:
    from jugglerl.sysid.drag import fit_drag

    _check_common(args)
    sim = _base(args.params)
    fit = fit_drag(_logs(args.log, args), sim.ball, sim.quad.gravity)
    print(f"C_d = {fit.drag_coefficient:.3f} +- {fit.drag_coefficient_std:.3f}   (k = {fit.k:.3e} 1/m; "
          f"{fit.tracks} free-flight tracks, {fit.samples} samples, rms {fit.rms_m * 1000:.2f} mm; ball "
          f"{sim.ball.mass * 1000:g} g, r {sim.ball.radius * 100:g} cm)")
    result = {"drag_coefficient": fit.drag_coefficient, "drag_coefficient_std": fit.drag_coefficient_std,
              "k": fit.k, "tracks": fit.tracks, "per_track": list(fit.per_track_cd)}
    ball = replace(sim.ball, drag_coefficient=float(fit.drag_coefficient))
    _write(args, replace(sim, ball=ball), f"C_d {fit.drag_coefficient:.3f}", result)
    return 0


def _synth(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.sysid.log_format import write_log
    from jugglerl.sysid.synth import SynthConfig, segment_samples, synth_log

    segments = {"hover": 4, "step": 4, "drop": 80, "throw": 8}[args.kind] if args.segments is None else args.segments
    check_output_file(args.out, "--out")
    check_input_file(args.params, "--params")
    if not 1 <= segments <= MAX_SEGMENTS:
        raise ValueError(f"--segments must be in [1, {MAX_SEGMENTS}] (got {segments})")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0 (got {args.seed})")
    check_range(args.noise, "--noise", 0.0, MAX_NOISE_M, unit="m")
    check_range(args.mocap_hz, "--mocap-hz", *RATE_RANGE_HZ, unit="Hz")
    if not (math.isfinite(args.dropout) and 0 <= args.dropout < 0.5):
        raise ValueError(f"--dropout must be a fraction in [0, 0.5) (got {args.dropout:g})")
    per = segment_samples(args.kind, args.mocap_hz)
    if segments * per > MAX_SAMPLES:
        raise ValueError(f"--segments {segments} x {per} samples per {args.kind} segment at --mocap-hz "
                         f"{args.mocap_hz:g} = {segments * per} samples; a log holds at most {MAX_SAMPLES}")
    torch.set_num_threads(1)
    sim = _base(args.params)
    cfg = SynthConfig(kind=args.kind, segments=segments, seed=args.seed, rate_hz=args.mocap_hz, noise_m=args.noise,
                      dropout=args.dropout)
    log = synth_log(sim, cfg)
    write_log(args.out, log)
    print(f"wrote {args.out}: {len(log)} rows, {segments} {args.kind} segments, {args.mocap_hz:g} Hz, "
          f"noise {args.noise * 1000:g} mm")
    return 0


def _params(args: argparse.Namespace) -> int:
    from jugglerl.params import SimParams
    from jugglerl.params_file import save_params
    from jugglerl.task.config import TaskConfig

    check_output_file(args.out, "--out")
    sim = SimParams() if args.preset is None else TaskConfig.preset(args.preset).sim
    note = "the paper's values" if args.preset is None else f"physics of the {args.preset} preset"
    save_params(args.out, sim, f"{note}; written by jugglerl sysid params")
    print(f"wrote {args.out}")
    return 0


def _accuracy(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.sysid.accuracy import TARGETS, recovery_errors

    if not 1 <= args.seeds <= MAX_SEEDS:
        raise ValueError(f"--seeds must be in [1, {MAX_SEEDS}] (got {args.seeds})")
    check_range(args.noise, "--noise", 0.0, MAX_NOISE_M, unit="m")
    check_input_file(args.params, "--params")
    check_output_file(args.json, "--json", stdout_ok=True)
    torch.set_num_threads(1)
    sim = _base(args.params)
    rows = []
    print("seed  " + "  ".join(f"{k:>18}" for k in TARGETS))
    for seed in range(args.seeds):
        err = recovery_errors(sim, seed, noise_m=args.noise)
        rows.append(err)
        print(f"{seed:4d}  " + "  ".join(f"{err[k]:+18.4f}" for k in TARGETS))
    worst = {k: max(abs(r[k]) for r in rows) for k in TARGETS}
    print("worst " + "  ".join(f"{worst[k]:18.4f}" for k in TARGETS))
    print("target" + "  ".join(f"{TARGETS[k]:18.4f}" for k in TARGETS))
    ok = all(worst[k] < TARGETS[k] for k in TARGETS)
    print("all targets met" if ok else "some targets missed")
    write_json(args.json, {"errors": rows, "worst": worst, "targets": TARGETS})
    return 0 if ok else 1


def run(args: argparse.Namespace) -> int:
    return {"thrust": _thrust, "restitution": _restitution, "drag": _drag, "synth": _synth,
            "params": _params, "accuracy": _accuracy, "convert": _convert}[args.tool](args)
