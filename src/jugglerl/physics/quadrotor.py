"""Quadrotor rigid-body dynamics (paper Eq. 1-3), one semi-implicit Euler sub-step, rows layout.

Rotor speeds follow a first-order lag, integrated exactly over the sub-step:
Omega <- Omega_cmd + (Omega - Omega_cmd) exp(-dt / T_m). Forces f_j = k_f Omega_j^2 and drag torques
k_m Omega_j^2 use the exact mean of Omega_j(t)^2 over the sub-step (``mean_square_lag``), so the
thrust impulse of a sub-step equals that of the continuous first-order rotor (using the end-of-step
speed instead would make the rotors lead by about one sub-step: an effective T_m of ~22 ms instead
of 27 ms at dt = 5 ms, found by the SysID motor-step fit); velocity is updated before position
(semi-implicit/symplectic Euler), the attitude with the exact exponential map of the new rate.
Rows layout: (3, N) vectors, (4, N) quaternions/rotors, (9, N) row-major rotation matrices.
"""

from __future__ import annotations

import math

import torch

from jugglerl.params import QuadParams, SimParams
from jugglerl.physics.consts import Consts
from jugglerl.physics.rotations import integrate_quat_rows


def hover_rotor_speed(quad: QuadParams) -> float:
    """Rotor speed at which four rotors carry the weight, rad/s."""
    return math.sqrt(quad.mass * quad.gravity / (4.0 * quad.k_f))


def lag_coefficients(dt: float, time_constant: float) -> tuple[float, float, float]:
    """(decay, k1, k2) of the first-order rotor lag over one sub-step of ``dt`` s.

    With Omega(t) = c + b exp(-t / T) (c the command, b = Omega(0) - c): Omega(dt) = c + b * decay and
    mean over [0, dt] of Omega(t)^2 = c^2 + 2 c b k1 + b^2 k2.
    """
    decay = math.exp(-dt / time_constant)
    k1 = time_constant / dt * (1.0 - decay)
    k2 = time_constant / (2.0 * dt) * (1.0 - decay * decay)
    return decay, k1, k2


Lag = tuple[float, float, float] | tuple[torch.Tensor, torch.Tensor, torch.Tensor]
"""(decay, k1, k2) of :func:`lag_coefficients` / :func:`lag_coefficients_per_env`."""


def lag_coefficients_per_env(dt: float, time_constant: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`lag_coefficients` for a (N,) tensor of per-env time constants: three (N,) tensors."""
    decay = torch.exp(-dt / time_constant)
    k1 = time_constant * (1.0 / dt) * (1.0 - decay)
    k2 = time_constant * (0.5 / dt) * (1.0 - decay * decay)
    return decay, k1, k2


def step_lag(params: SimParams, time_constant: torch.Tensor | None) -> Lag:
    """The rotor-lag coefficients of one control step: from ``params`` (floats) when ``time_constant``
    is None, else per env ((N,) tensors, ``SimState.motor_time_constant``)."""
    if time_constant is None:
        return lag_coefficients(params.dt, params.quad.motor_time_constant)
    return lag_coefficients_per_env(params.dt, time_constant)


def mean_square_lag(rotor: torch.Tensor, rotor_cmd: torch.Tensor, k1: float | torch.Tensor,
                    k2: float | torch.Tensor) -> torch.Tensor:
    """Exact sub-step mean of Omega^2 for rotor speeds ``rotor`` at the start and command ``rotor_cmd``."""
    b = rotor - rotor_cmd
    return rotor_cmd * rotor_cmd + b * (rotor_cmd * (2.0 * k1) + b * k2)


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
    lag: Lag | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Advance the drone by one sub-step.

    pos, vel: (3, N) world; quat: (4, N); omega: (3, N) body; rotor, rotor_cmd: (4, N) rad/s;
    rot: (9, N) row-major rotation matrix of ``quat``; prods: (3, N) gyro products of ``omega``
    (from the rate controller); ``lag``: :func:`step_lag` (None: the nominal rotor lag).
    Returns (pos, quat, vel, omega, rotor).
    """
    dt = params.dt
    decay, k1, k2 = step_lag(params, None) if lag is None else lag
    acc = c.wrench(mean_square_lag(rotor, rotor_cmd, k1, k2))  # (4, N): T/m, tau/J
    rotor = torch.lerp(rotor_cmd, rotor, decay)
    vel = torch.addcmul(vel + c.gravity_dt, rot[2::3], acc[0], value=dt)  # rot[2::3]: body z in world
    pos = torch.add(pos, vel, alpha=dt)
    omega = torch.addcmul(torch.add(omega, acc[1:], alpha=dt), prods, c.gyro_inv_j, value=-dt)
    quat = integrate_quat_rows(quat, omega, dt, c.quat_mul)
    return pos, quat, vel, omega, rotor
