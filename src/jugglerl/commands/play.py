"""``jugglerl play``: run one episode of a policy, print its hits, write a video and a trajectory plot."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from jugglerl.commands.options import (
    MAX_SECONDS,
    add_device_arg,
    add_policy_args,
    add_threads_arg,
    check_checkpoint,
    check_output_dir,
    check_output_file,
    check_range,
    check_seed,
    check_threads,
    path_arg,
)


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("play", help="watch a policy juggle: one episode -> MP4/GIF + trajectory PNG",
                       description="Run one episode with a policy (deterministic), print successful hits, "
                                   "and write DIR/play.mp4 (GIF if ffmpeg fails), DIR/trajectory.png and "
                                   "DIR/trajectory.npz (replay it with 'jugglerl view'); --html FILE adds a 3-D "
                                   "replay page.")
    add_policy_args(p)
    p.add_argument("--seconds", type=float, default=20.0, help="episode length in seconds (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episode's randomisation (default 0)")
    p.add_argument("--out", type=path_arg, default=Path("out/play"),
                   help="output FOLDER for play.mp4 and trajectory.png (default out/play)")
    p.add_argument("--no-video", action="store_true", help="skip the video (plot only)")
    p.add_argument("--html", type=path_arg, default=None, metavar="FILE",
                   help="also write a self-contained 3-D replay page (three.js, opens offline) to FILE "
                        "(default: none)")
    p.add_argument("--rerun", type=path_arg, default=None, metavar="FILE",
                   help="also write a Rerun recording (.rrd) to FILE; needs pip install 'jugglerl[rerun]' "
                        "(default: none)")
    p.add_argument("--fps", type=int, default=25, help="video frame rate (default 25)")
    add_device_arg(p)
    add_threads_arg(p)
    return p


def run(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.devices import resolve_device
    from jugglerl.registry import make_task, portable_path
    from jugglerl.training.checkpoints import load_policy
    from jugglerl.viz.plots import plot_trajectory
    from jugglerl.viz.trajectory import rollout

    check_range(args.seconds, "--seconds", 0.0, MAX_SECONDS, low_open=True, unit="s")
    if not 1 <= args.fps <= 50:
        raise ValueError(f"--fps must be in 1..50 (got {args.fps})")
    check_seed(args.seed)
    check_checkpoint(args.checkpoint)
    check_output_dir(args.out, "--out")
    check_output_file(args.html, "--html")
    check_output_file(args.rerun, "--rerun")
    check_threads(args.threads)
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    task = make_task(args.preset, args.params)
    policy = load_policy(args.checkpoint, preset=args.preset, device=device)

    traj = rollout(policy, task, seconds=args.seconds, seed=args.seed, device=device)
    cause = traj.cause if traj.cause != "time_out" else "time limit reached (survived)"
    print(f"policy: {portable_path(policy.meta.get('path'))}")
    print(f"successful hits: {traj.successful_hits}   hits: {traj.hits}   duration: {traj.duration:.2f} s "
          f"of {args.seconds:g} s   ended: {cause or 'not ended'}")

    args.out.mkdir(parents=True, exist_ok=True)
    png = plot_trajectory(traj, args.out / "trajectory.png")
    print(f"trajectory plot: {png}")
    print(f"trajectory data: {traj.save_npz(args.out / 'trajectory.npz')}")
    if args.html is not None:
        from jugglerl.viz.html_viewer import ViewerGeometry, write_viewer

        title = f"jugglerl play: {args.preset}, seed {args.seed}, {traj.successful_hits} successful hits"
        page = write_viewer([traj], args.html, title=title, geometry=ViewerGeometry.from_params(task.sim))
        print(f"3-D replay: {page} (open it in a browser)")
    if args.rerun is not None:
        from jugglerl.viz.html_viewer import ViewerGeometry
        from jugglerl.viz.rerun_export import write_rrd

        print(f"Rerun recording: {write_rrd(traj, args.rerun, ViewerGeometry.from_params(task.sim))} "
              "(open it with: rerun FILE)")
    if not args.no_video:
        from jugglerl.viz.video import write_video

        t0 = time.perf_counter()
        video = write_video(traj, args.out / "play.mp4", task, fps=args.fps)
        print(f"video: {video} ({time.perf_counter() - t0:.1f} s to render)")
    return 0
