"""The seven reward terms of the paper's Eq. 6 (+ optional apex-shaping and near-miss terms), each named.

``reward_terms`` returns a dict name -> (N,) tensor of *weighted* terms; the reward is their sum.
A weight of 0 removes a term (ablations).
"""

from __future__ import annotations

import torch

from jugglerl.physics.rotations import yaw_from_quat
from jugglerl.task.config import RewardWeights
from jugglerl.task.events import StepEvents


def reward_terms(
    w: RewardWeights,
    events: StepEvents,
    quad_pos: torch.Tensor,
    quat: torch.Tensor,
    ball_pos: torch.Tensor,
    action: torch.Tensor,
    prev_action: torch.Tensor,
    apex_window: tuple[float, float] | None = None,
) -> dict[str, torch.Tensor]:
    """Weighted reward terms.

    quad_pos, ball_pos: (N, 3) world; quat: (N, 4); action, prev_action: (N, 4) in [-1, 1];
    ``apex_window`` (the task's) is needed by r_apex_shaping only.
    """
    hit = events.rewarded_hit.to(quad_pos.dtype)
    d_xy = torch.linalg.vector_norm(ball_pos[:, :2] - quad_pos[:, :2], dim=-1)
    d_quad = torch.linalg.vector_norm(quad_pos[:, :2], dim=-1)
    eps = torch.linalg.vector_norm(action - prev_action, dim=-1)
    a_mid = (apex_window[0] + w.apex_shaping_at * (apex_window[1] - apex_window[0])
             if apex_window is not None else 0.0)
    if w.apex_shaping and apex_window is not None:
        err = (events.predicted_apex_z - a_mid).abs()
        shaping = w.apex_shaping * torch.exp(-err / w.apex_shaping_scale) * events.hit.to(quad_pos.dtype)
    else:
        shaping = torch.zeros_like(d_xy)
    if w.near_miss:
        near_miss = w.near_miss * torch.exp(-events.miss_distance / w.near_miss_scale) * events.miss.to(quad_pos.dtype)
    else:
        near_miss = torch.zeros_like(d_xy)
    return {
        "hit": w.hit * hit,
        "apex": w.apex * events.success.to(quad_pos.dtype),
        "rpos": w.rpos / (1.0 + d_xy.clamp_min(0.2)),
        "contact": w.contact * torch.exp(-5.0 * events.contact_radius) * hit,
        "xy": -w.xy * d_quad,
        "smooth": w.smooth * torch.exp(-eps),
        "spin": -w.spin * yaw_from_quat(quat).abs(),
        "apex_shaping": shaping,
        "near_miss": near_miss,
    }
