"""``train()``: build the env, the rsl_rl runner and the run folder, then learn.

Run folder layout (``--out runs/NAME``)::

    config.yaml        resolved task + training config, the command line, seed, machine
    model_latest.pt    last checkpoint (training state: actor, critic, optimizer, iteration), written after
                       the first iteration, every save_interval iterations and at the end
    model_<it>.pt      periodic checkpoints
    policy.pt          deployable policy (actor + normaliser + metadata), loadable by every command
    curve.csv          learning curve: iteration, env steps, wall time, successful hits, ...
    events.out.*       TensorBoard logs (rsl_rl's logger)
"""

from __future__ import annotations

import math
import os
import platform
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch
import yaml

from jugglerl.adapters.rsl_rl import RslRlVecEnv
from jugglerl.devices import ENV_BYTES, check_memory
from jugglerl.params import to_dict
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv
from jugglerl.training.checkpoints import read_run_config, save_policy
from jugglerl.training.config import TrainConfig, auto_update_precision_reason
from jugglerl.training.resolve import training_task
from jugglerl.training.runner import CsvCurve, JuggleRunner


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, torch {torch.__version__}"


def _init_thrust_bias(runner: JuggleRunner, hover_action: float) -> None:
    linears = [m for m in runner.alg.actor.mlp.modules() if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        linears[-1].bias[0] = hover_action


def build_runner(cfg: TrainConfig, task: TaskConfig, device: str = "cpu", log_dir: str | None = None,
                 rank: int = 0, init_policy: bool = True) -> tuple[JuggleEnv, JuggleRunner]:
    """The env and the rsl_rl runner of a training run (``task`` already has the training overrides).

    Sets the torch CPU threads and the global seed (``cfg.seed + rank``); ``init_policy`` applies
    ``cfg.init_thrust_at_hover``. ``train`` and ``jugglerl bench --train`` build runs with this
    (``update_precision='auto'`` is made concrete for ``device`` by ``cfg.to_rsl_rl``).
    """
    if torch.device(device).type == "cpu":
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed + rank)
    env = JuggleEnv(task, cfg.num_envs, device=device, seed=cfg.seed + 1000 * rank, compiled=cfg.compiled_physics,
                    compiled_task=cfg.compiled_task)
    runner = JuggleRunner(RslRlVecEnv(env), cfg.to_rsl_rl(device), log_dir=log_dir, device=device,
                          reward_scale=cfg.reward_scale)
    if init_policy and cfg.init_thrust_at_hover:
        _init_thrust_bias(runner, float(env.hover_action[0]))
    return env, runner


def _check_budget(iterations: int | None, minutes: float | None) -> None:
    if iterations is None and minutes is None:
        raise ValueError("give iterations or minutes")
    if iterations is not None and (isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1):
        raise ValueError(f"iterations (--iterations) must be an integer >= 1 (got {iterations})")
    if minutes is not None and not 0 < minutes < math.inf:
        raise ValueError(f"minutes (--minutes) must be a finite number > 0 (got {minutes})")


def _remaining_budget(iterations: int | None, minutes: float | None, runner: JuggleRunner,
                      latest: Path) -> tuple[int | None, float | None]:
    """What a resumed run still has to train: ``iterations`` and ``minutes`` are the run's totals, so the
    checkpoint's iterations and recorded training time count. ValueError when it already reached them."""
    done, trained_min = runner.current_learning_iteration, runner.wall_offset_s / 60.0
    if iterations is not None:
        if done >= iterations:
            raise ValueError(f"--resume: {latest} is at iteration {done}, already the run's total --iterations "
                             f"{iterations}; give a larger --iterations to train on")
        iterations -= done
    if minutes is not None:
        if trained_min >= minutes:
            raise ValueError(f"--resume: {latest} has trained {trained_min:.2f} min, already the run's total "
                             f"--minutes {minutes:g}; give a larger --minutes to train on")
        minutes -= trained_min
    return iterations, minutes


def _rollout_bytes(cfg: TrainConfig) -> int:
    """Rollout storage per env: steps x (actor + critic observations, action, mean, std, log-prob,
    value, reward, done, return, advantage) as float32."""
    from jugglerl.task.observations import POLICY_OBS_DIM

    return cfg.steps_per_env * 4 * (4 * POLICY_OBS_DIM + 3 * 4 + 8)


def check_logger(name: str) -> None:
    """Raise ValueError (before anything is written) when the package of logger ``name`` is missing."""
    import importlib.util

    package = {"wandb": "wandb", "neptune": "neptune"}.get(name)
    if package is not None and importlib.util.find_spec(package) is None:
        raise ValueError(f"logger {name!r} needs the {package} package: pip install {package} "
                         f"(or use the default logger, tensorboard)")


def train(
    cfg: TrainConfig,
    out: Path,
    iterations: int | None = None,
    minutes: float | None = None,
    device: str = "cpu",
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    task: TaskConfig | None = None,
    command: str | None = None,
) -> dict:
    """Train a juggling policy; returns the last iteration's metrics (see JuggleRunner.learn_for).

    ``iterations`` / ``minutes`` are the run's totals: with ``resume`` the run continues from its
    checkpoint until its iteration count / recorded training time reaches them (ValueError if it already
    has). A checkpoint is saved after the first iteration, every ``cfg.save_interval`` and at the end.

    ``task`` is the training task, every override applied (``jugglerl.training.resolve``); default: the
    ``cfg.preset`` preset changed by ``cfg.training_task_overrides`` (the recipe's, then ``task_overrides``).
    ``update_precision='auto'`` is made concrete here, once, for ``device`` (a resumed run keeps its own).
    Raises FileExistsError if ``out`` holds a run and neither ``resume`` nor ``force`` is set.
    """
    out = Path(out)
    auto_precision = cfg.update_precision == "auto"
    latest = out / "model_latest.pt"
    rank = int(os.getenv("RANK", "0"))
    _check_budget(iterations, minutes)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a run folder")
    check_memory(cfg.num_envs, ENV_BYTES + _rollout_bytes(cfg), device, "num_envs (--envs)")
    # before the run folder is touched, so a bad override or a missing logger leaves nothing behind
    check_logger(cfg.logger)
    task = task if task is not None else training_task(cfg)
    world = int(os.getenv("WORLD_SIZE", "1"))
    if rank == 0:  # only rank 0 owns the run folder (other ranks write nothing)
        if out.exists() and any(out.iterdir()) and not (resume or force):
            raise FileExistsError(f"{out} already holds a run; pass --resume to continue it or --force to overwrite")
        if force and not resume and out.exists():
            shutil.rmtree(out)
        out.mkdir(parents=True, exist_ok=True)
    if resume and not latest.exists():
        raise FileNotFoundError(f"--resume: no checkpoint {latest}")
    if resume:  # a truncated or partial run config stops the resume here
        saved = read_run_config(out / "config.yaml")
        if auto_precision:  # a resumed run keeps the update arithmetic it started with (runs before 'auto': float32)
            cfg = replace(cfg, update_precision=str(saved["train"].get("update_precision", "float32")))
    cfg = cfg.resolved(device)  # config.yaml and policy.pt record what runs ('auto' made concrete)
    if auto_precision and rank == 0:  # 'auto' changes the update's rounding with the hardware: say so
        why = "the run being resumed used it" if resume else auto_update_precision_reason(device, cfg.fast_update)
        print(f"jugglerl train: PPO update in {cfg.update_precision} (update_precision=auto: {why}; "
              "--set update_precision=float32|bfloat16 chooses)", file=sys.stderr)
    env, runner = build_runner(cfg, task, device, log_dir=str(out) if rank == 0 else None, rank=rank,
                               init_policy=not resume)
    if resume:
        runner.load_checkpoint(latest)
        env.control_steps = runner.current_learning_iteration * cfg.steps_per_env  # DR curricula go on
        if rank == 0:  # the curve continues from the checkpoint: rows a killed run logged past it go
            last = CsvCurve.truncate(out / "curve.csv", runner.current_learning_iteration)
            if last is not None and runner.wall_offset_s == 0.0:  # a checkpoint without its wall time
                runner.wall_offset_s = float(last["wall_s"] or 0.0)
        iterations, minutes = _remaining_budget(iterations, minutes, runner, latest)
        # every env restarts at once on resume: spread the time-outs so episode statistics (and the
        # batch) are not one synchronised wave
        env.episode_step = torch.randint(0, task.episode_length, (cfg.num_envs,), generator=env.generator,
                                         device=env.device)

    if rank == 0:
        meta = {
            "command": command or " ".join(sys.argv),
            "seed": cfg.seed,
            "device": device,
            "world_size": world,
            "machine": _machine(),
            "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "train": to_dict(cfg),
            "task": to_dict(task),
        }
        name = "config.yaml" if not resume else f"config_resume_{runner.current_learning_iteration}.yaml"
        (out / name).write_text(yaml.safe_dump(meta, sort_keys=False))

    curve = CsvCurve(out / "curve.csv") if rank == 0 else None

    def ckpt_paths(it: int) -> list[Path]:
        return [latest] + ([out / f"model_{it}.pt"] if it % (cfg.save_interval * 4) == 0 else [])

    t0 = time.time()
    try:
        metrics = runner.learn_for(iterations=iterations, minutes=minutes, progress=progress,
                                   on_iteration=curve, checkpoint_path=ckpt_paths)
    finally:
        if curve is not None:
            curve.close()
    wall = time.time() - t0
    if rank == 0:
        info = {
            "command": command or " ".join(sys.argv),
            "seed": cfg.seed,
            "wall_time_s": round(float(metrics.get("wall_s", wall)), 1),  # all segments of a resumed run
            "machine": _machine(),
            "iterations": runner.current_learning_iteration + 1,
            "env_steps": metrics.get("env_steps"),
            "date": time.strftime("%Y-%m-%d"),
            "update_precision": cfg.update_precision,
        }
        save_policy(out / "policy.pt", runner, cfg, task, info)
    return metrics

