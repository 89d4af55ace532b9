"""The MBPP planning benchmark (``jugglerl bench --mbpp``).

N envs of the paper-sim task are driven by MBPP for ``warmup`` steps (so balls are in flight, hits
are being planned); then, per timed repeat, one batched replan (``MBPPController.replan``: impact
prediction, aim, candidate primitives, feasibility, selection) and one full controller step (``act``:
filter + replan + tracking) are timed on the same observation, and the env advances one step with
that action. Medians over ``repeats``.
"""

from __future__ import annotations

import statistics
import time

import torch

from jugglerl.baseline.mbpp import MBPPController
from jugglerl.registry import make_env
from jugglerl.task.interface import obs_part


def bench_mbpp(n: int, device: torch.device, repeats: int, warmup: int, seed: int) -> dict:
    """Median wall time of one batched MBPP replan and one full MBPP step for ``n`` envs."""
    env = make_env("paper-sim", n, device=device, seed=seed)
    task = env.cfg
    ctrl = MBPPController(task, n, device=device)
    obs, _ = env.observations()
    for _ in range(warmup):
        obs = env.step(ctrl.act(obs)).obs
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    plan_s, act_s, impact = [], [], 0.0
    for _ in range(repeats):
        o = obs.to(ctrl.dtype)
        pos, rot, vel = obs_part(o, "quad_pos"), obs_part(o, "rot"), obs_part(o, "quad_vel")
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
