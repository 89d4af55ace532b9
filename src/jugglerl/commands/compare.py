"""``jugglerl compare heights``: RL policy vs MBPP across ball release heights (the paper's Fig. 3)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jugglerl.commands import add_policy_args
from jugglerl.registry import CONTROLLERS, make_controller, make_task


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from jugglerl.evaluation.compare import DEFAULT_HEIGHTS

    p = sub.add_parser("compare", help="compare controllers (RL policy vs MBPP) across release heights",
                       description="Evaluate each controller at each fixed release height with the paper's metric "
                                   "and write results.json, table.md and heights.png to --out.")
    p.add_argument("what", choices=("heights",), help="the comparison to run (heights: the paper's Fig. 3)")
    p.add_argument("--heights", type=float, nargs="+", default=list(DEFAULT_HEIGHTS),
                   help="release heights in m (default 1.5 2.0 2.5 3.0 3.5 4.0 4.5)")
    p.add_argument("--controllers", nargs="+", default=["policy", "mbpp"], choices=CONTROLLERS,
                   help="controllers to compare (default: policy mbpp)")
    add_policy_args(p)
    p.set_defaults(preset="paper-sim")
    for action in p._actions:
        if action.dest == "preset":
            action.help = "task preset (default paper-sim)"
    p.add_argument("--episodes", type=int, default=100, help="episodes per cell (default 100)")
    p.add_argument("--seconds", type=float, default=60.0, help="episode length in s (default 60)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--mbpp-open-loop", action="store_true",
                   help="MBPP: plan each hit once and follow it (no replanning; the paper's variant)")
    p.add_argument("--mocap-sigma", type=float, default=1e-3,
                   help="MBPP: std of the simulated mocap noise on the ball position, m (default 0.001)")
    p.add_argument("--out", type=Path, default=Path("runs/compare_heights"),
                   help="output folder for results.json, table.md, heights.png (default runs/compare_heights)")
    return p


def run(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.commands.eval import controller_options
    from jugglerl.devices import resolve_device
    from jugglerl.evaluation.compare import compare_heights, heights_table
    from jugglerl.evaluation.evaluate import evaluate
    from jugglerl.viz.compare import plot_heights

    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1 (got {args.episodes})")
    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1 (got {args.threads})")
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)

    options = controller_options(args)

    def make(name: str, task, n: int):
        return make_controller(name, task, n, device, options)

    def evaluate_fn(ctrl, task, **kw):
        return evaluate(ctrl, task, device=device, **kw)

    cmp = compare_heights(make, args.controllers, lambda h: make_task(args.preset, release_height=h), args.heights,
                          args.episodes, args.seconds, args.seed, evaluate_fn,
                          progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(cmp.to_dict(), indent=2) + "\n")
    table = heights_table(cmp)
    (args.out / "table.md").write_text(table)
    png = plot_heights(cmp, args.out / "heights.png")
    print(table)
    print(f"wrote {args.out / 'results.json'}, {args.out / 'table.md'}, {png}")
    return 0
