"""``jugglerl train``: PPO (rsl_rl) on the juggling task."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from jugglerl.commands import add_params_arg
from jugglerl.task.config import PRESETS
from jugglerl.training.config import PROFILES, RECIPES


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("train", help="train a juggling policy with PPO (rsl_rl)",
                       description="Train a juggling policy with PPO (rsl_rl OnPolicyRunner, asymmetric critic).")
    p.add_argument("--preset", default="real", choices=sorted(PRESETS), help="task preset (default: real)")
    add_params_arg(p)
    p.add_argument("--profile", default="cpu", choices=sorted(PROFILES),
                   help="hyper-parameter profile: cpu (64x64, 2-core laptop) or gpu (3x256, reference)")
    p.add_argument("--envs", type=int, default=None, help="parallel envs (default: profile's, 4096)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--minutes", type=float, default=None, help="wall-clock budget in minutes")
    g.add_argument("--iterations", type=int, default=None, help="PPO iterations")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N (default cpu)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default 2)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<preset>-s<seed>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from model_latest.pt")
    p.add_argument("--force", action="store_true", help="overwrite an existing run in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a TrainConfig field, e.g. --set entropy_coef=0.01 --set hidden_dims=128,128 "
                        "(repeatable; see jugglerl/training/config.py)")
    p.add_argument("--task", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a task field for training, dotted for nested ones, e.g. --task rewards.xy=0 "
                        "(ablation) --task dr.ball_xy=-0.1,0.1 --task episode_length=250 (repeatable; applied "
                        "after the --recipe's; saved in config.yaml; pass the same ones again with --resume)")
    p.add_argument("--recipe", default=None, choices=sorted(RECIPES),
                   help="training recipe (default adaptive): paper = the preset exactly as the paper defines "
                        "it; wide-release = ball release x, y U[+-0.12] m; adaptive = wide-release + bounce-memory "
                        "observation + apex-shaping reward (docs/training.md)")
    return p


def run(args: argparse.Namespace) -> int:
    from jugglerl.devices import resolve_device
    from jugglerl.overrides import parse_fields
    from jugglerl.registry import make_task
    from jugglerl.training.config import TrainConfig
    from jugglerl.training.runner import TrainingDiverged
    from jugglerl.training.train import train

    device = str(resolve_device(args.device))
    overrides: dict = {"preset": args.preset, "seed": args.seed}
    if args.envs is not None:
        overrides["num_envs"] = args.envs
    if args.threads is not None:
        overrides["threads"] = args.threads
    overrides.update(parse_fields(TrainConfig, args.set, "--set"))
    if args.recipe is not None:
        overrides["recipe"] = args.recipe
    if args.task:
        base = overrides.get("task_overrides", TrainConfig.from_profile(args.profile).task_overrides)
        overrides["task_overrides"] = (*base, *args.task)
    cfg = TrainConfig.from_profile(args.profile, **overrides)
    # preset, then the parameter file; train() then applies cfg.task_overrides (the training defaults,
    # then --task); the result is saved in the run's config.yaml and policy.pt
    task = make_task(args.preset, args.params)
    iterations, minutes = args.iterations, args.minutes
    if iterations is None and minutes is None:
        minutes = 10.0
    out = args.out or Path("runs") / f"{args.preset}-s{args.seed}"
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
