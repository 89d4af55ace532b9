"""Ball flight against closed-form solutions."""

from __future__ import annotations

import math

import torch

from jugglerl.params import BallParams, SimParams, drag_k
from jugglerl.physics import reset, step

from .helpers import F64, hover_command


def _fall(params: SimParams, seconds: float, z0: float = 100.0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Drop a ball from rest far from the drone; returns (t, z, v_z) per control step."""
    pos = torch.zeros(1, 3, dtype=F64)
    state = reset(params, pos, torch.tensor([[50.0, 0.0, z0]], dtype=F64))
    cmd = hover_command(params, 1)
    zs, vs = [], []
    steps = int(round(seconds / params.control_dt))
    for _ in range(steps):
        state, _ = step(state, cmd, params)
        zs.append(state.ball_pos[0, 2])
        vs.append(state.ball_vel[0, 2])
    t = torch.arange(1, steps + 1, dtype=F64) * params.control_dt
    return t, torch.stack(zs), torch.stack(vs)


def test_drag_free_fall_is_exact() -> None:
    p = SimParams(ball_drag=False)
    t, z, v = _fall(p, 2.0)
    g = p.quad.gravity
    assert torch.allclose(v, -g * t, atol=1e-10)
    assert torch.allclose(z, 100.0 - 0.5 * g * t**2, atol=1e-9)


def test_free_fall_with_drag_matches_tanh_solution() -> None:
    """v(t) = -v_t tanh(g t / v_t), z(t) = z0 - v_t^2 / g ln cosh(g t / v_t), v_t = sqrt(g / k)."""
    for ball in (BallParams(), BallParams(mass=0.005)):  # 47.2 g paper ball and the 5 g ball
        p = SimParams(ball=ball)
        g = p.quad.gravity
        v_t = math.sqrt(g / drag_k(ball.mass, ball.radius, ball.drag_coefficient, ball.air_density))
        t, z, v = _fall(p, 3.0)
        v_ref = -v_t * torch.tanh(g * t / v_t)
        z_ref = 100.0 - v_t**2 / g * torch.log(torch.cosh(g * t / v_t))
        # first-order in the drag term: measured 0.03 % (47 g) / 0.1 % (5 g) of the velocity and
        # 1-2 cm of a ~40 m fall after 3 s
        assert ((v - v_ref).abs() / v_ref.abs()).max() < 1.5e-3
        assert (z - z_ref).abs().max() < 1e-3 * (100.0 - float(z_ref[-1]))


def test_terminal_velocity() -> None:
    ball = BallParams(mass=0.005)  # v_t ~ 11.7 m/s, reached within a few seconds
    p = SimParams(ball=ball)
    v_t = math.sqrt(p.quad.gravity / drag_k(ball.mass, ball.radius))
    _, _, v = _fall(p, 8.0, z0=1000.0)
    assert abs(-float(v[-1]) - v_t) / v_t < 1e-4
    assert (v[1:] <= v[:-1] + 1e-12).all()  # monotone approach from above


def test_drag_constant_and_per_env_mass() -> None:
    assert abs(drag_k(0.0472, 0.02) - 7.7e-3) < 1e-4  # REFERENCE.md: 7.7e-3 /m
    assert abs(drag_k(0.005, 0.02) - 7.2e-2) < 1e-3
    p = SimParams()
    pos = torch.zeros(2, 3, dtype=F64)
    ball = torch.tensor([[50.0, 0.0, 100.0], [60.0, 0.0, 100.0]], dtype=F64)
    state = reset(p, pos, ball, ball_vel=torch.tensor([[0.0, 0.0, -10.0]] * 2, dtype=F64),
                  ball_mass=torch.tensor([0.0472, 0.005], dtype=F64))
    state, _ = step(state, hover_command(p, 2), p)
    dv = state.ball_vel[:, 2] + 10.0 + p.quad.gravity * p.control_dt  # drag part of the change
    assert dv[1] / dv[0] > 9.0  # ~ mass ratio 9.4
