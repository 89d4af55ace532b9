"""``jugglerl report``: run (or reuse cached results of) every experiment and write one HTML page and
a Markdown twin, every table beside the paper's numbers (see docs/report.md)."""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

from jugglerl.commands.options import (
    add_device_arg,
    add_no_progress_arg,
    add_threads_arg,
    check_output_dir,
    check_threads,
    path_arg,
    progress_enabled,
)


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("report", help="run every experiment (cached) and write report.html + report.md",
                       description="Run or reuse (cache keyed by a hash of each experiment's config) every experiment "
                                   "of the project: the paper's metric, 3-D replays, release heights, restitution, "
                                   "learning curves, simulator/deployment benchmarks, SysID accuracy, and plug-ins "
                                   "(docs/report.md). Writes OUT/report.html (self-contained) and OUT/report.md.")
    p.add_argument("--out", type=path_arg, default=Path("report"), help="output FOLDER (default report/)")
    p.add_argument("--quick", action="store_true",
                   help="tiny budgets (seconds per experiment): checks the pipeline, numbers are not results")
    p.add_argument("--only", nargs="+", default=None, metavar="NAME",
                   help="run only these experiments (default: all; see --list)")
    p.add_argument("--recompute", nargs="+", default=[], metavar="NAME",
                   help="recompute these experiments even if cached, 'all' for every one (default: none)")
    p.add_argument("--list", action="store_true", help="list the experiments and exit")
    add_device_arg(p)
    add_threads_arg(p)
    add_no_progress_arg(p)
    return p


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run(args: argparse.Namespace) -> int:
    from jugglerl import __version__
    from jugglerl.devices import resolve_device
    from jugglerl.report.builtin import machine
    from jugglerl.report.registry import experiments
    from jugglerl.report.render import write_report
    from jugglerl.report.runner import run_experiments

    exps = experiments()
    if args.list:
        for e in exps.values():
            reason = e.available()
            print(f"{e.name:16s} {e.title}" + (f"  [not available: {reason}]" if reason else ""))
        return 0
    for name in [*(args.only or []), *[n for n in args.recompute if n != "all"]]:
        if name not in exps:
            raise ValueError(f"unknown experiment {name!r}; choose from {', '.join(exps)}")
    check_threads(args.threads)
    check_output_dir(args.out, "--out")
    resolve_device(args.device)  # an unknown device fails here, not in the first experiment
    chosen = [e for n, e in exps.items() if args.only is None or n in args.only]
    outcomes = run_experiments(chosen, args.out, quick=args.quick, rerun=args.recompute, device=args.device,
                               threads=args.threads, show_progress=progress_enabled(args))
    header = {"jugglerl": __version__, "commit": _git_commit(), "machine": machine(), "device": args.device}
    html_path, md_path = write_report(outcomes, args.out, args.quick, header)
    for o in outcomes:
        state = ("not available" if "missing" in o.result else "FAILED" if "error" in o.result
                 else "cached" if o.cached else f"{o.seconds:.0f} s")
        print(f"{o.experiment.name:16s} {state}" + (f": {o.result['error']}" if "error" in o.result else ""))
    print(f"wrote {html_path} and {md_path}")
    return 1 if any("error" in o.result for o in outcomes) else 0
