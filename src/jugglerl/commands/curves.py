"""``jugglerl curves``: plot learning curves (successful hits vs env-steps and vs minutes) of train runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from jugglerl.commands.options import check_output_file, path_arg
from jugglerl.viz.curves import COLUMNS


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("curves", help="plot learning curves of one or more training runs",
                       description="Read RUN_DIR/curve.csv of each run and plot successful hits per episode "
                                   "vs env-steps and vs minutes; one line per run, the mean in bold.")
    p.add_argument("runs", nargs="+", type=path_arg, metavar="RUN_DIR", help="run folders of `jugglerl train`")
    p.add_argument("--out", type=path_arg, default=Path("out/learning_curve.png"),
                   help="output PNG FILE (default out/learning_curve.png)")
    p.add_argument("--column", default=COLUMNS[0], choices=COLUMNS,
                   help="which curve.csv column to plot (default: smoothed_successful_hits)")
    p.add_argument("--title", default=None, help="figure title (default: none)")
    return p


def run(args: argparse.Namespace) -> int:
    from jugglerl.viz.curves import plot_curves

    check_output_file(args.out, "--out")
    out = plot_curves(args.runs, args.out, column=args.column, title=args.title)
    print(f"learning curve: {out}")
    return 0
