"""``jugglerl sweep GRID.yaml``: train, evaluate and fly every cell of a grid; a results table per row."""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
from pathlib import Path

from jugglerl.commands.options import (
    RAY_ADDRESS,
    add_json_arg,
    add_no_progress_arg,
    check_output_dir,
    check_output_file,
    path_arg,
    progress_enabled,
    write_json,
)


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("sweep", help="a grid of training runs (ablations, seeds), each evaluated and flown in the twin",
                       description="Expand GRID.yaml into cells (rows x seeds); run each cell's 'jugglerl train', "
                                   "'jugglerl eval' and 'jugglerl experiment' as subprocesses, here or on a Ray "
                                   "cluster; reuse finished cells from the cache in --out; print and write the "
                                   "results table (mean ± std over seeds per row). See docs/sweep.md.")
    p.add_argument("grid", type=path_arg, help="grid file (YAML: base, eval, experiment, seeds, axes; docs/sweep.md)")
    p.add_argument("--out", type=path_arg, default=Path("runs/sweep"),
                   help="cache FOLDER (cells/, runs/) and where NAME.json / NAME.md are written; share it between "
                        "grids and machines to share finished cells (default runs/sweep)")
    p.add_argument("--workers", type=int, default=None,
                   help="cells at once on this machine, 1 to 1024 (default: its CPUs // the grid's cpus per cell)")
    p.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                   help="run the cells as Ray tasks on a running cluster: 'auto' (the one 'ray start' runs here) "
                        "or its address (pip install 'jugglerl[ray]'; default: none, the local pool)")
    p.add_argument("--launcher", default=None, metavar="CMD",
                   help="command that runs the jugglerl CLI in a cell, e.g. 'apptainer exec img.sif jugglerl' "
                        "(default: this Python's -m jugglerl.cli)")
    p.add_argument("--cached", action="store_true",
                   help="run nothing: write the table of the cells already finished in --out (a long grid's "
                        "results so far; default: run the unfinished cells)")
    p.add_argument("--dry-run", action="store_true",
                   help="check the grid and print every cell's commands and whether it is cached; run nothing")
    add_json_arg(p, "the results table")
    add_no_progress_arg(p)
    return p


def run(args: argparse.Namespace) -> int:
    from jugglerl.sweep.cells import cached_result
    from jugglerl.sweep.runners import SweepConfig, prepare, run_sweep
    from jugglerl.sweep.table import markdown

    if not args.grid.is_file():
        raise FileNotFoundError(f"grid file not found: {args.grid}" if not args.grid.exists()
                                else f"grid {args.grid} is not a file; give a GRID.yaml")
    check_output_dir(args.out, "--out")
    check_output_file(args.json, "--json", stdout_ok=True)
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise ValueError(f"--workers must be 1 to 1024 cells at once (got {args.workers})")
    if args.ray is not None and args.ray != "auto" and not RAY_ADDRESS.fullmatch(args.ray):
        raise ValueError(f"--ray must be 'auto' or a cluster address HOST:PORT or ray://HOST:PORT (got {args.ray!r})")
    if args.launcher is not None:
        words = shlex.split(args.launcher)
        if not words or shutil.which(words[0]) is None:
            raise ValueError(f"--launcher must be a command whose program is on PATH (got {args.launcher!r})")
    cfg = SweepConfig(grid=args.grid, out=args.out, workers=args.workers, ray=args.ray,
                      launcher=tuple(shlex.split(args.launcher)) if args.launcher else (),
                      show_progress=progress_enabled(args), cached_only=args.cached)
    if args.dry_run:
        grid, plans = prepare(cfg)
        for plan in plans:
            state = "cached" if cached_result(plan) is not None else "to run"
            print(f"[{plan.key}] {plan.row}, seed {plan.seed}: {state}")
            for cmd in plan.commands():
                print(f"    {cmd}")
        print(f"{len(plans)} cells of grid {grid.name}")
        return 0
    outcome = run_sweep(cfg)
    table = outcome.table
    md = markdown(table)
    name = outcome.grid.name
    cfg.out.mkdir(parents=True, exist_ok=True)
    write_json(cfg.out / f"{name}.json", table)
    (cfg.out / f"{name}.md").write_text(md)
    print(md)
    ran = len(outcome.results) - outcome.cached
    n = len(outcome.plans)
    left = f", {outcome.not_run} not run (--cached)" if args.cached else ""
    print(f"{n} cell{'s' * (n != 1)}: {outcome.cached} cached, {ran} run, {len(outcome.failed)} failed{left}; "
          f"wrote {cfg.out / (name + '.md')}")
    for r in outcome.failed:
        print(f"failed: {r['row']}, seed {r['seed']}: {r['error']}", file=sys.stderr)
    write_json(args.json, table)
    return 1 if outcome.failed else 0
