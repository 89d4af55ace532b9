"""The simulator benchmark (``jugglerl bench``): env-steps/s and peak memory of the batched physics step.

One env-step is one 50 Hz control step with all its physics sub-steps. Commands are random CTBR
around hover (thrust m g (1 + 5 % noise), body rates 0.3 rad/s noise, drawn before timing); balls
are dropped onto the rackets from 0.4-1.2 m and bounce (about one contact per env every 0.5-1 s,
like juggling); envs whose ball fell away or stopped bouncing (or whose drone tilted past 60 deg)
are re-seeded between timed repeats. Each configuration gets one untimed warm-up repeat (which also
compiles), then ``repeats`` timed repeats of ``steps`` steps; the median is reported.

Peak memory: on CUDA ``torch.cuda.max_memory_allocated`` per configuration; on CPU the process's
resident-set high-water mark (``resource.getrusage(RUSAGE_SELF).ru_maxrss``), which includes the
Python/torch baseline and only grows, so later configurations report the maximum so far.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch

from jugglerl.params import SimParams
from jugglerl.physics.packed import PackedState, make_packed_step
from jugglerl.physics.sim import make_step, reset

MODES = ("eager", "compiled", "packed")
"""Step implementations :func:`bench_step` can time: ``make_step`` eager and compiled (a ``SimState`` and
an (N, 4) command in, a ``SimState`` and ``ContactEvents`` out), and ``make_packed_step`` compiled
(the state as one (29, N) buffer, the command as (4, N) rows: ``physics/packed.py``)."""


def peak_mem_mb(device: torch.device) -> float:
    """Peak memory so far, MB (see the module docstring)."""
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


class Scenario:
    """Drones hovering at 1 m with balls dropped onto their rackets, and a bank of random commands."""

    def __init__(self, params: SimParams, n: int, device: torch.device, dtype: torch.dtype, seed: int,
                 bank: int = 16) -> None:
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
        """``n`` hovering drones at 1 m with a ball 0.4-1.2 m above each racket."""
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

    def run(self, fn: Callable, steps: int) -> tuple[float, int]:
        """Time ``steps`` control steps of a ``make_step`` function; returns (seconds, contacts)."""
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

    def run_packed(self, fn: Callable, steps: int) -> tuple[float, int]:
        """The same for a ``make_packed_step`` function (state packed and commands transposed untimed)."""
        sync = torch.cuda.synchronize if self.device.type == "cuda" else (lambda: None)
        packed = PackedState.of(self.state)
        bank = [c.T.contiguous() for c in self.commands]
        contacts = torch.zeros((), dtype=self.dtype, device=self.device)
        sync()
        t0 = time.perf_counter()
        for k in range(steps):
            packed, ev = fn(packed, bank[k % len(bank)])
            contacts += ev[:, 0].sum()
        sync()
        elapsed = time.perf_counter() - t0
        self.state = packed.state()
        return elapsed, int(round(float(contacts)))


def bench_step(params: SimParams, n: int, mode: str, device: torch.device, dtype: torch.dtype, repeats: int,
               steps: int, seed: int, log: Callable[[str], None] = lambda msg: None) -> dict:
    """Benchmark one (envs, mode) configuration; returns the JSON record plus ``_`` diagnostics.

    ``steps`` <= 0: about 0.4 s of work per repeat (20-400 steps). ``log`` receives one line per repeat.
    """
    if mode not in MODES:
        raise ValueError(f"unknown bench mode {mode!r}; valid: {', '.join(MODES)}")
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    scen = Scenario(params, n, device, dtype, seed)
    if mode == "packed":
        fn, run = make_packed_step(params, compiled=True), scen.run_packed
    else:
        fn, run = make_step(params, compiled=(mode == "compiled")), scen.run
    t0 = time.perf_counter()
    run(fn, 2)  # first call compiles in compiled modes
    warm = time.perf_counter() - t0
    if steps <= 0:  # about 0.4 s per repeat, from the warm-up speed
        dt, _ = run(fn, 5)
        steps = int(min(400, max(20, 0.4 / max(dt / 5, 1e-6))))
    run(fn, steps)  # warm-up repeat
    rates, contacts, reseeded = [], 0, 0
    for r in range(repeats):
        reseeded += scen.reseed()
        elapsed, c = run(fn, steps)
        contacts += c
        rates.append(n * steps / elapsed)
        log(f"  [{mode} {n}] repeat {r + 1}/{repeats}: {rates[-1] / 1e6:.3f} M env-steps/s")
    return {
        "envs": n,
        "mode": mode,
        "env_steps_per_s": statistics.median(rates),
        "peak_mem_mb": round(peak_mem_mb(device), 1),
        "_steps": steps,
        "_first_call_s": warm,
        "_contacts_per_env_step": contacts / (n * steps * repeats),
        "_reseeded": reseeded,
        "_spread": (min(rates), max(rates)),
    }
