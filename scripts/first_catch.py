"""What happens at the first catch: for every episode lost in the first seconds, did the ball touch the racket?

    PYTHONPATH=src python scripts/first_catch.py [--checkpoint default] [--preset paper-sim] [--release-height 2.0]
        [--episodes 100] [--seconds 3] [--seed 0]

Runs the deterministic policy for ``--seconds`` from the preset's reset distribution (release height
fixed) and prints, per lost episode: the ball's start offset from the drone and drop height, when and
why it ended, its first contact (step, radius from the racket centre, height, whether it counted as a
hit), the drone's tilt at that contact, the first apex after it, and the closest horizontal distance
between ball and drone while the ball was within 15 cm of the drone's height (how near a miss was).
"""

from __future__ import annotations

import argparse
import math
import statistics
from dataclasses import replace

import torch

from jugglerl.controllers import task_for_controller
from jugglerl.registry import ControllerOptions, make_controller, make_task
from jugglerl.task.env import JuggleEnv
from jugglerl.task.interface import obs_part


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default="default")
    p.add_argument("--preset", default="paper-sim")
    p.add_argument("--release-height", type=float, default=2.0)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(1)
    n = args.episodes
    task = make_task(args.preset, None, args.release_height, None, None)
    ctl, name = make_controller("policy", task, n, "cpu", ControllerOptions(checkpoint=args.checkpoint))
    steps = int(round(args.seconds / task.control_dt))
    task = replace(task_for_controller(ctl, task), episode_length=steps)
    env = JuggleEnv(task, n, seed=args.seed)
    obs, _ = env.observations()
    rel0 = obs_part(obs, "rel_pos").clone()
    nan = torch.full((n,), math.nan)
    first = torch.full((n,), -1)
    radius, height, tilt, apex = nan.clone(), nan.clone(), nan.clone(), nan.clone()
    counted = torch.zeros(n, dtype=torch.bool)
    closest = torch.full((n,), math.inf)
    alive = torch.ones(n, dtype=torch.bool)
    end, cause = [-1] * n, ["time_out"] * n
    for t in range(steps):
        r = env.step(ctl.act(obs))
        obs, s, ev = r.obs, r.final_state, r.events
        d_xy = (s.ball_pos[:, :2] - s.pos[:, :2]).norm(dim=1)
        near = (s.ball_pos[:, 2] - s.pos[:, 2]).abs() < 0.15
        closest = torch.where(alive & near, torch.minimum(closest, d_xy), closest)
        new = alive & ev.contact & (first < 0)
        first = torch.where(new, t, first)
        radius = torch.where(new, ev.contact_radius, radius)
        height = torch.where(new, ev.contact_z, height)
        counted |= new & ev.hit
        q = s.quat  # (w, x, y, z): body z-axis' world z = 1 - 2 (x^2 + y^2)
        cos_tilt = (1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)).clamp(-1.0, 1.0)
        tilt = torch.where(new, torch.rad2deg(torch.acos(cos_tilt)), tilt)
        apex = torch.where(alive & ev.apex & (first >= 0) & apex.isnan(), ev.apex_z, apex)
        for i in torch.nonzero(alive & r.done & ~r.truncated).flatten().tolist():
            end[i] = t
            cause[i] = next(c for c, m in r.causes.items() if bool(m[i]))
        alive &= ~r.done
    lost = [i for i in range(n) if cause[i] != "time_out"]
    print(f"{name}, {args.preset}, release {args.release_height} m: {len(lost)} of {n} episodes lost in "
          f"{args.seconds} s")
    for i in lost:
        touched = (f"first contact at step {int(first[i])}: r {float(radius[i]):.3f} m, z {float(height[i]):.2f} m, "
                   f"hit {bool(counted[i])}, tilt {float(tilt[i]):.1f} deg, next apex {float(apex[i]):.2f} m"
                   if first[i] >= 0 else "no contact")
        print(f"  env {i:3d}: offset {float(rel0[i, :2].norm()):.3f} m, drop {float(rel0[i, 2]):.2f} m, ended step "
              f"{end[i]} ({cause[i]}); {touched}; closest {float(closest[i]):.3f} m")
    kept = [i for i in range(n) if cause[i] == "time_out" and first[i] >= 0]
    if kept:
        print(f"kept episodes ({len(kept)}): median first-contact radius "
              f"{statistics.median(float(radius[i]) for i in kept):.3f} m, tilt "
              f"{statistics.median(float(tilt[i]) for i in kept):.1f} deg, next apex "
              f"{statistics.median(float(apex[i]) for i in kept if not math.isnan(float(apex[i]))):.2f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
