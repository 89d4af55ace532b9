"""``jugglerl experiment NAME``: the paper's real-world experiments in the lockstep twin; ``jugglerl
experiment stress``, the real-world protocol rerun while one twin effect moves along a range; and ``jugglerl
experiment ablations``, the paper's ablation table from the shipped sweep grid."""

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

STRESS = "stress"
"""The stress sweep's name among the experiment names (``jugglerl.twin.stress``)."""
STRESS_FLAGS = {"axes": "--axes", "points": "--points", "controllers": "--controllers", "envelope": "--envelope"}
"""dest -> flag of the options only ``experiment stress`` takes."""
MAX_ENVELOPE = 1000
"""Most envelope twins of one stress sweep."""

ABLATIONS = "ablations"
"""The ablation table's name among the experiment names (``jugglerl.sweep.ablations``)."""
ABLATION_FLAGS = {"workers": "--workers", "ray": "--ray", "results": "--results", "quick": "--quick",
                  "cached": "--cached"}
"""dest -> flag of the options only ``experiment ablations`` takes."""
NOT_FOR_ABLATIONS = {"trials": "--trials", "seed": "--seed", "cap": "--cap", **STRESS_FLAGS}
"""dest -> flag of the options ``experiment ablations`` refuses (the grid file sets its cells' settings)."""

MAX_TRIALS = 10_000
"""= jugglerl.twin.experiments.MAX_TRIALS, most trials per setting (checked before the twin loads; a test
keeps the two equal)."""


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from jugglerl.twin.config import TWIN_PRESETS
    p = sub.add_parser("experiment", help="the paper's real-world experiments in the sim-to-real twin",
                       description="Run NAME's settings in the lockstep twin (trials until failure through the "
                                   "deployment runtime, estimators and transport model); write NAME.json, NAME.md "
                                   "and plots to --out. See docs/twin.md.")
    p.add_argument("name", choices=(*EXPERIMENT_NAMES, STRESS, ABLATIONS),
                   help="real-world (fixed 1.65 m / varying U[1.5, 1.95] m), baseline (MBPP), light-ball (5 g), "
                        "lcp (LCP vs baseline transport), behaviour (plots of the longest trial), stress (real-world "
                        "rerun along one twin effect at a time, policy and MBPP; docs/twin.md, 'Stress sweep'), "
                        "ablations (the paper's ablation table: the shipped sweep grid trained, evaluated and "
                        "flown; docs/sweep.md, 'Ablations')")
    p.add_argument("--trials", type=int, default=None,
                   help="trials per setting (default 10, as the paper; stress: 3)")
    p.add_argument("--seed", type=int, default=None, help="seed (default 0; stress: 41): same seed, same trials")
    p.add_argument("--checkpoint", "--policy", dest="policy", default="default",
                   help="'default' (the shipped policy), a policy.pt / model_*.pt (24-, 26- or 28-d observation: the "
                        "twin builds what the policy needs), or a policy.onnx (default: default)")
    p.add_argument("--twin", default="paper",
                   help=f"twin preset ({', '.join(sorted(TWIN_PRESETS))}) or a YAML twin config file (default paper; "
                        "stress: the base twin every axis changes)")
    p.add_argument("--cap", type=float, default=None,
                   help="trial cap in s of simulated flight (default: the twin config's, 600 s; the battery "
                        "ends trials at 360 s; stress: 60 s)")
    p.add_argument("--out", type=path_arg, default=None,
                   help="output FOLDER for NAME.json, NAME.md and the plots (default runs/experiments/NAME; "
                        "stress: runs/stress, with the per-point cache in FOLDER/cache; ablations: runs/ablations, "
                        "--quick runs/ablations-quick, the sweep cache in FOLDER/cells and FOLDER/runs; with "
                        "--results: the results file's folder)")
    p.add_argument("--axes", default=None, metavar="A,B",
                   help="stress only: comma list of axes (default: all; docs/twin.md lists them)")
    p.add_argument("--points", action="append", default=None, metavar="AXIS=V1,V2",
                   help="stress only: the points of one axis, e.g. mocap_latency_ms=0,10 (repeatable; default: "
                        "each axis' own points)")
    p.add_argument("--controllers", default=None, metavar="policy,mbpp",
                   help="stress only: who flies, policy and/or mbpp (default: policy,mbpp)")
    p.add_argument("--envelope", type=int, default=None, metavar="K",
                   help="stress only: also K random twins with every effect inside the envelope at once (default 0)")
    p.add_argument("--workers", type=int, default=None,
                   help="ablations only: cells at once on this machine, 1 to 1024 (default: its CPUs // the grid's "
                        "cpus per cell)")
    p.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                   help="ablations only: run the cells as Ray tasks on a running cluster: 'auto' or its address, as "
                        "'jugglerl sweep --ray' (default: none, the local pool)")
    p.add_argument("--results", type=path_arg, default=None, metavar="FILE",
                   help="ablations only: render the table and figures from this ablations.json and run nothing "
                        "(default: none, run the grid)")
    p.add_argument("--quick", action="store_true",
                   help="ablations only: a tiny grid from the same file (the full recipe and one reward ablation, "
                        "1 seed, 3 iterations, a tiny evaluation and twin run): checks the pipeline in ~2 minutes")
    p.add_argument("--cached", action="store_true",
                   help="ablations only: run nothing, render the cells already finished in --out (the table so "
                        "far of a grid that takes days; default: run the unfinished cells)")
    add_failsafe_args(p)
    add_json_arg(p, "the result (also written to --out)")
    add_no_progress_arg(p)
    return p


def _given(value: object) -> bool:
    """An option was given: not its None / False default (0 is a given value)."""
    return value is not None and value is not False


def run(args: argparse.Namespace) -> int:
    for dest, flag in STRESS_FLAGS.items():
        if args.name not in (STRESS, ABLATIONS) and getattr(args, dest) is not None:
            raise ValueError(f"{flag} is only for 'jugglerl experiment stress'")
    for dest, flag in ABLATION_FLAGS.items():
        if args.name != ABLATIONS and _given(getattr(args, dest)):
            raise ValueError(f"{flag} is only for 'jugglerl experiment ablations'")
    if args.name == ABLATIONS:
        return run_ablations_command(args)
    if args.name == STRESS:
        return run_stress_command(args)
    from dataclasses import replace

    import torch

    from jugglerl.twin.behaviour import behaviour_geometry, behaviour_summary
    from jugglerl.twin.config import load_twin
    from jugglerl.twin.experiments import ExperimentConfig, markdown, run_experiment
    from jugglerl.twin.plots import plot_behaviour, plot_trials

    out = args.out or Path("runs/experiments") / args.name
    check_output_dir(out, "--out")
    check_output_file(args.json, "--json", stdout_ok=True)
    args.trials = 10 if args.trials is None else args.trials
    args.seed = 0 if args.seed is None else args.seed
    check_count(args.trials, "--trials", 1, MAX_TRIALS)
    check_seed(args.seed)
    check_range(args.cap, "--cap", 0.0, MAX_SECONDS, low_open=True, unit="s")
    check_checkpoint(args.policy)
    check_text(args.twin, "--twin")
    torch.set_num_threads(1)
    twin = load_twin(args.twin)
    if args.cap is not None:
        twin = replace(twin, trial_cap_s=args.cap)
    from jugglerl.task.config import TaskConfig

    twin = replace(twin, safety=failsafe_config(args, twin.safety, TaskConfig.preset(twin.task_preset)))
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


def parse_points(items: list[str] | None, valid: dict) -> dict[str, list[float]]:
    """``--points AXIS=V1,V2`` items -> {axis: [values]}; ValueError naming the flag for a bad item."""
    out: dict[str, list[float]] = {}
    for item in items or []:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not values.strip():
            raise ValueError(f"--points {item!r}: give AXIS=V1,V2 (e.g. mocap_latency_ms=0,10)")
        if name not in valid:
            raise ValueError(f"--points: unknown stress axis {name!r}; valid: {', '.join(valid)}")
        try:
            vals = [float(v) for v in values.split(",")]
        except ValueError:
            raise ValueError(f"--points {item!r}: the values must be numbers") from None
        for v in vals:
            check_range(v, f"--points {name}", -1e6, 1e6)
        out[name] = vals
    return out


def run_stress_command(args: argparse.Namespace) -> int:
    """``jugglerl experiment stress``: the checks, the sweep (``twin.stress.run_stress``) and its files."""
    from jugglerl.twin.config import load_twin
    from jugglerl.twin.stress import AXES, CONTROLLERS, check_axes, run_stress, write_outputs

    out = args.out or Path("runs/stress")
    check_output_dir(out, "--out")
    check_output_file(args.json, "--json", stdout_ok=True)
    trials = 3 if args.trials is None else args.trials
    seed = 41 if args.seed is None else args.seed
    check_count(trials, "--trials", 1, MAX_TRIALS)
    check_seed(seed)
    cap = 60.0 if args.cap is None else check_range(args.cap, "--cap", 0.0, MAX_SECONDS, low_open=True, unit="s")
    check_count(args.envelope, "--envelope", 0, MAX_ENVELOPE)
    check_checkpoint(args.policy)
    check_text(args.twin, "--twin")
    axes = None
    if args.axes is not None:
        names = [a.strip() for a in args.axes.split(",") if a.strip()]
        if not names:
            raise ValueError(f"--axes must name at least one axis; valid: {', '.join(AXES)}")
        try:
            axes = check_axes(names)
        except ValueError as exc:
            raise ValueError(f"--axes: {exc}") from None
    points = parse_points(args.points, AXES)
    controllers = tuple(c.strip() for c in (args.controllers or ",".join(CONTROLLERS)).split(",") if c.strip())
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise ValueError(f"--controllers: unknown {bad[0]!r}; valid: {', '.join(CONTROLLERS)}" if bad else
                         f"--controllers must name at least one of {', '.join(CONTROLLERS)}")
    base = load_twin(args.twin)
    from dataclasses import replace

    from jugglerl.task.config import TaskConfig

    base = replace(base, safety=failsafe_config(args, base.safety, TaskConfig.preset(base.task_preset)))
    for name, vals in points.items():
        if axes is not None and name not in axes:
            raise ValueError(f"--points {name}: not among --axes ({', '.join(axes)})")
        for v in vals:  # the twin's own checks, before any trial runs
            try:
                AXES[name].apply((base, None), v)
            except ValueError as exc:
                raise ValueError(f"--points {name}={v:g}: {exc}") from None
    import torch

    torch.set_num_threads(1)

    def progress(msg: str) -> None:
        if progress_enabled(args):
            print(msg, file=sys.stderr, flush=True)

    result = run_stress(args.policy, axes, controllers, trials, cap, seed, out, points, args.envelope or 0,
                        base, progress)
    files = write_outputs(result, out)
    write_json(args.json, result)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def run_ablations_command(args: argparse.Namespace) -> int:
    """``jugglerl experiment ablations``: the checks, the sweep of the shipped grid (or ``--results`` only),
    ablations.json, ablations.md and the figures."""
    from jugglerl.commands.options import FAILSAFE_FLAGS, RAY_ADDRESS, check_input_file

    for dest, flag in NOT_FOR_ABLATIONS.items():
        if getattr(args, dest) is not None:
            raise ValueError(f"{flag} is not for 'jugglerl experiment ablations' (the grid file "
                             "src/jugglerl/sweep/grids/ablations.yaml sets its cells' settings)")
    failsafe = [f for f in ("--no-failsafe", "--failsafe-box-z", *FAILSAFE_FLAGS)
                if _given(getattr(args, f[2:].replace("-", "_"), None))]
    given = [f for f, dest, default in (("--checkpoint", "policy", "default"), ("--twin", "twin", "paper"))
             if getattr(args, dest) != default] + failsafe
    if given:
        raise ValueError(f"{given[0]} is not for 'jugglerl experiment ablations' (each cell trains its own policy "
                         "and flies it in the grid's twin)")
    check_output_file(args.json, "--json", stdout_ok=True)
    if args.results is not None:
        if args.quick or args.cached or args.workers is not None or args.ray is not None:
            flag = ("--quick" if args.quick else "--cached" if args.cached else "--workers" if args.workers is not None
                    else "--ray")
            raise ValueError(f"--results renders a results file and runs nothing; leave out {flag}")
        check_input_file(args.results, "--results", "results file")
        out = args.out or args.results.parent
        check_output_dir(out, "--out")
        return _render_ablations(_read_results(args.results), out, args, source=args.results)
    out = args.out or Path("runs/ablations-quick" if args.quick else "runs/ablations")
    check_output_dir(out, "--out")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise ValueError(f"--workers must be 1 to 1024 cells at once (got {args.workers})")
    if args.ray is not None and args.ray != "auto" and not RAY_ADDRESS.fullmatch(args.ray):
        raise ValueError(f"--ray must be 'auto' or a cluster address HOST:PORT or ray://HOST:PORT (got {args.ray!r})")
    from jugglerl.sweep.ablations import ablation_results, quick_grid, shipped_grid_path
    from jugglerl.sweep.grid import load_grid
    from jugglerl.sweep.runners import SweepConfig, run_sweep

    path = shipped_grid_path()
    grid = load_grid(path)
    if args.quick:
        grid = quick_grid(grid)
    if args.cached and (args.workers is not None or args.ray is not None):
        raise ValueError(f"--cached runs nothing; leave out {'--workers' if args.workers is not None else '--ray'}")
    cfg = SweepConfig(grid=path, out=out, workers=args.workers, ray=args.ray, show_progress=progress_enabled(args),
                      cached_only=args.cached)
    outcome = run_sweep(cfg, grid)
    code = _render_ablations(ablation_results(outcome, quick=args.quick), out, args)
    for r in outcome.failed:
        print(f"failed: {r['row']}, seed {r['seed']}: {r['error']}", file=sys.stderr)
    n, ran = len(outcome.plans), len(outcome.results) - outcome.cached
    left = f", {outcome.not_run} not run (--cached)" if args.cached else ""
    print(f"{n} cell{'s' * (n != 1)}: {outcome.cached} cached, {ran} run, {len(outcome.failed)} failed{left}")
    return 1 if outcome.failed else code


def _read_results(path: Path) -> dict:
    from jugglerl.sweep.ablations import check_results

    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"--results {path}: not a JSON file ({type(exc).__name__})") from None
    return check_results(doc, f"--results {path}")


def _render_ablations(doc: dict, out: Path, args: argparse.Namespace, source: Path | None = None) -> int:
    from jugglerl.sweep.ablation_plots import write_figures
    from jugglerl.sweep.ablations import markdown, ordering

    doc = {**doc, "ordering": ordering(doc)}
    out.mkdir(parents=True, exist_ok=True)
    js = out / "ablations.json"
    files = []
    if source is None or js.resolve() != source.resolve():
        write_json(js, doc)
        files.append(js)
    md = markdown(doc)
    (out / "ablations.md").write_text(md)
    files += [out / "ablations.md", *write_figures(doc, out)]
    write_json(args.json, doc)
    print(md)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
