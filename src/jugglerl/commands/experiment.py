"""``jugglerl experiment NAME``: the paper's real-world experiments in the lockstep twin."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jugglerl.commands.options import (
    MAX_SECONDS,
    add_failsafe_args,
    add_json_arg,
    add_no_progress_arg,
    check_checkpoint,
    check_count,
    check_output_dir,
    check_output_file,
    check_range,
    check_seed,
    check_text,
    failsafe_config,
    json_safe,
    path_arg,
    progress_enabled,
    write_json,
)

EXPERIMENT_NAMES = ("real-world", "baseline", "light-ball", "lcp", "behaviour")
"""= jugglerl.twin.experiments.EXPERIMENTS (not imported: that loads torch, and --help stays fast; a test
keeps the two equal)."""

MAX_TRIALS = 10_000
"""= jugglerl.twin.experiments.MAX_TRIALS, most trials per setting (checked before the twin loads; a test
keeps the two equal)."""


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from jugglerl.twin.config import TWIN_PRESETS
    p = sub.add_parser("experiment", help="the paper's real-world experiments in the sim-to-real twin",
                       description="Run NAME's settings in the lockstep twin (trials until failure through the "
                                   "deployment runtime, estimators and transport model); write NAME.json, NAME.md "
                                   "and plots to --out. See docs/twin.md.")
    p.add_argument("name", choices=EXPERIMENT_NAMES,
                   help="real-world (fixed 1.65 m / varying U[1.5, 1.95] m), baseline (MBPP), light-ball (5 g), "
                        "lcp (LCP vs baseline transport), behaviour (plots of the longest trial)")
    p.add_argument("--trials", type=int, default=10, help="trials per setting (default 10, as the paper)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0): same seed, same trials")
    p.add_argument("--checkpoint", "--policy", dest="policy", default="default",
                   help="'default' (the shipped policy), a policy.pt / model_*.pt (24-, 26- or 28-d observation: the "
                        "twin builds what the policy needs), or a policy.onnx (default: default)")
    p.add_argument("--twin", default="paper",
                   help=f"twin preset ({', '.join(sorted(TWIN_PRESETS))}) or a YAML twin config file (default paper)")
    p.add_argument("--cap", type=float, default=None,
                   help="trial cap in s of simulated flight (default: the twin config's, 600 s; the battery "
                        "ends trials at 360 s)")
    p.add_argument("--out", type=path_arg, default=None,
                   help="output FOLDER for NAME.json, NAME.md and the plots (default runs/experiments/NAME)")
    add_failsafe_args(p)
    add_json_arg(p, "the result (also written to --out)")
    add_no_progress_arg(p)
    return p


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import torch

    from jugglerl.twin.behaviour import behaviour_geometry, behaviour_summary
    from jugglerl.twin.config import load_twin
    from jugglerl.twin.experiments import ExperimentConfig, markdown, run_experiment
    from jugglerl.twin.plots import plot_behaviour, plot_trials

    out = args.out or Path("runs/experiments") / args.name
    check_output_dir(out, "--out")
    check_output_file(args.json, "--json", stdout_ok=True)
    check_count(args.trials, "--trials", 1, MAX_TRIALS)
    check_seed(args.seed)
    check_range(args.cap, "--cap", 0.0, MAX_SECONDS, low_open=True, unit="s")
    check_checkpoint(args.policy)
    check_text(args.twin, "--twin")
    torch.set_num_threads(1)
    twin = load_twin(args.twin)
    if args.cap is not None:
        twin = replace(twin, trial_cap_s=args.cap)
    twin = replace(twin, safety=failsafe_config(args, twin.safety))
    cfg = ExperimentConfig(trials=args.trials, seed=args.seed, policy=args.policy)
    out.mkdir(parents=True, exist_ok=True)

    def progress(setting: str, e: dict) -> None:
        if not progress_enabled(args):
            return
        if e["event"] == "trial_end":
            msg = (f"[{args.name}/{setting}] trial {e['trial'] + 1} ended: {e['hits']} hits ({e['end']} at "
                   f"{e['seconds']:.1f} s); {e['finished']}/{e['n']} done, hits so far {e['hits_so_far']}")
        else:
            msg = (f"[{args.name}/{setting}] t = {e['t']:.0f} s simulated, {e['finished']}/{e['n']} trials done, "
                   f"hits so far {e['hits_so_far']} ({e['wall_s']:.0f} s wall)")
        print(msg, file=sys.stderr, flush=True)

    print(f"experiment {args.name}: {args.trials} trials per setting, twin {twin.name}, seed {args.seed}, "
          f"trial limit {twin.trial_limit_s():g} s", file=sys.stderr, flush=True)
    result, trials = run_experiment(args.name, twin, cfg, progress)
    files = [plot_trials(result, out / f"{args.name}_trials.png")]
    if args.name == "behaviour":
        geometry = behaviour_geometry(twin)
        result["behaviour"], longest = behaviour_summary(trials["fixed"], geometry)
        files += plot_behaviour(longest, out, geometry.sweet_radius, geometry.outer_radius, geometry.apex_window)
    text = json.dumps(json_safe(result), indent=1, allow_nan=False)  # null for NaN, as --json
    (out / f"{args.name}.json").write_text(text + "\n")
    write_json(args.json, result)
    md = markdown(result)
    (out / f"{args.name}.md").write_text(md)
    print(md)
    print(f"wrote {out / (args.name + '.json')}, {out / (args.name + '.md')}, " + ", ".join(str(f) for f in files))
    return 0
