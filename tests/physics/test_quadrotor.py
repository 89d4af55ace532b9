"""Drone dynamics: hover equilibrium, rate-loop step response, mixer priorities."""

from __future__ import annotations

import math

import pytest
import torch

from jugglerl.params import QuadParams, SimParams
from jugglerl.physics import reset, step
from jugglerl.physics.consts import allocation_matrix, consts
from jugglerl.physics.quadrotor import hover_rotor_speed
from jugglerl.physics.rate_controller import rate_control_rows, thrust_split

from .helpers import F64, hover_command, mix, run


def test_hover_holds_altitude_for_5_s() -> None:
    p = SimParams()
    pos = torch.tensor([[0.0, 0.0, 1.0], [0.3, -0.2, 2.0]], dtype=F64)
    far_ball = pos + torch.tensor([10.0, 0.0, 0.0], dtype=F64)  # never touches the racket
    state = reset(p, pos, far_ball)
    assert torch.allclose(state.rotor_speed, torch.full_like(state.rotor_speed, hover_rotor_speed(p.quad)))
    thrust = p.quad.k_f * (state.rotor_speed**2).sum(1)
    assert torch.allclose(thrust, torch.full_like(thrust, p.quad.mass * p.quad.gravity), rtol=1e-12)
    final, _ = run(state, hover_command(p, 2), p, steps=250)  # 5 s
    assert (final.pos - pos).abs().max() < 1e-3
    assert final.vel.abs().max() < 1e-6
    assert final.omega.abs().max() < 1e-9


def _rate_step(axis: int, seconds: float = 1.0) -> torch.Tensor:
    """Body-rate response (per physics sub-step) to a 1 rad/s step on ``axis`` from hover."""
    p = SimParams(control_dt=0.005)  # one sub-step per call: sample every 5 ms
    pos = torch.tensor([[0.0, 0.0, 5.0]], dtype=F64)
    state = reset(p, pos, pos + torch.tensor([10.0, 0.0, 0.0], dtype=F64))
    cmd = hover_command(p, 1)
    cmd[0, 1 + axis] = 1.0
    out = []
    for _ in range(int(round(seconds / p.dt))):
        state, _ = step(state, cmd, p)
        out.append(state.omega[0, axis])
    return torch.stack(out)


@pytest.mark.parametrize("axis", [0, 1])
def test_roll_pitch_rate_step_spec(axis: int) -> None:
    """1 rad/s step: 90 % within 80 ms, <= 15 % overshoot, within 2 % after 0.5 s."""
    w = _rate_step(axis)
    t = torch.arange(1, len(w) + 1, dtype=F64) * 0.005
    t90 = t[torch.nonzero(w >= 0.9)[0, 0]]
    assert t90 <= 0.080 + 1e-9, f"90 % reached after {t90 * 1000:.0f} ms"
    assert w.max() - 1.0 <= 0.15, f"overshoot {(w.max() - 1) * 100:.1f} %"
    assert (w[t >= 0.5] - 1.0).abs().max() <= 0.02


def test_yaw_rate_step_converges() -> None:
    w = _rate_step(2, seconds=1.5)
    assert w.max() <= 1.15
    assert abs(float(w[-1]) - 1.0) < 0.02


def test_mixer_saturation_keeps_collective_thrust() -> None:
    p = SimParams()
    f_max = p.quad.f_max
    thrust = torch.tensor([10.0, 10.0, 20.0, 36.0, 2.0], dtype=F64)
    torque = torch.tensor(
        [[50.0, 0.0, 0.0], [-3.0, 7.0, 0.0], [0.0, 0.0, 40.0], [2.0, 2.0, 2.0], [1.0, -1.0, 0.5]], dtype=F64
    )
    forces = mix(thrust, torque, p)
    assert (forces >= -1e-12).all() and (forces <= f_max + 1e-12).all()
    assert torch.allclose(forces.sum(1), thrust, rtol=1e-12, atol=1e-12)
    # the huge roll demand gets the largest roll torque that fits, in the demanded direction
    wrench = forces @ allocation_matrix(p.quad).T
    assert wrench[0, 1] > 0 and wrench[1, 1] < 0 and wrench[1, 2] > 0
    assert forces[0].min() < 1e-9 or forces[0].max() > f_max - 1e-9  # some rotor saturated


def test_mixer_passes_feasible_torque_unchanged() -> None:
    p = SimParams()
    thrust = torch.tensor([10.7], dtype=F64)
    torque = torch.tensor([[0.02, -0.03, 0.005]], dtype=F64)
    wrench = mix(thrust, torque, p) @ allocation_matrix(p.quad).T
    assert torch.allclose(wrench[0], torch.tensor([10.7, 0.02, -0.03, 0.005], dtype=F64), atol=1e-12)


def test_mixer_priority_roll_pitch_before_yaw() -> None:
    """Feasible roll/pitch with a huge yaw demand: roll/pitch and thrust kept, yaw clipped."""
    p = SimParams()
    thrust = torch.tensor([10.7], dtype=F64)
    torque = torch.tensor([[0.1, 0.05, 5.0]], dtype=F64)
    wrench = mix(thrust, torque, p) @ allocation_matrix(p.quad).T
    assert torch.allclose(wrench[0, :3], torch.tensor([10.7, 0.1, 0.05], dtype=F64), atol=1e-12)
    assert 0 < wrench[0, 3] < 5.0


def test_infeasible_thrust_is_clipped_to_the_airframe_limit() -> None:
    p = SimParams()
    forces = mix(torch.tensor([100.0, -5.0], dtype=F64), torch.zeros(2, 3, dtype=F64), p)
    assert torch.allclose(forces[0], torch.full((4,), p.quad.f_max, dtype=F64))
    assert torch.allclose(forces[1], torch.zeros(4, dtype=F64))


def test_rate_controller_commands_keep_thrust_under_saturation() -> None:
    """Through the simulator's own controller: a 100 rad/s roll demand still commands m g in total."""
    p = SimParams()
    c = consts(p, torch.device("cpu"), F64)
    n = 3
    thrust = torch.full((n,), p.quad.mass * p.quad.gravity, dtype=F64)
    base, headroom = thrust_split(thrust, p.quad)
    rates = torch.tensor([[100.0, -100.0, 0.0], [0.0, 0.0, 0.0], [0.0, 50.0, -50.0]], dtype=F64)
    zeros = torch.zeros(3, n, dtype=F64)
    rotor_cmd, *_ = rate_control_rows(rates, zeros, zeros, zeros, base, headroom, p, c)
    total = p.quad.k_f * (rotor_cmd**2).sum(0)
    assert torch.allclose(total, thrust, rtol=1e-9)
    assert (rotor_cmd <= p.quad.omega_max * (1 + 1e-12)).all()


def test_first_order_rotor_lag() -> None:
    """Rotor speeds approach the command with time constant T_m (exact exponential per sub-step)."""
    p = SimParams(quad=QuadParams(gravity=0.0), control_dt=0.005)
    state = reset(p, torch.zeros(1, 3, dtype=F64), torch.full((1, 3), 10.0, dtype=F64))
    cmd = torch.tensor([[4 * 2.0, 0.0, 0.0, 0.0]], dtype=F64)  # 2 N per rotor from rest
    target = math.sqrt(2.0 / p.quad.k_f)
    for k in range(1, 11):
        state, _ = step(state, cmd, p)
        expected = target * (1 - math.exp(-k * p.dt / p.quad.motor_time_constant))
        assert torch.allclose(state.rotor_speed, torch.full((1, 4), expected, dtype=F64), rtol=1e-9)


def test_thrust_impulse_matches_the_continuous_rotor_lag() -> None:
    """Climb velocity after a thrust step from rest (no gravity) equals the closed-form integral of
    k_f * Omega(t)^2 / m for Omega(t) = W (1 - exp(-t / T_m)), at the default 5 ms sub-step."""
    p = SimParams(quad=QuadParams(gravity=0.0))
    state = reset(p, torch.zeros(1, 3, dtype=F64), torch.full((1, 3), 10.0, dtype=F64))
    cmd = torch.tensor([[4 * 2.0, 0.0, 0.0, 0.0]], dtype=F64)  # 2 N per rotor from rest
    tau, m, w2 = p.quad.motor_time_constant, p.quad.mass, 2.0 / p.quad.k_f
    for k in range(1, 6):  # 5 control steps = 20 sub-steps = 0.1 s
        state, _ = step(state, cmd, p)
        t = k * p.control_dt
        # integral of (1 - e^{-s/T})^2 ds from 0 to t
        integral = t - 2 * tau * (1 - math.exp(-t / tau)) + tau / 2 * (1 - math.exp(-2 * t / tau))
        expected = 4 * p.quad.k_f * w2 * integral / m
        assert state.vel[0, 2].item() == pytest.approx(expected, rel=1e-9)
