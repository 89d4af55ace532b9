"""``jugglerl train``: PPO (rsl_rl) on the juggling task."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from jugglerl.commands.options import (
    PRESET_NAMES,
    add_device_arg,
    add_no_progress_arg,
    add_params_arg,
    check_count,
    check_output_dir,
    check_range,
    check_seed,
    check_text,
    check_threads,
    path_arg,
)
from jugglerl.training.config import LOGGERS, PROFILES, RECIPES

MAX_MINUTES = 7 * 24 * 60.0
"""Longest --minutes budget: a week of wall-clock time."""

MAX_ENVS = 10_000_000
"""Most --envs (memory is checked as well when the run starts)."""

MAX_ITERATIONS = 1_000_000
"""Most --iterations (the shipped policies took a few thousand)."""


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("train", help="train a juggling policy with PPO (rsl_rl)",
                       description="Train a juggling policy with PPO (rsl_rl OnPolicyRunner, asymmetric critic).")
    # preset, profile, envs, seed, threads: None here so that --config can set them; the help says
    # the default that applies when neither the flag nor the config file does
    p.add_argument("--config", type=path_arg, default=None, metavar="FILE",
                   help="YAML file with 'train:' (TrainConfig fields, as --set) and 'task:' (task fields, as "
                        "--task) sections; a run's config.yaml is one. Flags given on the command line win "
                        "(default: none)")
    p.add_argument("--preset", default=None, choices=PRESET_NAMES,
                   help=f"task preset: {', '.join(PRESET_NAMES)} (default real)")
    add_params_arg(p)
    p.add_argument("--profile", default=None, choices=sorted(PROFILES),
                   help="hyper-parameter profile: cpu (64x64, 2-core laptop) or gpu (3x256, reference) (default cpu)")
    p.add_argument("--envs", type=int, default=None, help="parallel envs (default: the profile's, 4096)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--minutes", type=float, default=None,
                   help="the run's wall-clock training budget in minutes, in total: --resume trains until the "
                        "time its checkpoint recorded reaches it (default 10 when --iterations is not given)")
    g.add_argument("--iterations", type=int, default=None,
                   help="the run's PPO iterations in total: --resume continues from the checkpoint's iteration "
                        "up to this one (default: use --minutes)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    add_device_arg(p)
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads (default 1: single-threaded kernels, the critic's work on a second "
                        "stream; 2: two-thread kernels, faster on an idle machine, much slower when another "
                        "job shares the cores: docs/training.md)")
    p.add_argument("--out", type=path_arg, default=None,
                   help="run FOLDER (checkpoints, policy.pt, config.yaml, curve.csv, logs) "
                        "(default runs/<preset>-s<seed>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from model_latest.pt (saved after the first iteration, every "
                        "save_interval and at the end) up to its total --iterations or --minutes; an error if "
                        "the checkpoint has reached it already")
    p.add_argument("--force", action="store_true", help="overwrite an existing run in --out")
    add_no_progress_arg(p)
    p.add_argument("--logger", default=None, choices=LOGGERS,
                   help="experiment logger (rsl_rl's writers): tensorboard (event files in the run folder), "
                        "wandb (pip install wandb; WANDB_MODE=offline works without an account) or neptune "
                        "(pip install neptune; NEPTUNE_API_TOKEN, NEPTUNE_USERNAME); the last two also write "
                        "TensorBoard files (default tensorboard)")
    p.add_argument("--log-project", default=None, metavar="NAME",
                   help="wandb / neptune project name (default jugglerl)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a TrainConfig field, e.g. --set entropy_coef=0.01 --set hidden_dims=128,128 "
                        "(repeatable; see jugglerl/training/config.py; default: none)")
    p.add_argument("--task", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a task field for training, dotted for nested ones, e.g. --task rewards.xy=0 "
                        "(ablation) --task dr.ball_xy=-0.1,0.1 --task episode_length=250 (repeatable; applied "
                        "after the --recipe's; saved in config.yaml; pass the same ones again with --resume; "
                        "default: none)")
    p.add_argument("--recipe", default=None, choices=sorted(RECIPES),
                   help="training recipe (default: the preset's, tilt for real and twin, adaptive for "
                        "paper-sim): paper = the preset exactly as the paper defines it; wide-release = ball "
                        "release x, y U[+-0.12] m; adaptive = wide-release + bounce-memory observation + "
                        "apex-shaping reward; robust = adaptive + rotor-lag, thrust, observation latency and "
                        "noise randomisation; margins = robust + first-catch levers, command latency, latency "
                        "jitter and racket tilt N(0, 2 deg); tilt = margins with the tilt's std grown to 3.5 deg over "
                        "iterations 300-700 (docs/training.md)")
    return p


def run(args: argparse.Namespace) -> int:
    from jugglerl.devices import resolve_device
    from jugglerl.training.resolve import TrainingRequest, resolve_training
    from jugglerl.training.runner import TrainingDiverged
    from jugglerl.training.train import train

    if args.out is not None:
        check_output_dir(args.out, "--out")
    check_range(args.minutes, "--minutes", 0.0, MAX_MINUTES, low_open=True, unit="min")
    check_count(args.iterations, "--iterations", 1, MAX_ITERATIONS)
    check_count(args.envs, "--envs", 1, MAX_ENVS)
    check_seed(args.seed)
    check_text(args.log_project, "--log-project")
    device = str(resolve_device(args.device))
    request = TrainingRequest(preset=args.preset, params=args.params, config=args.config, profile=args.profile,
                              seed=args.seed, num_envs=args.envs, threads=args.threads, logger=args.logger,
                              log_project=args.log_project, recipe=args.recipe, train_items=tuple(args.set),
                              task_items=tuple(args.task))
    run_cfg = resolve_training(request, check_threads=check_threads)
    cfg, task = run_cfg.train, run_cfg.task
    for item in run_cfg.unchanged_task_items:
        print(f"jugglerl train: note: --task {item} changes nothing: the preset or recipe "
              f"{cfg.recipe!r} already has that value", file=sys.stderr)
    iterations, minutes = args.iterations, args.minutes
    if iterations is None and minutes is None:
        minutes = 10.0
    out = args.out or Path("runs") / f"{cfg.preset}-s{cfg.seed}"
    check_output_dir(out, "--out")
    command = "jugglerl " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv else None
    try:
        m = train(cfg, out, iterations=iterations, minutes=minutes, device=device, resume=args.resume,
                  force=args.force, progress=not args.no_progress, task=task, command=command)
    except TrainingDiverged as exc:
        print(f"jugglerl train: stopped: {exc}; last good checkpoint: {out / 'model_latest.pt'}",
              file=sys.stderr)
        return 1
    print(f"done: {m.get('iteration', 0)} iterations, {m.get('env_steps', 0) / 1e6:.1f} M env-steps, "
          f"{m.get('wall_s', 0) / 60:.1f} min, successful hits/episode {m.get('smoothed_successful_hits', 0):.1f}"
          f"\npolicy: {out / 'policy.pt'}")
    return 0
