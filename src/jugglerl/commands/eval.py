"""``jugglerl eval``: the paper's metric for a controller (successful hits in 60 s episodes).

``--controller policy`` (default) runs a trained policy; ``--controller mbpp`` the model-based
baseline (``jugglerl.baseline``) through the same loop."""

from __future__ import annotations

import argparse

from jugglerl.commands.options import (
    MAX_EPISODES,
    MAX_SECONDS,
    add_device_arg,
    add_json_arg,
    add_mbpp_args,
    add_no_progress_arg,
    add_policy_args,
    add_threads_arg,
    check_checkpoint,
    check_controller_args,
    check_count,
    check_output_file,
    check_range,
    check_seed,
    check_target_apex,
    check_threads,
    controller_options,
    path_arg,
    progress_enabled,
    write_json,
)
from jugglerl.registry import CONTROLLERS, make_controller, make_task


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("eval", help="evaluate a policy or MBPP with the paper's metric",
                       description="Successful hits per episode (mean/std/min/max), survival, apex error, "
                                   "contact radius; deterministic policy (mean action) or the MBPP baseline.")
    add_policy_args(p)
    add_controller_args(p)
    p.add_argument("--episodes", type=int, default=100, help="episodes (default 100)")
    p.add_argument("--seconds", type=float, default=60.0, help="episode length in seconds (default 60)")
    p.add_argument("--release-height", type=float, default=None,
                   help="fixed ball release height in m (turns off release-height randomisation; default: "
                        "randomised as in the preset)")
    p.add_argument("--restitution", type=float, default=None,
                   help="fixed sweet-spot restitution (turns off restitution randomisation; default: "
                        "randomised as in the preset)")
    p.add_argument("--ball-mass", type=float, default=None,
                   help="ball mass in kg, e.g. 0.005 (default: the preset's, randomised as in the preset)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    add_device_arg(p)
    add_json_arg(p)
    p.add_argument("--by-start", action="store_true",
                   help="also print lost episodes by release condition (ball offset from the drone, drop height)")
    add_threads_arg(p)
    add_no_progress_arg(p)
    p.add_argument("--html", type=path_arg, default=None, metavar="FILE",
                   help="also write a 3-D replay page of the episodes chosen by --pick (re-runs the same "
                        "episodes with recording: about twice the time; default: none)")
    p.add_argument("--pick", nargs="+", default=["best", "failed"], metavar="WHICH",
                   help="episodes for --html: best, worst, failed, median or episode numbers (default: best failed)")
    return p


def add_controller_args(p: argparse.ArgumentParser) -> None:
    """--controller and the MBPP options."""
    p.add_argument("--controller", default="policy", choices=CONTROLLERS,
                   help="policy (trained, --checkpoint) or mbpp (model-based baseline); default policy")
    add_mbpp_args(p)


def run(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.devices import ENV_BYTES, check_memory, resolve_device
    from jugglerl.evaluation.evaluate import evaluate, format_result, losses_by_start

    check_output_file(args.json, "--json", stdout_ok=True)
    check_output_file(args.html, "--html")
    check_count(args.episodes, "--episodes", 1, MAX_EPISODES)
    check_range(args.seconds, "--seconds", 0.0, MAX_SECONDS, low_open=True, unit="s")
    check_seed(args.seed)
    check_picks(args.pick, args.episodes)
    check_controller_args(args)
    check_checkpoint(args.checkpoint)
    check_threads(args.threads)
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    check_memory(args.episodes, ENV_BYTES, device, "--episodes")  # before any controller allocates them
    task = make_task(args.preset, args.params, args.release_height, args.restitution, args.ball_mass)
    check_target_apex(args.mbpp_target_apex, task)
    controller, name = make_controller(args.controller, task, args.episodes, device, controller_options(args))
    result = evaluate(controller, task, episodes=args.episodes, seconds=args.seconds, seed=args.seed,
                      device=device, progress=progress_enabled(args))
    print(f"controller: {name}")
    print(format_result(result))
    if args.by_start:
        print("lost episodes by release condition (offset = ball-drone horizontal distance, drop = ball above drone):")
        for off, drop, lost, n in losses_by_start(result):
            print(f"  offset {off:>10}  drop {drop:>10}: lost {lost:3d} / {n:3d}")
    if args.json is not None:
        out = result.to_dict()
        out["controller"] = args.controller
        out["checkpoint"] = name if args.controller == "policy" else None
        write_json(args.json, out)
    if args.html is not None:
        write_eval_viewer(args, task, device, result, name)
    return 0


PICK_WORDS = ("best", "worst", "failed", "median")
"""The --pick words (``jugglerl.viz.html_viewer.pick_episodes``); any other pick is an episode number."""


def check_picks(picks: list[str], episodes: int) -> None:
    """ValueError unless every --pick is one of PICK_WORDS or an episode number in 0..episodes-1."""
    for p in picks:
        if p in PICK_WORDS:
            continue
        try:
            idx = int(p)
        except ValueError:
            raise ValueError(f"--pick {p!r}: use {', '.join(PICK_WORDS)} or an episode number") from None
        if not 0 <= idx < episodes:
            raise ValueError(f"--pick {idx}: episode numbers are 0..{episodes - 1} (--episodes {episodes})")


def write_eval_viewer(args: argparse.Namespace, task, device, result, name: str) -> None:
    """Record the evaluated episodes again (same env, seed and loop) and write the --pick ones as a page."""
    from jugglerl.viz.html_viewer import ViewerGeometry, default_label, pick_episodes, write_viewer
    from jugglerl.viz.trajectory import rollout_batch

    controller, _ = make_controller(args.controller, task, args.episodes, device, controller_options(args))
    trajs = rollout_batch(controller, task, episodes=args.episodes, seconds=args.seconds, seed=args.seed,
                          device=device, progress=progress_enabled(args))
    recorded = [float(t.successful_hits) for t in trajs]
    if recorded != result.successful_hits:
        print("warning: the recorded episodes differ from the evaluated ones (a non-deterministic controller?)")
    picks = pick_episodes(trajs, args.pick)
    labels = [f"{which}: {default_label(t, i)}" for i, (which, t) in enumerate(picks)]
    title = f"jugglerl eval: {name}, preset {args.preset}, seed {args.seed}"
    page = write_viewer([t for _, t in picks], args.html, labels=labels, title=title,
                        geometry=ViewerGeometry.from_params(task.sim))
    print(f"3-D replay of {', '.join(labels)}: {page}")
