"""``jugglerl compare heights|restitution``: RL policy vs MBPP across ball release heights (the
paper's Fig. 3) or across the racket's sweet-spot restitution."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jugglerl.commands.options import (
    MAX_EPISODES,
    MAX_SECONDS,
    add_device_arg,
    add_mbpp_args,
    add_no_progress_arg,
    add_policy_args,
    add_threads_arg,
    check_checkpoint,
    check_controller_args,
    check_count,
    check_output_dir,
    check_range,
    check_seed,
    check_target_apex,
    check_threads,
    controller_options,
    path_arg,
    progress_enabled,
)
from jugglerl.registry import CONTROLLERS, make_controller, make_task


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from jugglerl.evaluation.compare import DEFAULT_HEIGHTS, DEFAULT_RESTITUTIONS

    p = sub.add_parser("compare", help="compare controllers (RL policy vs MBPP) across release heights or restitution",
                       description="Evaluate each controller at each fixed release height (heights) or sweet-spot "
                                   "restitution (restitution) with the paper's metric and write results.json, "
                                   "table.md and heights.png / restitution.png to --out. A restitution sweep also "
                                   "records how fast the racket must move for a steady juggle at each value, as a "
                                   "share of what the thrust cap allows, and the restitution below which that is "
                                   "impossible (docs/baseline.md).")
    p.add_argument("what", choices=("heights", "restitution"),
                   help="the sweep: heights (the paper's Fig. 3) or restitution (drop-test e of the sweet spot)")
    p.add_argument("--heights", type=float, nargs="+", default=list(DEFAULT_HEIGHTS),
                   help="heights: release heights in m (default 1.5 2.0 2.5 3.0 3.5 4.0 4.5)")
    p.add_argument("--restitutions", type=float, nargs="+", default=list(DEFAULT_RESTITUTIONS),
                   help="restitution: sweet-spot restitutions (default 0.7 0.75 0.8 0.85 0.9 0.95)")
    p.add_argument("--release-height", type=float, default=None,
                   help="restitution: fixed release height in m (default: 3.5 for paper-sim, the height of the "
                        "recorded comparison; the preset's nominal release height otherwise, 1.75 for real and twin)")
    p.add_argument("--controllers", nargs="+", default=["policy", "mbpp"], choices=CONTROLLERS,
                   help="controllers to compare (default: policy mbpp)")
    add_policy_args(p, preset="paper-sim")
    p.add_argument("--episodes", type=int, default=100, help="episodes per cell (default 100)")
    p.add_argument("--seconds", type=float, default=60.0, help="episode length in s (default 60)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    add_device_arg(p)
    add_threads_arg(p)
    add_no_progress_arg(p)
    add_mbpp_args(p)
    p.add_argument("--out", type=path_arg, default=None,
                   help="output FOLDER for results.json, table.md and the PNG (default runs/compare_<what>)")
    return p


def run(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.devices import ENV_BYTES, check_memory, resolve_device
    from jugglerl.evaluation.compare import compare_sweep, restitution_release_height, sweep_table
    from jugglerl.evaluation.evaluate import evaluate
    from jugglerl.evaluation.feasibility import racket_speed_share, restitution_floor
    from jugglerl.viz.compare import plot_heights

    out = args.out or Path("runs") / f"compare_{args.what}"
    check_output_dir(out, "--out")
    check_count(args.episodes, "--episodes", 1, MAX_EPISODES)
    check_range(args.seconds, "--seconds", 0.0, MAX_SECONDS, low_open=True, unit="s")
    check_seed(args.seed)
    check_controller_args(args)
    check_checkpoint(args.checkpoint)
    for e in args.restitutions:
        check_range(e, "--restitutions", 0.0, 1.0)
    check_threads(args.threads)
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    check_memory(args.episodes, ENV_BYTES, device, "--episodes")
    for value in [*(args.heights if args.what == "heights" else []), args.release_height]:
        task = make_task(args.preset, args.params, release_height=value)  # every release height, up front
        check_target_apex(args.mbpp_target_apex, task)

    options = controller_options(args)

    def make(name: str, task, n: int):
        return make_controller(name, task, n, device, options)

    show = progress_enabled(args)

    def evaluate_fn(ctrl, task, **kw):
        return evaluate(ctrl, task, device=device, progress=show, **kw)

    def say(msg: str) -> None:
        if show:
            print(msg, file=sys.stderr, flush=True)

    if args.what == "heights":
        cmp = compare_sweep(make, args.controllers, lambda h: make_task(args.preset, args.params, release_height=h),
                            args.heights, args.episodes, args.seconds, args.seed, evaluate_fn, progress=say,
                            variable="release_height")
        png_name = "heights.png"
    else:
        if args.release_height is None:
            args.release_height = restitution_release_height(args.preset)
        task = make_task(args.preset, args.params, release_height=args.release_height)  # validates both up front

        def task_for(e: float):
            return make_task(args.preset, args.params, release_height=args.release_height, restitution=e)

        cmp = compare_sweep(make, args.controllers, task_for,
                            args.restitutions, args.episodes, args.seconds, args.seed, evaluate_fn, progress=say,
                            variable="restitution", fixed={"release_height": args.release_height})
        cmp.limits = {"restitution_floor": restitution_floor(task).e_min,
                      "racket_speed_share": [racket_speed_share(task, e) for e in args.restitutions]}
        png_name = "restitution.png"
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(cmp.to_dict(), indent=2) + "\n")
    table = sweep_table(cmp)
    (out / "table.md").write_text(table)
    png = plot_heights(cmp, out / png_name)
    print(table)
    print(f"wrote {out / 'results.json'}, {out / 'table.md'}, {png}")
    return 0
