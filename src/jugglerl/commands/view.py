"""``jugglerl view``: turn saved episodes (``trajectory.npz`` from ``jugglerl play``) into a 3-D replay page."""

from __future__ import annotations

import argparse

from jugglerl.commands.options import add_preset_arg, check_input_file, check_output_file, path_arg


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("view", help="3-D replay page (HTML, offline) of saved episodes (trajectory .npz files)",
                       description="Write one self-contained HTML page (three.js inlined, no network needed) that "
                                   "replays the given episodes in 3-D: timeline, play/pause, speed, orbit/zoom, "
                                   "an episode picker when several files are given.")
    p.add_argument("trajectories", type=path_arg, nargs="+", metavar="TRAJECTORY.npz",
                   help="episode files written by 'jugglerl play' (DIR/trajectory.npz) or Trajectory.save_npz")
    p.add_argument("--out", type=path_arg, default=None, metavar="FILE",
                   help="page to write, a FILE (default: the first trajectory file with .html)")
    add_preset_arg(p, default=None, none_means="the preset stored in the first file; its racket/ball sizes are drawn")
    p.add_argument("--params", type=path_arg, default=None, metavar="FILE",
                   help="YAML parameter file whose racket/ball sizes are drawn, as for play (default: none)")
    p.add_argument("--rerun", type=path_arg, default=None, metavar="FILE",
                   help="also write the first episode as a Rerun recording (.rrd); needs pip install "
                        "'jugglerl[rerun]' (default: none)")
    p.add_argument("--title", default=None, help="page title (default: the file names)")
    return p


def run(args: argparse.Namespace) -> int:
    from jugglerl.registry import make_task
    from jugglerl.task.config import PRESETS
    from jugglerl.viz.html_viewer import ViewerGeometry, default_label, write_viewer
    from jugglerl.viz.trajectory import Trajectory

    for p in args.trajectories:
        check_input_file(p, "TRAJECTORY.npz")
    out = args.out or args.trajectories[0].with_suffix(".html")
    check_output_file(out, "--out")
    check_output_file(args.rerun, "--rerun")
    trajs = [Trajectory.load_npz(p) for p in args.trajectories]
    preset = args.preset or trajs[0].preset
    if preset in PRESETS or args.params is not None:
        geometry = ViewerGeometry.from_params(make_task(preset if preset in PRESETS else "real", args.params).sim)
    else:  # a file from a custom task: default sizes
        geometry = ViewerGeometry()
    labels = [f"{p.name}: {default_label(t, i)}" for i, (p, t) in enumerate(zip(args.trajectories, trajs, strict=True))]
    title = args.title or "jugglerl replay: " + ", ".join(p.name for p in args.trajectories)
    page = write_viewer(trajs, out, labels=labels, title=title, geometry=geometry)
    for lab in labels:
        print(lab)
    print(f"3-D replay: {page} (open it in a browser)")
    if args.rerun is not None:
        from jugglerl.viz.rerun_export import write_rrd

        print(f"Rerun recording: {write_rrd(trajs[0], args.rerun, geometry)} (open it with: rerun FILE)")
    return 0
