"""The one termination rule set: which envs end their episode, and why (JuggleEnv and the twin use it).

Causes, each (N,) bool:

* ``ball_dropped``: ball centre below ``ball_z_bounds[0]``.
* ``ball_out``: ball above ``ball_z_bounds[1]`` or |x| or |y| beyond ``ball_xy_bound``.
* ``drone_out``: drone outside ``quad_z_bounds`` or |x| or |y| beyond ``quad_xy_bound``.
* ``wrong_hit``: a contact before the ball passed an apex (only if ``wrong_hit_terminates`` and the
  step's events are given).
* ``non_finite``: any drone or ball position, velocity, attitude or rate is NaN/inf.

``time_out`` (truncation at ``episode_length``) is not a failure and is reported separately.
"""

from __future__ import annotations

import torch

from jugglerl.physics.state import SimState
from jugglerl.task.config import TaskConfig
from jugglerl.task.events import StepEvents

TERMINATION_CAUSES = ("ball_dropped", "ball_out", "drone_out", "wrong_hit", "non_finite")
"""Named termination causes, in priority order; ``time_out`` (truncation) is reported separately."""


def termination_causes(cfg: TaskConfig, s: SimState, events: StepEvents | None = None) -> dict[str, torch.Tensor]:
    """cause -> (N,) bool for state ``s`` after a step (see the module docstring).

    Without ``events`` (the twin, which counts wrong hits instead) ``wrong_hit`` is all False.
    """
    qz_lo, qz_hi = cfg.quad_z_bounds
    bz_lo, bz_hi = cfg.ball_z_bounds
    finite = torch.isfinite(s.pos).all(-1) & torch.isfinite(s.ball_pos).all(-1) \
        & torch.isfinite(s.vel).all(-1) & torch.isfinite(s.quat).all(-1) & torch.isfinite(s.omega).all(-1)
    no = torch.zeros_like(finite)
    wrong = events.wrong_hit if events is not None and cfg.wrong_hit_terminates else no
    return {
        "ball_dropped": s.ball_pos[:, 2] < bz_lo,
        "ball_out": (s.ball_pos[:, 2] > bz_hi) | (s.ball_pos[:, :2].abs() > cfg.ball_xy_bound).any(-1),
        "drone_out": (s.pos[:, 2] < qz_lo) | (s.pos[:, 2] > qz_hi) | (s.pos[:, :2].abs() > cfg.quad_xy_bound).any(-1),
        "wrong_hit": wrong,
        "non_finite": ~finite,
    }


def first_cause(causes: dict[str, torch.Tensor], row: int = 0) -> str | None:
    """The first cause (in TERMINATION_CAUSES order) that holds for env ``row``, or None."""
    for name in TERMINATION_CAUSES:
        if name in causes and bool(causes[name][row]):
            return name
    return None
