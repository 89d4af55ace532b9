"""Ball flight: gravity plus quadratic drag a = g - k |v| v with k = rho C_d A / (2 m), rows layout.

The position update uses p += v dt + a dt^2 / 2 with the acceleration at the start of the sub-step,
which is exact for drag-free flight (so bounce heights are not biased by the integrator) and
first-order accurate in the drag term (tests/physics/test_ball.py checks it against the closed-form
v(t) = -v_t tanh(g t / v_t)). Vectors in either layout of :mod:`jugglerl.physics.vec`.
"""

from __future__ import annotations

import math

import torch

from jugglerl.params import BallParams
from jugglerl.physics.vec import Vec


def ball_drag_k(ball: BallParams, ball_mass: torch.Tensor) -> torch.Tensor:
    """(N,) per-env ball mass -> (N,) drag constant k = rho C_d pi r^2 / (2 m) in 1/m."""
    area = math.pi * ball.radius**2
    return (0.5 * ball.air_density * ball.drag_coefficient * area) / ball_mass


def ball_step_rows(pos: Vec, vel: Vec, k: torch.Tensor | None, gravity: Vec, dt: float) -> tuple[Vec, Vec]:
    """Advance the ball by dt.

    pos, vel: (3, N) world; k: (N,) drag constant or None (no drag); gravity: (0, 0, -g) (:attr:`Consts.gravity`).
    Returns (pos, vel), (3, N) each.
    """
    if k is None:
        acc = gravity
    else:
        speed = torch.linalg.vecdot(vel, vel, dim=0).sqrt()
        acc = torch.addcmul(gravity, vel, k * speed, value=-1.0)
    pos = torch.add(pos, vel, alpha=dt).add_(acc, alpha=0.5 * dt * dt)
    vel = torch.add(vel, acc, alpha=dt)
    return pos, vel
