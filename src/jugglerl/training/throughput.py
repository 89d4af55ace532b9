"""End-to-end training throughput: env-steps/s of the real training loop and its rollout/update split.

``measure_training`` builds one training run per variant (``build_runner``: the env, rsl_rl's runner,
the PPO of the variant's :class:`TrainConfig`), runs ``warmup`` iterations of each (these include
any ``torch.compile``; their time is reported as ``first_s``), then ``repeats`` rounds of
``iterations`` iterations per variant, alternating the order every round, so that variants measured
in one call share the machine's load as fairly as possible. Per round, a variant's rate is
``num_envs * steps_per_env * iterations / (rollout + update time)`` as ``JuggleRunner.learn_for``
measures it (rollout: policy + env steps + storage; update: returns/GAE + PPO update); the
median over rounds is reported, and ``speedup`` is the median of the per-round ratios to the first
variant.
"""

from __future__ import annotations

import contextlib
import io
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import torch

from jugglerl.task.config import TaskConfig
from jugglerl.task.overrides import apply_task_overrides
from jugglerl.training.config import TrainConfig
from jugglerl.training.train import build_runner

BASELINE_OVERRIDES: dict[str, object] = {"fast_update": False, "compile_update": False, "compiled_physics": False,
                                         "compiled_task": False, "compile_act": False, "update_precision": "float32"}
"""The plain training loop: rsl_rl's own ``PPO.update``, the eager simulator and task step, float32; every
speed switch of :class:`TrainConfig` off."""


@dataclass(frozen=True)
class Variant:
    """One training configuration to time."""

    name: str
    """Label in the output."""
    cfg: TrainConfig
    """Its training configuration."""


def measure_training(
    variants: list[Variant],
    iterations: int = 3,
    repeats: int = 5,
    warmup: int = 2,
    device: str = "cpu",
    task: TaskConfig | None = None,
    log: Callable[[str], None] = lambda msg: None,
) -> list[dict]:
    """Time the training loop of each variant (see module docstring); one record per variant:
    ``name, num_envs, threads, update_precision`` (as resolved), ``env_steps_per_s, rollout_s,
    update_s`` (medians, seconds per iteration), ``rollout_env_steps_per_s``, ``first_s`` (warm-up incl.
    compile), ``speedup``, ``rates`` (every round)."""
    if not variants:
        raise ValueError("measure_training: give at least one variant")
    for name, value in (("iterations", iterations), ("repeats", repeats), ("warmup", warmup)):
        if value < (0 if name == "warmup" else 1):
            raise ValueError(f"measure_training: {name} must be >= {0 if name == 'warmup' else 1} (got {value})")
    runs = []
    for v in variants:
        t = apply_task_overrides(task or TaskConfig.preset(v.cfg.preset), list(v.cfg.training_task_overrides))
        with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints the models
            env, runner = build_runner(v.cfg, t, device)
        runs.append((v, runner))
    first: dict[str, float] = {}
    for v, runner in runs:
        _threads(v.cfg, device)
        t0 = time.perf_counter()
        if warmup:
            runner.learn_for(iterations=warmup, progress=False)
        first[v.name] = time.perf_counter() - t0
        log(f"[{v.name}] warm-up {warmup} iteration(s): {first[v.name]:.1f} s")
    per_round: dict[str, list[dict]] = {v.name: [] for v in variants}
    for r in range(repeats):
        order = runs if r % 2 == 0 else runs[::-1]
        for v, runner in order:
            _threads(v.cfg, device)
            its: list[dict] = []
            runner.learn_for(iterations=iterations, progress=False, on_iteration=its.append)
            rollout = sum(m["rollout_s"] for m in its)
            update = sum(m["update_s"] for m in its)
            steps = v.cfg.num_envs * v.cfg.steps_per_env * iterations
            per_round[v.name].append({"rate": steps / (rollout + update), "rollout": rollout / iterations,
                                      "update": update / iterations})
            log(f"[{v.name}] round {r + 1}/{repeats}: {steps / (rollout + update) / 1e3:.1f} k env-steps/s "
                f"(rollout {1000 * rollout / iterations:.0f} ms + update {1000 * update / iterations:.0f} ms "
                f"per iteration)")
    base = per_round[variants[0].name]
    records = []
    for v in variants:
        rounds = per_round[v.name]
        rollout = statistics.median(x["rollout"] for x in rounds)
        records.append({
            "name": v.name,
            "num_envs": v.cfg.num_envs,
            "steps_per_env": v.cfg.steps_per_env,
            "threads": v.cfg.threads,
            "fast_update": v.cfg.fast_update,
            "compile_update": v.cfg.compile_update,
            "compiled_physics": v.cfg.compiled_physics,
            "compiled_task": v.cfg.compiled_task,
            "compile_act": v.cfg.compile_act,
            "update_precision": v.cfg.resolved(device).update_precision,
            "env_steps_per_s": statistics.median(x["rate"] for x in rounds),
            "rollout_s": rollout,
            "update_s": statistics.median(x["update"] for x in rounds),
            "rollout_env_steps_per_s": v.cfg.num_envs * v.cfg.steps_per_env / rollout,
            "first_s": first[v.name],
            "speedup": statistics.median(x["rate"] / b["rate"] for x, b in zip(rounds, base, strict=True)),
            "rates": [x["rate"] for x in rounds],
        })
    return records


def _threads(cfg: TrainConfig, device: str) -> None:
    if torch.device(device).type == "cpu":
        torch.set_num_threads(cfg.threads)


def baseline_variant(cfg: TrainConfig) -> Variant:
    """``cfg`` with every speed switch off: the plain training loop (see BASELINE_OVERRIDES)."""
    return Variant("baseline", replace(cfg, **BASELINE_OVERRIDES))
