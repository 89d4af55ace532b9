"""The project's experiments in the report. Each runs the project's own CLI command in-process (so
the report's numbers are exactly what a user gets from the ``command`` printed beside them) and
reads the command's JSON; full configs are the ones behind BENCHMARKS.md's figures, quick configs take
seconds (``jugglerl report --quick``, run in CI). :data:`EXPERIMENTS` lists them in report order
(``jugglerl.report.registry`` adds the plug-ins')."""

from __future__ import annotations

import glob
import json
import math
import os
import platform
from collections.abc import Callable
from pathlib import Path

from jugglerl.report import paper
from jugglerl.report.experiment import Experiment, RunContext
from jugglerl.report.runner import run_cli


def _cmd(argv: list[str]) -> str:
    return "jugglerl " + " ".join(argv)


def _f(x: float | None, fmt: str = ".1f") -> str:
    """``x`` formatted, 'n/a' for None (``null`` in a command's --json: no value) and NaN."""
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _times(x: float | None, k: float) -> float | None:
    """``x * k``; None (``null`` in a command's --json) stays None."""
    return None if x is None else x * k


def machine() -> str:
    """'4 CPUs, torch 2.13.0, Linux x86_64' (where a timing was measured)."""
    import torch

    return f"{os.cpu_count()} CPUs, torch {torch.__version__}, {platform.system()} {platform.machine()}"


def _policies(presets: list[str]) -> dict[str, str]:
    """SHA-256 (16 hex) of the shipped policy file of each preset: results that used a policy are
    recomputed when the package ships a new one."""
    import hashlib

    from jugglerl.training.checkpoints import shipped_policy_path

    out = {}
    for p in presets:
        path = shipped_policy_path(p)
        out[p] = hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.is_file() else "missing"
    return out


# --- the paper's metric on the shipped policies --------------------------------------------------
def run_eval(cfg: dict, ctx: RunContext) -> dict:
    rows, cmds = [], []
    for preset in cfg["presets"]:
        js = ctx.folder / f"eval-{preset}.json"
        argv = ["eval", "--preset", preset, "--episodes", str(cfg["episodes"]), "--seconds", str(cfg["seconds"]),
                "--seed", str(cfg["seed"]), "--threads", str(ctx.threads), "--device", ctx.device]
        run_cli([*argv, "--json", str(js)])
        cmds.append(_cmd(argv))
        r = json.loads(js.read_text())
        rows.append([preset, f"{r['mean_successful_hits']:.1f} ± {r['std_successful_hits']:.1f}",
                     f"{r['min_successful_hits']:.0f}-{r['max_successful_hits']:.0f}",
                     f"{100 * r['survival_rate']:.0f}%",
                     f"{r['cycle_limited_max_hits']:.1f}", _f(_times(r["mean_apex_error_m"], 100)),
                     paper.SIM_RL_HITS if preset == "paper-sim" else paper.REAL_RL_HITS if preset == "real" else "—"])
        ctx.tick(preset)
    return {
        "command": " ; ".join(cmds), "seed": cfg["seed"],
        "summary": f"Shipped policies, deterministic, {cfg['episodes']} episodes x {cfg['seconds']} s per preset. "
                   "The cycle limit is the most successful hits the windows allow in that time.",
        "tables": [{"title": "Successful hits per episode", "columns": [
            "preset", "successful hits (mean ± std)", "min-max", "survival", "cycle-limited max", "apex error (cm)",
            "paper"], "rows": rows}],
    }


EVAL = Experiment(
    name="eval", title="The paper's metric on the shipped policies", run=run_eval,
    full={"presets": ["real", "paper-sim", "twin"], "episodes": 100, "seconds": 60.0, "seed": 0},
    quick={"presets": ["real"], "episodes": 4, "seconds": 4.0, "seed": 0},
    description="`jugglerl eval` per preset: successful hits in 60 s episodes, averaged over 100 (paper Sec. V-A).",
    units=lambda c: len(c["presets"]), fingerprint=lambda c: _policies(c["presets"]))


# --- 3-D replays of the best and a failed episode ------------------------------------------------
def run_replays(cfg: dict, ctx: RunContext) -> dict:
    argv = ["eval", "--preset", cfg["preset"], "--episodes", str(cfg["episodes"]), "--seconds", str(cfg["seconds"]),
            "--seed", str(cfg["seed"]), "--threads", str(ctx.threads), "--device", ctx.device,
            "--html", str(ctx.folder / "viewer.html"), "--pick", *cfg["pick"]]
    run_cli(argv)
    ctx.tick("recorded")
    return {"command": _cmd(argv), "seed": cfg["seed"],
            "summary": f"Picked from {cfg['episodes']} episodes of {cfg['seconds']:g} s: {', '.join(cfg['pick'])} "
                       "('failed' = the worst episode that ended early; left out if none did).",
            "viewer": {"title": f"Best and failed episode of {cfg['episodes']} ({cfg['preset']} preset)",
                       "file": "viewer.html"}}


REPLAYS = Experiment(
    name="replays", title="3-D replays: the best and a failed episode", run=run_replays,
    full={"preset": "real", "episodes": 20, "seconds": 60.0, "seed": 0, "pick": ["best", "failed", "worst"]},
    quick={"preset": "real", "episodes": 3, "seconds": 3.0, "seed": 0, "pick": ["best", "failed", "worst"]},
    description="`jugglerl eval --html`: the episodes are recorded in the same loop as the metric and replayed "
                "with three.js (drag to orbit, scrub the timeline).",
    fingerprint=lambda c: _policies([c["preset"]]))


# --- sweeps: release heights (paper Fig. 3) and sweet-spot restitution ---------------------------
def _sweep_result(ctx: RunContext, argv: list[str], cfg: dict, label: str, paper_cols: dict, png: str) -> dict:
    """Run ``jugglerl compare ...`` into ctx.folder and tabulate its results.json; paper_cols maps a
    column name to value -> the paper's statement."""
    from jugglerl.evaluation.compare import load_comparison

    def cell_done(line: str) -> None:  # compare prints "policy @ 2 m: 41.0 +- ..." per finished cell
        if " @ " in line:
            ctx.tick(line.split(":")[0])

    run_cli([*argv, "--out", str(ctx.folder)], on_stderr_line=cell_done)
    cmp = load_comparison(json.loads((ctx.folder / "results.json").read_text()))
    names = list(cmp.cells)
    share = cmp.speed_shares  # restitution sweeps (evaluation/feasibility.py)
    rows = []
    for i, v in enumerate(cmp.values):
        row: list = [f"{v:g}"] + ([f"{100 * share[i]:.0f}%"] if share else [])
        for n in names:
            r = cmp.cells[n][i]
            row += [f"{r.mean_successful_hits:.1f} ± {r.std_successful_hits:.1f}", f"{100 * r.survival_rate:.0f}%"]
        rows.append(row + [fn(v) for fn in paper_cols.values()])
    cols = ([label] + (["racket speed needed (share of the thrust cap's)"] if share else [])
            + [f"{n}: {k}" for n in names for k in ("hits", "survival")] + list(paper_cols))
    limit = next(iter(cmp.cells.values()))[0].cycle_limited_max_hits
    fixed = "".join(f", {k.replace('_', ' ')} {v:g}" for k, v in cmp.fixed.items())
    floor = cmp.limits.get("restitution_floor")
    floor_note = (f" No controller can juggle steadily below restitution {floor:.3f}: the racket would have to move up "
                  "faster than the thrust cap allows (docs/baseline.md)." if isinstance(floor, float) else "")
    return {"command": _cmd(argv), "seed": cfg["seed"],
            "summary": f"{cmp.episodes} episodes x {cmp.seconds:g} s per cell, preset {cmp.preset}{fixed}; the "
                       f"windows allow at most {limit:.1f} successful hits per episode.{floor_note}",
            "tables": [{"title": f"Successful hits by {label}", "columns": cols, "rows": rows}],
            "figures": [{"title": f"Successful hits vs {label}", "file": png}]}


def run_heights(cfg: dict, ctx: RunContext) -> dict:
    argv = ["compare", "heights", "--heights", *[str(h) for h in cfg["heights"]], "--episodes", str(cfg["episodes"]),
            "--seconds", str(cfg["seconds"]), "--seed", str(cfg["seed"]), "--threads", str(ctx.threads),
            "--device", ctx.device]
    return _sweep_result(ctx, argv, cfg, "release height (m)", {
        "paper: RL": lambda h: paper.SIM_RL_HITS,
        "paper: MBPP": lambda h: paper.SIM_MBPP_4_TO_4_5M if h >= 4.0 else paper.SIM_MBPP_BELOW_4M}, "heights.png")


HEIGHTS = Experiment(
    name="heights", title="RL vs MBPP across release heights (paper Fig. 3)", run=run_heights,
    full={"heights": [1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5], "episodes": 100, "seconds": 60.0, "seed": 0},
    quick={"heights": [2.0, 4.0], "episodes": 2, "seconds": 3.0, "seed": 0},
    description="`jugglerl compare heights`: the trained policy and the MBPP baseline, release height fixed per cell.",
    units=lambda c: 2 * len(c["heights"]), fingerprint=lambda c: _policies(["paper-sim"]))


def _compare_choices() -> tuple[str, ...]:
    import argparse

    from jugglerl.cli import build_parser

    for action in build_parser()._actions:
        if isinstance(action, argparse._SubParsersAction) and "compare" in action.choices:
            for a in action.choices["compare"]._actions:
                if a.dest == "what":
                    return tuple(a.choices or ())
    return ()


def run_restitution(cfg: dict, ctx: RunContext) -> dict:
    argv = ["compare", "restitution", "--restitutions", *[str(e) for e in cfg["restitutions"]],
            "--release-height", str(cfg["release_height"]), "--episodes", str(cfg["episodes"]),
            "--seconds", str(cfg["seconds"]), "--seed", str(cfg["seed"]), "--threads", str(ctx.threads),
            "--device", ctx.device]
    lo, hi = paper.RESTITUTION_DR
    return _sweep_result(ctx, argv, cfg, "sweet-spot restitution", {
        "paper": lambda e: paper.RESTITUTION_INSIDE if lo - 1e-9 <= e <= hi + 1e-9 else paper.RESTITUTION_OUTSIDE},
        "restitution.png")


RESTITUTION = Experiment(
    name="restitution", title="RL vs MBPP across sweet-spot restitution", run=run_restitution,
    full={"restitutions": [0.7, 0.75, 0.8, 0.85, 0.9, 0.95], "release_height": 3.5, "episodes": 100,
          "seconds": 60.0, "seed": 0},
    quick={"restitutions": [0.75, 0.9], "release_height": 3.5, "episodes": 2, "seconds": 3.0, "seed": 0},
    description="`jugglerl compare restitution`: the policy and MBPP at fixed sweet-spot restitution (drop-test "
                "meaning, as the paper measured it), release height fixed.",
    units=lambda c: 2 * len(c["restitutions"]), fingerprint=lambda c: _policies(["paper-sim"]),
    available=lambda: None if "restitution" in _compare_choices() else
    "`jugglerl compare restitution` is not in this version")


# --- learning curves -----------------------------------------------------------------------------
def _run_dirs(cfg: dict) -> list[Path]:
    return sorted({Path(p).parent for pat in cfg.get("runs", []) for p in glob.glob(str(Path(pat) / "curve.csv"))})


def run_curves(cfg: dict, ctx: RunContext) -> dict:
    cmds, dirs = [], _run_dirs(cfg)
    if cfg.get("train"):
        t = cfg["train"]
        run_dir = ctx.folder / "run-quick"
        argv = ["train", "--iterations", str(t["iterations"]), "--envs", str(t["envs"]), "--seed", str(t["seed"]),
                "--threads", str(ctx.threads), "--device", ctx.device, "--no-progress"]
        run_cli([*argv, "--out", str(run_dir)])
        cmds.append(_cmd(argv))
        dirs.append(run_dir)
    ctx.tick("runs read")
    if not dirs:
        return {"missing": f"no run folders with a curve.csv under {', '.join(cfg.get('runs', []))} "
                           "(make one with: jugglerl train --out runs/NAME)"}
    from jugglerl.viz.curves import plot_curves, read_curve

    plot_curves(dirs, ctx.folder / "curves.png")
    cmds.append("jugglerl curves " + " ".join(str(d) for d in dirs))
    rows = []
    for d in dirs:
        c = read_curve(d)
        rate = c.env_steps[-1] / max(c.minutes[-1] * 60.0, 1e-9)
        rows.append([c.name, f"{c.env_steps[-1] / 1e6:.1f} M", f"{c.minutes[-1]:.1f}", f"{rate / 1e3:.0f}k",
                     _f(float(c.hits[-1])), paper.TRAINING])
    return {"command": " ; ".join(cmds), "seed": None,
            "summary": "Successful hits per training episode (10 s, stochastic policy) as logged by jugglerl train.",
            "tables": [{"title": "Training runs", "columns": ["run", "env steps", "minutes", "env-steps/s",
                                                              "final smoothed hits", "paper"], "rows": rows}],
            "figures": [{"title": "Learning curves", "file": "curves.png"}]}


def _curve_fingerprint(cfg: dict) -> list:
    return [(str(d), (d / "curve.csv").stat().st_size, int((d / "curve.csv").stat().st_mtime)) for d in _run_dirs(cfg)]


CURVES = Experiment(
    name="curves", title="Learning curves", run=run_curves, fingerprint=_curve_fingerprint,
    full={"runs": ["runs/*"], "train": None},
    quick={"runs": [], "train": {"iterations": 2, "envs": 64, "seed": 0}},
    description="Every run folder's curve.csv (full report: runs/*/; --quick trains a 2-iteration run to show the "
                "pipeline, not a result).")


# --- simulator throughput ------------------------------------------------------------------------
def run_bench(cfg: dict, ctx: RunContext) -> dict:
    js = ctx.folder / "bench.json"
    argv = ["bench", "--envs", *[str(n) for n in cfg["envs"]], "--mode", *cfg["mode"], "--repeats",
            str(cfg["repeats"]), "--threads", str(cfg["threads"]), "--device", ctx.device]
    if cfg.get("steps"):
        argv += ["--steps", str(cfg["steps"])]
    run_cli([*argv, "--json", str(js)])
    ctx.tick("done")
    rows = [[str(r["envs"]), r["mode"], f"{r['env_steps_per_s'] / 1e3:.0f}k", _f(r.get("peak_mem_mb"), ".0f"),
             paper.TRAINING] for r in json.loads(js.read_text())]
    return {"command": _cmd(argv), "seed": 0,
            "summary": f"One env-step = one 50 Hz control step with its physics sub-steps; median of repeats. "
                       f"Measured on {machine()} (shared: idle-machine numbers in BENCHMARKS.md, 'Simulator').",
            "tables": [{"title": "Simulator throughput", "columns": ["envs", "mode", "env-steps/s", "peak MB", "paper"],
                        "rows": rows}]}


BENCH = Experiment(
    name="bench", title="Simulator throughput", run=run_bench,
    full={"envs": [1024, 4096, 16384], "mode": ["eager", "compiled"], "repeats": 5, "threads": 1},
    quick={"envs": [256], "mode": ["eager"], "repeats": 1, "threads": 1, "steps": 20},
    description="`jugglerl bench`: env-steps/s of the batched simulator (no policy, no PPO).")


# --- deployment timings --------------------------------------------------------------------------
def run_deploy(cfg: dict, ctx: RunContext) -> dict:
    cmds, rows = [], []
    on = ["deploy", "bench", "onnx", "--iters", str(cfg["iters"])]
    run_cli([*on, "--json", str(ctx.folder / "onnx.json")])
    cmds.append(_cmd(on))
    ctx.tick("onnx")
    o = json.loads((ctx.folder / "onnx.json").read_text())
    for k in ("inference_us", "cycle_compute_us"):
        rows.append([f"{k.removesuffix('_us').replace('_', ' ')} (us)", f"p50 {_f(o[k]['p50'])}, p99 {_f(o[k]['p99'])}",
                     paper.DEPLOY_RATE])
    es = ["deploy", "bench", "estimation", "--seconds", str(cfg["seconds"])]
    run_cli([*es, "--json", str(ctx.folder / "estimation.json")])
    cmds.append(_cmd(es))
    ctx.tick("estimation")
    e = json.loads((ctx.folder / "estimation.json").read_text())
    rows.append(["drone velocity RMSE, filter (m/s)", _f(e['drone']['filter']['rmse'], ".3f"), paper.ESTIMATION])
    rows.append(["drone velocity RMSE, mocap finite difference (m/s)",
                 _f(e['drone']['mocap_finite_difference']['rmse'], ".3f"), "—"])
    rows.append(["ball velocity RMSE away from hits (m/s)", _f(e['ball']['away_from_hits']['rmse'], ".3f"), "—"])
    return {"command": " ; ".join(cmds), "seed": None,
            "summary": f"ONNX policy latency at batch 1 and the state estimators on simulated sensor streams; "
                       f"measured on {machine()}.",
            "tables": [{"title": "Deployment", "columns": ["quantity", "ours", "paper"], "rows": rows}]}


DEPLOY = Experiment(
    name="deploy", title="Deployment stack timings and estimation", run=run_deploy,
    full={"iters": 20000, "seconds": 60.0}, quick={"iters": 200, "seconds": 2.0},
    description="`jugglerl deploy bench onnx|estimation` (docs/deploy.md).", units=lambda c: 2,
    fingerprint=lambda c: _policies(["real"]))


# --- SysID recovery accuracy ---------------------------------------------------------------------
def run_sysid(cfg: dict, ctx: RunContext) -> dict:
    js = ctx.folder / "sysid.json"
    argv = ["sysid", "accuracy", "--seeds", str(cfg["seeds"])]
    run_cli([*argv, "--json", str(js)])
    ctx.tick("done")
    r = json.loads(js.read_text())
    rows = [[k, _f(r["worst"][k], ".4f"), _f(r["targets"][k], ".4f"),
             "yes" if r["worst"][k] is not None and r["worst"][k] <= r["targets"][k] else "NO",
             paper.SYSID_VALUES.get(k, "—")] for k in r["targets"]]
    return {"command": _cmd(argv), "seed": None,
            "summary": f"Logs simulated with known parameters (twin preset), seeds 0..{cfg['seeds'] - 1}, fitted back.",
            "tables": [{"title": "SysID recovery (worst |error| over seeds)",
                        "columns": ["parameter error", "worst", "target", "met", "paper's measured value"],
                        "rows": rows}]}


SYSID = Experiment(
    name="sysid", title="SysID recovery accuracy", run=run_sysid,
    full={"seeds": 10}, quick={"seeds": 1},
    description="`jugglerl sysid accuracy`: how well the fitting tools recover k_f, T_m, restitution zones and C_d.")


# --- the twin's real-world experiments (`jugglerl experiment NAME`) -------------------------------
TWIN_EXPERIMENTS = ("real-world", "baseline", "light-ball", "lcp", "behaviour")
"""``jugglerl experiment`` names, one ``twin-NAME`` entry each (= ``jugglerl.twin.experiments.EXPERIMENTS``,
not imported: the report sits below the twin; a test keeps the two equal)."""


def _make_twin_run(name: str) -> Callable[[dict, RunContext], dict]:
    def run(cfg: dict, ctx: RunContext) -> dict:
        if cfg.get("skip"):
            return {"missing": f"left out of --quick (run `jugglerl report --only twin-{name}` for it)"}
        argv = ["experiment", name, "--trials", str(cfg["trials"]), "--seed", str(cfg["seed"])]
        if cfg.get("cap") is not None:
            argv += ["--cap", str(cfg["cap"])]
        run_cli([*argv, "--out", str(ctx.folder), "--no-progress"])
        ctx.tick("done")
        md = ctx.folder / f"{name}.md"
        return {"command": _cmd(argv), "seed": cfg["seed"],
                "summary": "Trials until failure in the lockstep sim-to-real twin, through the deployment runtime "
                           "(docs/twin.md); the table puts the paper's real-world trials beside ours.",
                "markdown": md.read_text() if md.is_file() else "",
                "figures": [{"title": p.stem.replace("_", " "), "file": p.name}
                            for p in sorted(ctx.folder.glob("*.png"))]}

    return run


def twin_experiment(name: str) -> Experiment:
    """The report entry ``twin-NAME``: ``jugglerl experiment NAME`` (only real-world in --quick)."""
    return Experiment(
        name=f"twin-{name}", title=f"Twin experiment: {name} (the paper's real-world trials)",
        run=_make_twin_run(name),
        full={"trials": 10, "seed": 0, "cap": None},
        quick={"trials": 1, "seed": 0, "cap": 3.0, "skip": name != "real-world"},
        description=f"`jugglerl experiment {name}`.", fingerprint=lambda c: _policies(["real"]))


# --- the stress sweep (`jugglerl experiment stress`) -----------------------------------------------
def run_stress_sweep(cfg: dict, ctx: RunContext) -> dict:
    argv = ["experiment", "stress", "--trials", str(cfg["trials"]), "--cap", str(cfg["cap"]), "--seed",
            str(cfg["seed"]), "--controllers", ",".join(cfg["controllers"])]
    if cfg.get("axes"):
        argv += ["--axes", ",".join(cfg["axes"])]
    for name, values in (cfg.get("points") or {}).items():
        argv += ["--points", f"{name}={','.join(f'{v:g}' for v in values)}"]
    run_cli([*argv, "--out", str(ctx.folder), "--no-progress"])
    ctx.tick("done")
    md = ctx.folder / "stress.md"
    return {"command": _cmd(argv), "seed": cfg["seed"],
            "summary": "The real-world protocol (fixed and varying release) rerun while one twin effect moves along "
                       "a range, for the policy and MBPP; ratio = the point's mean successful hits per trial over "
                       "the nominal twin's (docs/twin.md, 'Stress sweep').",
            "markdown": md.read_text() if md.is_file() else "",
            "figures": [{"title": "Mean successful hits per trial along each axis", "file": "stress.png"}]}


STRESS = Experiment(
    name="twin-stress", title="Twin stress sweep: one effect at a time", run=run_stress_sweep,
    full={"axes": None, "points": None, "trials": 3, "cap": 60.0, "seed": 41, "controllers": ["policy", "mbpp"]},
    quick={"axes": ["mocap_latency_ms", "racket_tilt_deg", "dropout_pct"],
           "points": {"mocap_latency_ms": [0, 10], "racket_tilt_deg": [1, 3], "dropout_pct": [0, 10]},
           "trials": 1, "cap": 10.0, "seed": 41, "controllers": ["policy", "mbpp"]},
    description="`jugglerl experiment stress`: every axis of `twin.stress.AXES` (full) or three axes at two "
                "points (--quick).", fingerprint=lambda c: _policies(["real"]))


# --- the paper's ablation table (`jugglerl experiment ablations`) -----------------------------------
def _ablation_results(cfg: dict) -> Path | None:
    """The first results file of ``cfg['results']`` that exists (the full report never runs the grid)."""
    return next((Path(p) for p in cfg.get("results", []) if Path(p).is_file()), None)


def run_ablations(cfg: dict, ctx: RunContext) -> dict:
    if cfg.get("quick"):
        argv = ["experiment", "ablations", "--quick"]
        run_cli([*argv, "--out", str(ctx.folder), "--no-progress"])
        summary = ("The tiny grid of `--quick` (the full recipe and one reward ablation, 1 seed, 3 iterations, a "
                   "tiny evaluation and twin run): a check of the pipeline, not a result.")
    else:
        src = _ablation_results(cfg)
        if src is None:
            return {"missing": f"no ablation results at {' or '.join(cfg.get('results', []))}; produce them with "
                               "`jugglerl experiment ablations` (the shipped grid, 27 training runs: about 8 "
                               "CPU-hours, resumable; docs/sweep.md, 'Ablations'). The report never runs it."}
        argv = ["experiment", "ablations", "--results", str(src)]
        run_cli([*argv, "--out", str(ctx.folder), "--no-progress"])
        summary = (f"Rendered from {src} (made by `jugglerl experiment ablations`: the shipped grid "
                   "src/jugglerl/sweep/grids/ablations.yaml trained, evaluated and flown in the twin per seed).")
    ctx.tick("done")
    md = ctx.folder / "ablations.md"
    return {"command": _cmd(argv), "seed": None,
            "summary": summary + " Each row turns off one component of the shipped recipe; ours beside the "
                                 "paper's real-world numbers (Sec. IV-F), and an ordering line computed from them.",
            "markdown": md.read_text() if md.is_file() else "",
            "figures": [{"title": "Learning curves per row (one line per seed)", "file": "ablations_curves.png"},
                        {"title": "Twin trials per row (ours: dots and mean; the paper's mean)",
                         "file": "ablations_trials.png"}]}


def _ablations_fingerprint(cfg: dict) -> object:
    src = None if cfg.get("quick") else _ablation_results(cfg)
    return None if src is None else (str(src), src.stat().st_size, int(src.stat().st_mtime))


ABLATIONS = Experiment(
    name="ablations", title="Ablations: the paper's ablation table (Sec. IV-F)", run=run_ablations,
    full={"results": ["runs/ablations/ablations.json", "docs/ablations/ablations.json"]},
    quick={"quick": True},
    description="`jugglerl experiment ablations`: the full report renders the results of a finished run (it never "
                "starts the ~8 CPU-hour grid); --quick runs the tiny grid.", fingerprint=_ablations_fingerprint)


EXPERIMENTS: tuple[Experiment, ...] = (EVAL, REPLAYS, HEIGHTS, RESTITUTION, CURVES, BENCH, DEPLOY, SYSID,
                                       *(twin_experiment(n) for n in TWIN_EXPERIMENTS), STRESS, ABLATIONS)
"""The built-in experiments, in report order."""
