"""``jugglerl eval``: the paper's metric for a controller (successful hits in 60 s episodes).

``--controller policy`` (default) runs a trained policy; ``--controller mbpp`` the model-based
baseline (``jugglerl.baseline``) through the same loop."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from jugglerl.commands import add_policy_args


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("eval", help="evaluate a policy or MBPP with the paper's metric",
                       description="Successful hits per episode (mean/std/min/max), survival, apex error, "
                                   "contact radius; deterministic policy (mean action) or the MBPP baseline.")
    add_policy_args(p)
    add_controller_args(p)
    p.add_argument("--episodes", type=int, default=100, help="episodes (default 100)")
    p.add_argument("--seconds", type=float, default=60.0, help="episode length in seconds (default 60)")
    p.add_argument("--release-height", type=float, default=None,
                   help="fixed ball release height in m (turns off release-height randomisation)")
    p.add_argument("--restitution", type=float, default=None,
                   help="fixed sweet-spot restitution (turns off restitution randomisation)")
    p.add_argument("--ball-mass", type=float, default=None, help="ball mass in kg (e.g. 0.005)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--json", type=Path, default=None, help="write the result as JSON here")
    p.add_argument("--by-start", action="store_true",
                   help="also print lost episodes by release condition (ball offset from the drone, drop height)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    return p


def add_controller_args(p: argparse.ArgumentParser) -> None:
    """--controller and the MBPP options (shared by eval and compare)."""
    p.add_argument("--controller", default="policy", choices=("policy", "mbpp"),
                   help="policy (trained, --checkpoint) or mbpp (model-based baseline); default policy")
    p.add_argument("--mbpp-open-loop", action="store_true",
                   help="MBPP: plan each hit once and follow it (no replanning; the paper's variant)")
    p.add_argument("--mocap-sigma", type=float, default=1e-3,
                   help="MBPP: std of the simulated mocap noise on the ball position, m (default 0.001)")


def build_controller(args: argparse.Namespace, task, num_envs: int, device, preset: str | None = None):
    """The controller named by ``args.controller`` for ``num_envs`` envs of ``task``.

    Returns (controller, description) where description names the checkpoint or the MBPP variant.
    """
    if args.controller == "mbpp":
        from jugglerl.baseline import MBPPConfig, MBPPController

        cfg = MBPPConfig(replan=not args.mbpp_open_loop, mocap_sigma=args.mocap_sigma, seed=args.seed)
        name = "mbpp (open loop)" if args.mbpp_open_loop else "mbpp"
        return MBPPController(task, num_envs, cfg, device=device), name
    from jugglerl.training.checkpoints import load_policy

    policy = load_policy(args.checkpoint, preset=preset or args.preset, device=device)
    return policy, policy.meta.get("path")


def build_task(preset: str, release_height: float | None = None, restitution: float | None = None,
               ball_mass: float | None = None, params: Path | None = None):
    """Preset (physics from the ``params`` file if given) with the eval overrides applied (fixed values
    switch the matching randomisation off)."""
    from jugglerl.commands import task_from_args
    from jugglerl.params import BallParams, RacketParams

    task = task_from_args(preset, params)
    dr, sim = task.dr, task.sim
    if release_height is not None:
        if not task.ball_z_bounds[0] < release_height < task.ball_z_bounds[1]:
            raise ValueError(f"--release-height must be inside the ball workspace {task.ball_z_bounds} m")
        task = replace(task, release_height=release_height)
        dr = replace(dr, ball_z=())
    if restitution is not None:
        racket = RacketParams(**{**sim.racket.__dict__, "e_sweet": restitution})
        sim = replace(sim, racket=racket)
        dr = replace(dr, restitution=())
    if ball_mass is not None:
        sim = replace(sim, ball=BallParams(**{**sim.ball.__dict__, "mass": ball_mass}))
        dr = replace(dr, ball_mass=())
    return replace(task, sim=sim, dr=dr)


def run(args: argparse.Namespace) -> int:
    import torch

    from jugglerl.devices import ENV_BYTES, check_memory, resolve_device
    from jugglerl.evaluation.evaluate import evaluate, format_result, losses_by_start

    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1 (got {args.threads})")
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    check_memory(args.episodes, ENV_BYTES, device, "--episodes")  # before any controller allocates them
    task = build_task(args.preset, args.release_height, args.restitution, args.ball_mass, args.params)
    controller, name = build_controller(args, task, args.episodes, device)
    result = evaluate(controller, task, episodes=args.episodes, seconds=args.seconds, seed=args.seed,
                      device=device, progress=True)
    print(f"controller: {name}")
    print(format_result(result))
    if args.by_start:
        print("lost episodes by release condition (offset = ball-drone horizontal distance, drop = ball above drone):")
        for off, drop, lost, n in losses_by_start(result):
            print(f"  offset {off:>10}  drop {drop:>10}: lost {lost:3d} / {n:3d}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        out = result.to_dict()
        out["controller"] = args.controller
        out["checkpoint"] = name if args.controller == "policy" else None
        args.json.write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return 0
