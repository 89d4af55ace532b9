"""``jugglerl bench``: simulator throughput (env-steps/s) and peak memory, eager and compiled;
``--mbpp``: the MBPP baseline's batched planning time; ``--train``: end-to-end training throughput;
``--sb3``: Stable-Baselines3 PPO throughput on the batched VecEnv against a ``DummyVecEnv`` of single envs;
``--sweep GRID``: the sweep's local pool against running the grid's jobs one at a time
(:mod:`jugglerl.sweep.bench`).

``--train``: the real training loop (``JuggleRunner.learn_for``, the default recipe plus ``--set``
overrides) for ``--iterations`` PPO iterations per round, ``--repeats`` rounds (default 3) after
``--warmup-iterations`` untimed ones (which include torch.compile); printed and in ``--json``:
env-steps/s and seconds per iteration in rollout and update, medians. ``--baseline`` also times the
plain loop (rsl_rl's PPO update, eager simulator, every speed switch off), alternating with the default in one process,
and reports the speed-up (median of per-round ratios); see :mod:`jugglerl.training.throughput`.

Parsing and printing only: the simulator benchmark (scenario, timing, medians, peak memory) is
:mod:`jugglerl.physics.bench`, the MBPP planning benchmark :mod:`jugglerl.baseline.bench`, the SB3
benchmark :mod:`jugglerl.adapters.sb3_bench`.
"""

from __future__ import annotations

import argparse
import sys

from jugglerl.commands.options import (
    add_device_arg,
    add_json_arg,
    add_no_progress_arg,
    check_count,
    check_input_file,
    check_output_file,
    check_seed,
    check_threads,
    path_arg,
    progress_enabled,
    write_json,
)

MODES = ("eager", "compiled", "packed")  # = jugglerl.physics.bench.MODES (not imported: keeps --help fast)

MAX_ENVS = 10_000_000
"""Largest --envs batch (memory is checked as well, ``jugglerl.devices.check_memory``)."""
MAX_REPEATS = 1000
"""Most timed --repeats per configuration."""
MAX_STEPS = 100_000
"""Most --steps (control steps) per repeat, and most --warmup-steps."""
MAX_ITERATIONS = 10_000
"""Most --iterations per round and --warmup-iterations (--train, --sb3)."""
MAX_SB3_SINGLE = 1024
"""Most single envs in the --sb3 DummyVecEnv (each is a Python object stepped one by one)."""

def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("bench", help="simulator throughput (env-steps/s) and peak memory",
                       description="Benchmark the batched simulator: env-steps/s (one env-step = one 50 Hz "
                                   "control step with its sub-steps), median of repeats, and peak memory.")
    p.add_argument("--envs", type=int, nargs="+", default=None,
                   help="batch sizes (default 1024 4096 16384; with --train one value, default the profile's 4096; "
                        "with --sb3 default 256 1024)")
    p.add_argument("--mode", nargs="+", default=list(MODES), choices=MODES,
                   help="eager, compiled (make_step on a SimState) and/or packed (make_packed_step, compiled, "
                        "on one (29, N) state buffer: docs/physics.md) (default all three)")
    p.add_argument("--repeats", type=int, default=None,
                   help="timed repeats per configuration, median reported "
                        "(default 5; 50 with --mbpp; 3 with --train, --sb3)")
    p.add_argument("--steps", type=int, default=None,
                   help="control steps per repeat (default: about 0.4 s of work, 20-400 steps)")
    add_device_arg(p)
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads (default 1: fastest for eager on 2 cores; try 2 for compiled; "
                        "with --train the TrainConfig default, 1)")
    p.add_argument("--dtype", default="float32", choices=("float32", "float64"), help="default float32")
    p.add_argument("--seed", type=int, default=0, help="seed of the commands and drops (default 0)")
    add_json_arg(p, '[{"envs", "mode", "env_steps_per_s", "peak_mem_mb"}, ...] (with --mbpp: '
                    '[{"envs", "plan_ms", "act_ms"}, ...]; with --sb3: [{"vec_env", "envs", "env_steps_per_s"}, ...])')
    add_no_progress_arg(p)
    p.add_argument("--mbpp", action="store_true",
                   help="benchmark MBPP planning time per batched call (median ms) instead of the simulator")
    p.add_argument("--warmup-steps", type=int, default=60,
                   help="--mbpp: control steps MBPP runs before timing (default 60)")
    t = p.add_argument_group("training throughput (--train)")
    t.add_argument("--train", action="store_true",
                   help="benchmark the end-to-end training loop (env-steps/s, rollout/update split) instead")
    t.add_argument("--iterations", type=int, default=3,
                   help="--train, --sb3: PPO iterations per round (default 3)")
    t.add_argument("--warmup-iterations", type=int, default=2,
                   help="--train: untimed iterations first, incl. torch.compile (default 2)")
    t.add_argument("--baseline", action="store_true",
                   help="--train: also time the plain loop (rsl_rl PPO update, eager simulator, no speed switches), "
                        "alternating, and report the speed-up")
    t.add_argument("--variant", action="append", default=[], metavar="FIELD=VALUE[;FIELD=VALUE]",
                   help="--train: also time the default with these TrainConfig overrides, e.g. "
                        "--variant 'threads=1' --variant 'compile_update=0;parallel_update=0' (repeatable)")
    t.add_argument("--profile", default="cpu", help="--train: TrainConfig profile (default cpu)")
    t.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="--train: TrainConfig override for every variant, as in `jugglerl train --set` "
                        "(repeatable; default: none)")
    g = p.add_argument_group("Stable-Baselines3 throughput (--sb3)")
    g.add_argument("--sb3", action="store_true",
                   help="benchmark SB3's PPO (n_steps 16, one epoch, 64x64 MLP) on JuggleSB3VecEnv for each --envs "
                        "and on a DummyVecEnv of single JuggleGymEnv instead (needs stable-baselines3)")
    g.add_argument("--sb3-single", type=int, default=16, metavar="N",
                   help="--sb3: single envs in the DummyVecEnv compared against (default 16; 0: skip it)")
    w = p.add_argument_group("sweep pool (--sweep)")
    w.add_argument("--sweep", type=path_arg, default=None, metavar="GRID",
                   help="run GRID (e.g. src/jugglerl/sweep/grids/bench.yaml, 4 small cells) twice in fresh "
                        "temporary caches, one job at a time and then in the local pool, and report the pool's "
                        "wall time over the cells' summed single-run seconds (one round; minutes; default: none, "
                        "the simulator benchmark; the simulator's and training's flags do not apply)")
    w.add_argument("--workers", type=int, default=None,
                   help="--sweep: jobs at once in the pool, 1 to 1024 (default: this machine's CPUs // the grid's "
                        "cpus per cell)")
    return p


_quiet = False
"""--no-progress: no per-repeat lines on stderr."""


def _log(msg: str) -> None:
    if not _quiet:
        print(msg, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.devices import ENV_BYTES, check_memory, resolve_device
    from jugglerl.params import SimParams
    from jugglerl.physics.bench import bench_step

    check_output_file(args.json, "--json", stdout_ok=True)
    for n in args.envs or []:
        check_count(n, "--envs", 1, MAX_ENVS)
    if args.workers is not None:
        if not 1 <= args.workers <= 1024:
            raise ValueError(f"--workers must be 1 to 1024 jobs at once (got {args.workers})")
        if args.sweep is None:
            raise ValueError("--workers is the pool size of --sweep GRID: give --sweep too")
    if args.train + args.mbpp + args.sb3 + (args.sweep is not None) > 1:
        raise ValueError("--train, --mbpp, --sb3 and --sweep are different benchmarks: give one")
    if args.sweep is not None:
        return _run_sweep(args)
    if args.repeats is None:
        args.repeats = 50 if args.mbpp else 3 if args.train or args.sb3 else 5
    check_count(args.repeats, "--repeats", 1, MAX_REPEATS)
    if args.threads is not None:
        check_threads(args.threads)
    check_count(args.steps, "--steps", 1, MAX_STEPS)
    check_seed(args.seed)
    check_count(args.warmup_steps, "--warmup-steps", 0, MAX_STEPS)
    check_count(args.iterations, "--iterations", 1, MAX_ITERATIONS)
    check_count(args.warmup_iterations, "--warmup-iterations", 0, MAX_ITERATIONS)
    check_count(args.sb3_single, "--sb3-single", 0, MAX_SB3_SINGLE)
    _check_train_flags(args)
    check_memory(max(args.envs or [1]), ENV_BYTES, resolve_device(args.device), "--envs")
    if args.train:
        return _run_train(args)
    if args.sb3:
        return _run_sb3(args)
    if args.envs is None:
        args.envs = [1024, 4096, 16384]
    if args.threads is None:
        args.threads = 1
    global _quiet
    _quiet = not progress_enabled(args)
    device = resolve_device(args.device)
    dtype = getattr(torch, args.dtype)
    torch.set_num_threads(args.threads)
    if args.mbpp:
        return _run_mbpp(args, device)
    params = SimParams()
    _log(f"jugglerl bench: device {device}, {args.dtype}, {torch.get_num_threads()} thread(s), "
         f"{params.substeps} sub-steps of {params.dt * 1000:g} ms per env-step, torch {torch.__version__}")
    records = []
    with torch.no_grad():
        for mode in args.mode:
            for n in args.envs:
                _log(f"[{mode} {n}] warm-up{' + compile' if mode != 'eager' else ''} ...")
                rec = bench_step(params, n, mode, device, dtype, args.repeats, args.steps or 0, args.seed, _log)
                lo, hi = rec["_spread"]
                _log(f"[{mode} {n}] median {rec['env_steps_per_s'] / 1e6:.3f} M env-steps/s "
                     f"(range {lo / 1e6:.3f}-{hi / 1e6:.3f}; {rec['_steps']} steps x {args.repeats}; "
                     f"first call {rec['_first_call_s']:.1f} s; "
                     f"{rec['_contacts_per_env_step'] * 1000:.1f} contacts per 1000 env-steps; "
                     f"peak mem {rec['peak_mem_mb']:.0f} MB)")
                records.append(rec)
    print(f"{'mode':<9} {'envs':>7} {'M env-steps/s':>14} {'peak MB':>8}")
    for rec in records:
        print(f"{rec['mode']:<9} {rec['envs']:>7} {rec['env_steps_per_s'] / 1e6:>14.3f} {rec['peak_mem_mb']:>8.0f}")
    _write_json(args.json, records)
    return 0


def _check_train_flags(args: argparse.Namespace) -> None:
    """ValueError for a --profile, --set or --variant that TrainConfig does not take (checked whichever
    benchmark runs)."""
    from dataclasses import replace

    from jugglerl.overrides import parse_fields
    from jugglerl.training.config import PROFILES, TrainConfig

    if args.profile not in PROFILES:
        raise ValueError(f"--profile {args.profile!r}: valid profiles: {', '.join(PROFILES)}")
    cfg = TrainConfig.from_profile(args.profile, **parse_fields(TrainConfig, args.set, "--set"))
    for spec in args.variant:
        items = [x for x in spec.split(";") if x]
        if not items:
            raise ValueError(f"--variant {spec!r}: expected FIELD=VALUE[;FIELD=VALUE]")
        replace(cfg, **parse_fields(TrainConfig, items, "--variant"))


def _write_json(path: str | None, records: list[dict]) -> None:
    """Write the records without their private ``_`` keys (no-op when ``path`` is None; '-': stdout)."""
    write_json(path, [{k: v for k, v in rec.items() if not k.startswith("_")} for rec in records])


def _run_mbpp(args: argparse.Namespace, device) -> int:
    import torch

    from jugglerl.baseline.bench import bench_mbpp

    repeats = args.repeats
    _log(f"jugglerl bench --mbpp: device {device}, {torch.get_num_threads()} thread(s), {repeats} repeats, "
         f"{args.warmup_steps} warm-up steps, torch {torch.__version__}")
    records = []
    with torch.no_grad():
        for n in args.envs:
            rec = bench_mbpp(n, device, repeats, args.warmup_steps, args.seed)
            lo, hi = rec["_plan_range"]
            _log(f"[mbpp {n}] plan median {rec['plan_ms']:.1f} ms (range {lo:.1f}-{hi:.1f}), full step "
                 f"{rec['act_ms']:.1f} ms, {100 * rec['_impact_fraction']:.0f}% of envs planning a hit")
            records.append(rec)
    print(f"{'envs':>7} {'plan ms':>9} {'step ms':>9}")
    for rec in records:
        print(f"{rec['envs']:>7} {rec['plan_ms']:>9.2f} {rec['act_ms']:>9.2f}")
    _write_json(args.json, records)
    return 0


def _run_sweep(args: argparse.Namespace) -> int:
    from jugglerl.sweep.bench import bench_sweep

    check_input_file(args.sweep, "--sweep", "grid file")
    global _quiet
    _quiet = not progress_enabled(args)
    rec = bench_sweep(args.sweep, workers=args.workers, log=_log)
    if rec["pool_over_summed"] is None:
        raise ValueError(f"--sweep: {args.sweep}: its cells took no measurable time; nothing to compare")
    print(f"sweep {rec['grid']}: {rec['cells']} cells; one at a time {rec['sequential_wall_s']:.1f} s "
          f"(cells' own seconds summed {rec['summed_cell_s']:.1f} s); pool of {rec['workers']} "
          f"{rec['pool_wall_s']:.1f} s = {rec['pool_over_summed']:.2f} x the summed seconds "
          f"({rec['machine_cpus']} CPUs, {rec['cpus_per_cell']} per cell; tables "
          f"{'agree' if rec['tables_agree'] else 'differ'})")
    write_json(args.json, rec)
    return 0


def _run_sb3(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.adapters.sb3_bench import SB3BenchConfig, bench_sb3, require_sb3
    from jugglerl.devices import resolve_device

    require_sb3()
    global _quiet
    _quiet = not progress_enabled(args)
    torch.set_num_threads(args.threads if args.threads is not None else 1)
    cfg = SB3BenchConfig(iterations=args.iterations, repeats=args.repeats, seed=args.seed,
                         device=str(resolve_device(args.device)))
    envs = args.envs if args.envs is not None else [256, 1024]
    _log(f"jugglerl bench --sb3: device {cfg.device}, {torch.get_num_threads()} thread(s), PPO n_steps "
         f"{cfg.n_steps}, {cfg.n_epochs} epoch, {args.repeats} round(s) of {args.iterations} iteration(s), "
         f"torch {torch.__version__}")
    records = bench_sb3(envs, args.sb3_single, cfg, _log)
    print(f"{'vec env':<16} {'envs':>6} {'env-steps/s':>12}")
    for rec in records:
        print(f"{rec['vec_env']:<16} {rec['envs']:>6} {rec['env_steps_per_s']:>12,.0f}")
    _write_json(args.json, records)
    return 0


def _run_train(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import torch

    from jugglerl.devices import resolve_device
    from jugglerl.overrides import parse_fields
    from jugglerl.training.config import TrainConfig
    from jugglerl.training.throughput import Variant, baseline_variant, measure_training

    if args.envs is not None and len(args.envs) != 1:
        raise ValueError(f"--train takes one --envs value (got {args.envs})")
    overrides = parse_fields(TrainConfig, args.set, "--set")
    if args.envs is not None:
        overrides["num_envs"] = args.envs[0]
    if args.threads is not None:
        overrides["threads"] = args.threads
    device = str(resolve_device(args.device))
    cfg = TrainConfig.from_profile(args.profile, **overrides)
    variants = ([baseline_variant(cfg)] if args.baseline else []) + [Variant("default", cfg)]
    for spec in args.variant:
        items = [x for x in spec.split(";") if x]
        variants.append(Variant(";".join(items), replace(cfg, **parse_fields(TrainConfig, items, "--variant"))))
    _log(f"jugglerl bench --train: device {device}, {cfg.num_envs} envs x {cfg.steps_per_env} steps, "
         f"{cfg.threads} thread(s), update precision {cfg.resolved(device).update_precision}, "
         f"{args.repeats} round(s) of {args.iterations} iteration(s) after {args.warmup_iterations} warm-up, "
         f"torch {torch.__version__}")
    records = measure_training(variants, iterations=args.iterations, repeats=args.repeats,
                               warmup=args.warmup_iterations, device=device, log=_log)
    width = max(9, *(len(r["name"]) for r in records))
    print(f"{'variant':<{width}} {'threads':>7} {'update':>8} {'k env-steps/s':>14} {'rollout ms':>11} "
          f"{'update ms':>10} {'warm-up s':>10} {'speed-up':>9}")
    for r in records:
        print(f"{r['name']:<{width}} {r['threads']:>7} {r['update_precision']:>8} {r['env_steps_per_s'] / 1e3:>14.1f} "
              f"{1000 * r['rollout_s']:>11.0f} {1000 * r['update_s']:>10.0f} {r['first_s']:>10.1f} "
              f"{r['speedup']:>8.2f}x")
    _write_json(args.json, records)
    return 0
