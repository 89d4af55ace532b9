"""Quaternion helpers. Quaternions are (w, x, y, z), body to world.

(N, 4) helpers for the task and tests (``quat_to_matrix``, ``yaw_from_quat``, ``quat_from_euler``) and
the simulator's attitude equations on vectors of either layout (:mod:`jugglerl.physics.vec`):
``quat_rows_to_matrix`` and ``integrate_quat_rows``, the only attitude update of the simulator.
"""

from __future__ import annotations

import torch

from jugglerl.physics.linmap import LinearMap
from jugglerl.physics.vec import Vec, outer


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(N, 4) unit quaternions -> (N, 3, 3) rotation matrices R (v_world = R v_body)."""
    w, x, y, z = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    r = torch.stack(
        (
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ),
        dim=-1,
    )
    return r.view(*q.shape[:-1], 3, 3)


def yaw_from_quat(q: torch.Tensor) -> torch.Tensor:
    """(N, 4) -> (N,) yaw angle psi (ZYX Euler), rad in (-pi, pi]."""
    w, x, y, z = q.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_from_euler(roll: torch.Tensor, pitch: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """ZYX Euler angles (N,) each -> (N, 4) quaternion."""
    cr, sr = torch.cos(roll / 2), torch.sin(roll / 2)
    cp, sp = torch.cos(pitch / 2), torch.sin(pitch / 2)
    cy, sy = torch.cos(yaw / 2), torch.sin(yaw / 2)
    return torch.stack(
        (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ),
        dim=-1,
    )


# ---- the simulator's vectors ((4, N) quaternions, (3, N) rates, (9, N) matrices; either layout) ---


def quat_rows_to_matrix(q: Vec, from_outer: LinearMap) -> Vec:
    """(4, N) unit quaternions -> (9, N) row-major rotation matrices (entry 3 i + j is R_ij).

    ``from_outer`` is the (9, 16) constant :attr:`Consts.quat_from_outer`: every entry of R is a
    quadratic form of q, so R = B (q q^T) flattened (two ops for the whole batch in rows layout).
    """
    return from_outer(outer(q))


def quat_pure_product_matrix() -> torch.Tensor:
    """(12, 4) float64 E with q x (0, v) = sum_k v_k E_k q, E_k = E[4 k : 4 k + 4] (Hamilton product)."""
    e = torch.zeros(3, 4, 4, dtype=torch.float64)
    # q x (0, v) = (-q_v . v, q_w v + q_v x v); column k of that linear map in v is E_k q
    for k, rows in enumerate((((1, -1), (0, 1), (3, 1), (2, -1)),
                              ((2, -1), (3, -1), (0, 1), (1, 1)),
                              ((3, -1), (2, 1), (1, -1), (0, 1)))):
        for out, (src, sign) in enumerate(rows):
            e[k, out, src] = sign
    return e.reshape(12, 4)


def integrate_quat_rows(q: Vec, omega: Vec, dt: float, mul: LinearMap) -> Vec:
    """Exact exponential-map update q <- q x (cos(|w| dt/2), sin(|w| dt/2) w/|w|), then renormalise.

    q: (4, N); omega: (3, N) body rates, rad/s; mul: :attr:`Consts.quat_mul` (see
    :func:`quat_pure_product_matrix`). Returns (4, N).
    """
    # |w|^2 floored at 1e-30 before the square root: at w = 0 the update is still exactly q (w = 0 times
    # sin(half) / rate = dt/2), and the gradient stays finite (sqrt's is infinite at 0, 0 * inf = nan)
    rate = torch.linalg.vecdot(omega, omega, dim=0).clamp_min(1e-30).sqrt()
    half = rate * (0.5 * dt)
    sin_over_rate = torch.sin(half) / rate  # -> dt/2 as rate -> 0
    eq = mul(q)  # (12, N): E_k q stacked, one GEMM for the batch; q x (0, w) = sum_k w_k E_k q
    q_times_w = torch.addcmul(torch.addcmul(eq[0:4] * omega[0], eq[4:8], omega[1]), eq[8:12], omega[2])
    out = torch.addcmul(q * torch.cos(half), q_times_w, sin_over_rate)
    return out * torch.linalg.vecdot(out, out, dim=0).rsqrt()
