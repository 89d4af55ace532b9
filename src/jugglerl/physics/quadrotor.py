"""Quadrotor rigid-body dynamics (paper Eq. 1-3), one semi-implicit Euler sub-step.

Rotor speeds follow a first-order lag, integrated exactly over the sub-step:
Omega <- Omega_cmd + (Omega - Omega_cmd) exp(-dt / T_m). Forces f_j = k_f Omega_j^2 and drag torques
k_m Omega_j^2 come from the updated rotor speeds; velocity is updated before position
(semi-implicit/symplectic Euler), the attitude with the exact exponential map of the new rate.
"""

from __future__ import annotations

import math

import torch

from jugglerl.params import QuadParams
from jugglerl.physics.rate_controller import ControlConstants
from jugglerl.physics.rotations import integrate_quat


def hover_rotor_speed(quad: QuadParams) -> float:
    """Rotor speed at which four rotors carry the weight, rad/s."""
    return math.sqrt(quad.mass * quad.gravity / (4.0 * quad.k_f))


def rigid_body_step(
    pos: torch.Tensor,
    quat: torch.Tensor,
    vel: torch.Tensor,
    omega: torch.Tensor,
    rotor_speed: torch.Tensor,
    rotor_cmd: torch.Tensor,
    rot: torch.Tensor,
    quad: QuadParams,
    c: ControlConstants,
    dt: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Advance the drone by dt.

    pos, vel: (N, 3) world; quat: (N, 4); omega: (N, 3) body; rotor_speed, rotor_cmd: (N, 4) rad/s;
    rot: (N, 3, 3) rotation matrix of ``quat`` (passed in to avoid recomputing it).
    Returns (pos, quat, vel, omega, rotor_speed).
    """
    decay = math.exp(-dt / quad.motor_time_constant)
    rotor_speed = rotor_cmd + (rotor_speed - rotor_cmd) * decay
    forces = quad.k_f * rotor_speed * rotor_speed
    wrench = forces @ c.alloc.T  # (N, 4): thrust, tau_x, tau_y, tau_z (k_m / k_f folded into alloc)
    acc = rot[:, :, 2] * (wrench[:, :1] / quad.mass)
    acc = acc - torch.tensor((0.0, 0.0, quad.gravity), dtype=acc.dtype, device=acc.device)
    vel = vel + acc * dt
    pos = pos + vel * dt
    j_omega = c.inertia * omega
    omega_dot = (wrench[:, 1:] - torch.linalg.cross(omega, j_omega, dim=-1)) / c.inertia
    omega = omega + omega_dot * dt
    quat = integrate_quat(quat, omega, dt)
    return pos, quat, vel, omega, rotor_speed
