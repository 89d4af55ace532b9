"""``jugglerl bench``: simulator throughput (env-steps/s) and peak memory, eager and compiled;
``--mbpp``: the MBPP baseline's batched planning time.

Parsing and printing only: the simulator benchmark (scenario, timing, medians, peak memory) is
:mod:`jugglerl.physics.bench`, the MBPP planning benchmark :mod:`jugglerl.baseline.bench`.
"""

from __future__ import annotations

import argparse
import sys

from jugglerl.commands.options import (
    add_device_arg,
    add_json_arg,
    add_no_progress_arg,
    add_threads_arg,
    progress_enabled,
    write_json,
)

MODES = ("eager", "compiled")  # = jugglerl.physics.bench.MODES (not imported: keeps --help fast)

def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("bench", help="simulator throughput (env-steps/s) and peak memory",
                       description="Benchmark the batched simulator: env-steps/s (one env-step = one 50 Hz "
                                   "control step with its sub-steps), median of repeats, and peak memory.")
    p.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384],
                   help="batch sizes (default 1024 4096 16384)")
    p.add_argument("--mode", nargs="+", default=list(MODES), choices=MODES,
                   help="eager and/or compiled (default both)")
    p.add_argument("--repeats", type=int, default=None,
                   help="timed repeats per configuration, median reported (default 5; 50 with --mbpp)")
    p.add_argument("--steps", type=int, default=None,
                   help="control steps per repeat (default: about 0.4 s of work, 20-400 steps)")
    add_device_arg(p)
    add_threads_arg(p)  # BENCHMARKS.md: --threads 1 is the fastest eager setting on a 2-core machine
    p.add_argument("--dtype", default="float32", choices=("float32", "float64"), help="default float32")
    p.add_argument("--seed", type=int, default=0, help="seed of the commands and drops (default 0)")
    add_json_arg(p, '[{"envs", "mode", "env_steps_per_s", "peak_mem_mb"}, ...] (with --mbpp: '
                    '[{"envs", "plan_ms", "act_ms"}, ...])')
    add_no_progress_arg(p)
    p.add_argument("--mbpp", action="store_true",
                   help="benchmark MBPP planning time per batched call (median ms) instead of the simulator")
    p.add_argument("--warmup-steps", type=int, default=60,
                   help="--mbpp: control steps MBPP runs before timing (default 60)")
    return p


_quiet = False
"""--no-progress: no per-repeat lines on stderr."""


def _log(msg: str) -> None:
    if not _quiet:
        print(msg, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.devices import resolve_device
    from jugglerl.params import SimParams
    from jugglerl.physics.bench import bench_step

    if any(n < 1 for n in args.envs):
        raise ValueError(f"--envs must be positive integers (got {args.envs})")
    if args.repeats is None:
        args.repeats = 50 if args.mbpp else 5
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1 (got {args.repeats})")
    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1 (got {args.threads})")
    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be >= 1 (omit it for automatic) (got {args.steps})")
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
                _log(f"[{mode} {n}] warm-up{' + compile' if mode == 'compiled' else ''} ...")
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
