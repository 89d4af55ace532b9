"""``jugglerl bench``: simulator throughput (env-steps/s) and peak memory, eager and compiled;
``--mbpp``: the MBPP baseline's batched planning time.

One env-step is one 50 Hz control step with all its physics sub-steps. Commands are random CTBR
around hover (thrust m g (1 + 5 % noise), body rates 0.3 rad/s noise, drawn before timing); balls
are dropped onto the rackets from 0.4-1.2 m and bounce (about one contact per env every 0.5-1 s,
like juggling); envs whose ball fell away or stopped bouncing (or whose drone tilted past 60 deg)
are re-seeded between timed repeats. Each
configuration gets one untimed warm-up repeat (which also compiles), then ``--repeats`` timed
repeats of ``--steps`` steps; the median is reported.

``--mbpp``: instead, the MBPP baseline's planning cost. N envs of the paper-sim task are driven by
MBPP for ``--warmup-steps`` (so balls are in flight, hits are being planned); then, per timed repeat,
one batched replan (``MBPPController.replan``: impact prediction, aim, candidate primitives, feasibility,
selection) and one full controller step (``act``: filter + replan + tracking) are timed on the same
observation, and the env advances one step with that action. Medians over ``--repeats`` (default 50
with --mbpp).

Peak memory: on CUDA ``torch.cuda.max_memory_allocated`` per configuration; on CPU the process's
resident-set high-water mark (``resource.getrusage(RUSAGE_SELF).ru_maxrss``), which includes the
Python/torch baseline and only grows, so later configurations report the maximum so far.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

MODES = ("eager", "compiled")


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
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or auto (default cpu)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1: fastest for eager on 2 cores; try 2 for compiled)")
    p.add_argument("--dtype", default="float32", choices=("float32", "float64"), help="default float32")
    p.add_argument("--seed", type=int, default=0, help="seed of the commands and drops (default 0)")
    p.add_argument("--json", type=Path, default=None,
                   help='write [{"envs", "mode", "env_steps_per_s", "peak_mem_mb"}, ...] here '
                        '(with --mbpp: [{"envs", "plan_ms", "act_ms"}, ...])')
    p.add_argument("--mbpp", action="store_true",
                   help="benchmark MBPP planning time per batched call (median ms) instead of the simulator")
    p.add_argument("--warmup-steps", type=int, default=60,
                   help="--mbpp: control steps MBPP runs before timing (default 60)")
    return p


def bench_mbpp(n: int, device, repeats: int, warmup: int, seed: int) -> dict:
    """Median wall time of one batched MBPP replan and one full MBPP step for ``n`` envs."""
    import torch

    from jugglerl.baseline import MBPPController
    from jugglerl.commands.eval import build_task
    from jugglerl.task.env import JuggleEnv

    task = build_task("paper-sim")
    env = JuggleEnv(task, n, device=device, seed=seed)
    ctrl = MBPPController(task, n, device=device)
    obs, _ = env.observations()
    for _ in range(warmup):
        obs = env.step(ctrl.act(obs)).obs
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    plan_s, act_s, impact = [], [], 0.0
    for _ in range(repeats):
        o = obs.to(ctrl.dtype)
        pos, rot, vel = o[:, 0:3], o[:, 3:12].reshape(-1, 3, 3), o[:, 12:15]
        a0 = ctrl.thrust_acc.unsqueeze(-1) * rot[:, :, 2] - ctrl.g * ctrl.ez
        sync()
        t0 = time.perf_counter()
        ctrl.replan(pos, vel, a0)
        sync()
        plan_s.append(time.perf_counter() - t0)
        impact += float(ctrl.diagnostics["impact_mode"].float().mean())
        t0 = time.perf_counter()
        action = ctrl.act(obs)
        sync()
        act_s.append(time.perf_counter() - t0)
        obs = env.step(action).obs
    return {"envs": n, "plan_ms": 1000 * statistics.median(plan_s), "act_ms": 1000 * statistics.median(act_s),
            "_impact_fraction": impact / repeats, "_plan_range": (1000 * min(plan_s), 1000 * max(plan_s))}


def _peak_mem_mb(device) -> float:
    import torch

    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class _Scenario:
    """Drones hovering at 1 m with balls dropped onto their rackets, and a bank of random commands."""

    def __init__(self, params, n: int, device, dtype, seed: int, bank: int = 16) -> None:
        import torch

        self.params, self.n, self.device, self.dtype = params, n, device, dtype
        self.gen = torch.Generator(device="cpu").manual_seed(seed)
        q = params.quad
        cmds = []
        for _ in range(bank):
            noise = torch.randn(n, 4, generator=self.gen, dtype=torch.float64)
            cmd = torch.cat((q.mass * q.gravity * (1.0 + 0.05 * noise[:, :1]), 0.3 * noise[:, 1:]), 1)
            cmds.append(cmd.to(device=device, dtype=dtype))
        self.commands = cmds
        self.state = self.fresh(n)

    def fresh(self, n: int):
        import torch

        from jugglerl.physics import reset

        p = self.params
        pos = torch.zeros(n, 3, dtype=torch.float64)
        pos[:, 2] = 1.0
        ball = pos.clone()
        ball[:, :2] += 0.01 * torch.randn(n, 2, generator=self.gen, dtype=torch.float64)
        drop = 0.4 + 0.8 * torch.rand(n, generator=self.gen, dtype=torch.float64)
        ball[:, 2] += p.racket.offset + p.ball.radius + drop
        return reset(p, pos.to(self.device, self.dtype), ball.to(self.device, self.dtype))

    def reseed(self) -> int:
        """Re-seed envs whose ball fell below the racket or stopped bouncing (arc apex < 10 cm above the
        racket), or whose drone tilted past 60 deg."""
        import torch

        s = self.state
        racket_z = s.pos[:, 2] + self.params.racket.offset
        apex = s.ball_pos[:, 2] + s.ball_vel[:, 2].clamp_min(0) ** 2 / (2 * self.params.quad.gravity)
        fell = (s.ball_pos[:, 2] < racket_z - 0.05) | (apex < racket_z + self.params.ball.radius + 0.1)
        tilted = (1.0 - 2.0 * (s.quat[:, 1] ** 2 + s.quat[:, 2] ** 2)) < 0.5  # body z . world z < cos 60
        bad = fell | tilted | ~torch.isfinite(s.pos).all(1)
        count = int(bad.sum())
        if count:
            self.state = s.where(bad, self.fresh(self.n))
        return count

    def run(self, fn, steps: int) -> tuple[float, int]:
        """Time ``steps`` control steps; returns (seconds, contacts)."""
        import torch

        sync = torch.cuda.synchronize if self.device.type == "cuda" else (lambda: None)
        state, bank = self.state, self.commands
        contacts = torch.zeros((), dtype=torch.int64, device=self.device)
        sync()
        t0 = time.perf_counter()
        for k in range(steps):
            state, ev = fn(state, bank[k % len(bank)])
            contacts += ev.contact.sum()
        sync()
        elapsed = time.perf_counter() - t0
        self.state = state
        return elapsed, int(contacts)


def bench_one(params, n: int, mode: str, device, dtype, repeats: int, steps: int, seed: int) -> dict:
    """Benchmark one (envs, mode) configuration; returns the JSON record plus diagnostics."""
    import torch

    from jugglerl.physics import make_step

    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    scen = _Scenario(params, n, device, dtype, seed)
    fn = make_step(params, compiled=(mode == "compiled"))
    t0 = time.perf_counter()
    scen.run(fn, 2)  # first call compiles in compiled mode
    warm = time.perf_counter() - t0
    if steps <= 0:  # about 0.4 s per repeat, from the warm-up speed
        dt, _ = scen.run(fn, 5)
        steps = int(min(400, max(20, 0.4 / max(dt / 5, 1e-6))))
    scen.run(fn, steps)  # warm-up repeat
    rates, contacts, reseeded = [], 0, 0
    for r in range(repeats):
        reseeded += scen.reseed()
        elapsed, c = scen.run(fn, steps)
        contacts += c
        rates.append(n * steps / elapsed)
        _log(f"  [{mode} {n}] repeat {r + 1}/{repeats}: {rates[-1] / 1e6:.3f} M env-steps/s")
    return {
        "envs": n,
        "mode": mode,
        "env_steps_per_s": statistics.median(rates),
        "peak_mem_mb": round(_peak_mem_mb(device), 1),
        "_steps": steps,
        "_first_call_s": warm,
        "_contacts_per_env_step": contacts / (n * steps * repeats),
        "_reseeded": reseeded,
        "_spread": (min(rates), max(rates)),
    }


def run(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.devices import resolve_device
    from jugglerl.params import SimParams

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
                rec = bench_one(params, n, mode, device, dtype, args.repeats, args.steps or 0, args.seed)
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


def _write_json(path: Path | None, records: list[dict]) -> None:
    """Write the records without their private ``_`` keys (no-op when ``path`` is None)."""
    if path is None:
        return
    out = [{k: v for k, v in rec.items() if not k.startswith("_")} for rec in records]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    _log(f"wrote {path}")


def _run_mbpp(args: argparse.Namespace, device) -> int:
    import torch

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
