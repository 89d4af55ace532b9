"""Quadrotor rigid-body dynamics (paper Eq. 1-3), one semi-implicit Euler sub-step, rows layout.

Rotor speeds follow a first-order lag, integrated exactly over the sub-step:
Omega <- Omega_cmd + (Omega - Omega_cmd) exp(-dt / T_m). Forces f_j = k_f Omega_j^2 and drag torques
k_m Omega_j^2 come from the updated rotor speeds; velocity is updated before position
(semi-implicit/symplectic Euler), the attitude with the exact exponential map of the new rate.
Rows layout: (3, N) vectors, (4, N) quaternions/rotors, (9, N) row-major rotation matrices.
"""

from __future__ import annotations

import math

import torch

from jugglerl.params import QuadParams, SimParams
from jugglerl.physics.rate_controller import Consts
from jugglerl.physics.rotations import integrate_quat_rows


def hover_rotor_speed(quad: QuadParams) -> float:
    """Rotor speed at which four rotors carry the weight, rad/s."""
    return math.sqrt(quad.mass * quad.gravity / (4.0 * quad.k_f))


def rigid_body_rows(
    pos: torch.Tensor,
    quat: torch.Tensor,
    vel: torch.Tensor,
    omega: torch.Tensor,
    rotor: torch.Tensor,
    rotor_cmd: torch.Tensor,
    rot: torch.Tensor,
    prods: torch.Tensor,
    params: SimParams,
    c: Consts,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Advance the drone by one sub-step.

    pos, vel: (3, N) world; quat: (4, N); omega: (3, N) body; rotor, rotor_cmd: (4, N) rad/s;
    rot: (9, N) row-major rotation matrix of ``quat``; prods: (3, N) gyro products of ``omega``
    (from the rate controller). Returns (pos, quat, vel, omega, rotor).
    """
    dt = params.dt
    decay = math.exp(-dt / params.quad.motor_time_constant)
    rotor = torch.lerp(rotor_cmd, rotor, decay)
    acc = c.wrench(rotor * rotor)  # (4, N): T/m, tau/J
    vel = torch.addcmul(vel + c.gravity_dt, rot[2::3], acc[0], value=dt)  # rot[2::3]: body z in world
    pos = torch.add(pos, vel, alpha=dt)
    omega = torch.addcmul(torch.add(omega, acc[1:], alpha=dt), prods, c.gyro_inv_j, value=-dt)
    quat = integrate_quat_rows(quat, omega, dt, c.quat_mul)
    return pos, quat, vel, omega, rotor
