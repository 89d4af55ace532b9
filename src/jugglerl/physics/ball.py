"""Ball flight: gravity plus quadratic drag a = g - k |v| v with k = rho C_d A / (2 m).

The position update uses p += v dt + a dt^2 / 2 with the acceleration at the start of the sub-step,
which is exact for drag-free flight (so bounce heights are not biased by the integrator) and
first-order accurate in the drag term.
"""

from __future__ import annotations

import math

import torch

from jugglerl.params import BallParams


def ball_drag_k(ball: BallParams, ball_mass: torch.Tensor) -> torch.Tensor:
    """(N,) per-env ball mass -> (N, 1) drag constant k in 1/m."""
    area = math.pi * ball.radius**2
    return (0.5 * ball.air_density * ball.drag_coefficient * area / ball_mass).unsqueeze(-1)


def ball_step(
    pos: torch.Tensor, vel: torch.Tensor, k: torch.Tensor | None, gravity: float, dt: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advance the ball by dt. pos, vel: (N, 3) world; k: (N, 1) drag constant or None (no drag)."""
    acc = torch.zeros_like(vel)
    acc[:, 2] = -gravity
    if k is not None:
        acc = acc - k * torch.linalg.vector_norm(vel, dim=-1, keepdim=True) * vel
    pos = pos + vel * dt + (0.5 * dt * dt) * acc
    vel = vel + acc * dt
    return pos, vel
