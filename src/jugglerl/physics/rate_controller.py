"""Body-rate PID and mixer: CTBR command -> rotor-speed commands.

The PID runs once per physics sub-step (200 Hz by default), like a PX4 rate loop:

    e      = omega_cmd - omega
    I     <- clamp(I + e dt, +-integral_limit)                       (anti-windup)
    w_f   <- alpha omega + (1 - alpha) w_f                           (rate low-pass)
    acc    = kp e + ki I - kd (w_f_new - w_f_old) / dt               (derivative on measurement)
    tau    = J acc + omega x (J omega)                               (gyroscopic feed-forward)

The mixer inverts the X-layout allocation and keeps priorities when a rotor saturates:
collective thrust first, then roll/pitch torque (scaled down uniformly), then yaw torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import torch

from jugglerl.params import QuadParams, RateControllerParams

ROTOR_ANGLES_DEG = (45.0, 135.0, 225.0, 315.0)
"""Rotor azimuths in the body frame (X layout); rotor j sits at arm * (cos, sin, 0)."""
ROTOR_SPIN = (1.0, -1.0, 1.0, -1.0)
"""Sign of each rotor's drag torque about body z (diagonal rotors spin the same way)."""


def allocation_matrix(quad: QuadParams) -> torch.Tensor:
    """(4, 4) float64 matrix A with [T, tau_x, tau_y, tau_z] = A @ f for rotor forces f (N)."""
    rows = [[1.0] * 4, [], [], []]
    ratio = quad.k_m / quad.k_f
    for ang, spin in zip(ROTOR_ANGLES_DEG, ROTOR_SPIN, strict=True):
        x = quad.arm_length * math.cos(math.radians(ang))
        y = quad.arm_length * math.sin(math.radians(ang))
        rows[1].append(y)
        rows[2].append(-x)
        rows[3].append(spin * ratio)
    return torch.tensor(rows, dtype=torch.float64)


@dataclass(frozen=True)
class ControlConstants:
    """Tensors derived from the parameters once per (device, dtype)."""

    alloc: torch.Tensor  # (4, 4)
    alloc_inv: torch.Tensor  # (4, 4)
    inertia: torch.Tensor  # (3,)
    kp: torch.Tensor  # (3,)
    ki: torch.Tensor  # (3,)
    kd: torch.Tensor  # (3,)


@lru_cache(maxsize=64)
def control_constants(
    quad: QuadParams, ctrl: RateControllerParams, device: torch.device, dtype: torch.dtype
) -> ControlConstants:
    a = allocation_matrix(quad)
    return ControlConstants(
        alloc=a.to(device=device, dtype=dtype),
        alloc_inv=torch.linalg.inv(a).to(device=device, dtype=dtype),
        inertia=torch.tensor(quad.inertia, device=device, dtype=dtype),
        kp=torch.tensor(ctrl.kp, device=device, dtype=dtype),
        ki=torch.tensor(ctrl.ki, device=device, dtype=dtype),
        kd=torch.tensor(ctrl.kd, device=device, dtype=dtype),
    )


def rate_pid(
    omega_cmd: torch.Tensor,
    omega: torch.Tensor,
    integral: torch.Tensor,
    filtered: torch.Tensor,
    ctrl: RateControllerParams,
    c: ControlConstants,
    dt: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One PID update. All (N, 3) body-frame, rad/s. Returns (torque N m, new integral, new filtered)."""
    err = omega_cmd - omega
    integral = (integral + err * dt).clamp(-ctrl.integral_limit, ctrl.integral_limit)
    new_filtered = ctrl.rate_filter_alpha * omega + (1.0 - ctrl.rate_filter_alpha) * filtered
    acc = c.kp * err + c.ki * integral - c.kd * (new_filtered - filtered) / dt
    j_omega = c.inertia * omega
    torque = c.inertia * acc + torch.linalg.cross(omega, j_omega, dim=-1)
    return torque, integral, new_filtered


def _max_scale(base: torch.Tensor, delta: torch.Tensor, f_max: float) -> torch.Tensor:
    """Largest s in [0, 1] per row with 0 <= base + s * delta <= f_max for all 4 rotors. (N, 4) -> (N, 1)."""
    big = torch.full_like(base, 1e9)
    up = torch.where(delta > 0, (f_max - base) / delta.clamp_min(1e-12), big)
    down = torch.where(delta < 0, base / (-delta).clamp_min(1e-12), big)
    return torch.minimum(up, down).amin(dim=-1, keepdim=True).clamp(0.0, 1.0)


def mix(thrust: torch.Tensor, torque: torch.Tensor, quad: QuadParams, c: ControlConstants) -> torch.Tensor:
    """Collective thrust (N,) and body torque (N, 3) -> rotor forces (N, 4) in [0, f_max].

    Priority when saturated: the collective thrust is kept (if it is feasible at all), the roll/pitch
    torque is scaled down uniformly to fit, then the yaw torque gets what headroom is left.
    """
    f_max = quad.f_max
    t = thrust.clamp(0.0, 4.0 * f_max)
    zeros = torch.zeros_like(t)
    base = (t / 4.0).unsqueeze(-1).expand(-1, 4)
    rp = torch.stack((zeros, torque[:, 0], torque[:, 1], zeros), dim=-1) @ c.alloc_inv.T
    yaw = torch.stack((zeros, zeros, zeros, torque[:, 2]), dim=-1) @ c.alloc_inv.T
    base = base + _max_scale(base, rp, f_max) * rp
    forces = base + _max_scale(base, yaw, f_max) * yaw
    return forces.clamp(0.0, f_max)


def rotor_speed_command(forces: torch.Tensor, quad: QuadParams) -> torch.Tensor:
    """Rotor forces (N, 4) -> commanded rotor speeds (N, 4), rad/s."""
    return torch.sqrt(forces.clamp_min(0.0) / quad.k_f)
