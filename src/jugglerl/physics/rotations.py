"""Quaternion helpers on batched tensors. Quaternions are (w, x, y, z), body to world."""

from __future__ import annotations

import torch

from jugglerl.physics.linmap import LinearMap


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


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b of (..., 4) quaternions."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        dim=-1,
    )


def integrate_quat(q: torch.Tensor, omega_body: torch.Tensor, dt: float) -> torch.Tensor:
    """Advance q by body rates over dt with the exact exponential map, then renormalise.

    q: (N, 4); omega_body: (N, 3) rad/s. Returns (N, 4) unit quaternions.
    """
    angle = torch.linalg.vector_norm(omega_body, dim=-1, keepdim=True) * dt
    half = 0.5 * angle
    # sin(half)/angle * dt, safe at zero rate (limit dt/2)
    scale = torch.where(angle > 1e-9, torch.sin(half) / angle.clamp_min(1e-9), 0.5 * torch.ones_like(angle)) * dt
    dq = torch.cat((torch.cos(half), omega_body * scale), dim=-1)
    out = quat_mul(q, dq)
    return out / torch.linalg.vector_norm(out, dim=-1, keepdim=True)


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


# ---- rows layout (component-major: (4, N) quaternions, (3, N) vectors, (9, N) matrices) -----------


def quat_rows_to_matrix(q: torch.Tensor, from_outer: LinearMap) -> torch.Tensor:
    """(4, N) unit quaternions -> (9, N) row-major rotation matrices (entry 3 i + j is R_ij).

    ``from_outer`` is the (9, 16) constant :attr:`Consts.quat_from_outer`: every entry of R is a
    quadratic form of q, so R = B (q q^T) flattened, two ops for the whole batch.
    """
    n = q.shape[-1]
    return from_outer((q.unsqueeze(1) * q.unsqueeze(0)).view(16, n))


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


def _quat_times_pure(q: torch.Tensor, omega: torch.Tensor, mul: torch.Tensor) -> torch.Tensor:
    """q x (0, omega) for (4, N) q and (3, N) omega -> (4, N); ``mul``: :func:`quat_pure_product_matrix`."""
    if torch.compiler.is_compiling():  # explicit formulas fuse best
        w, x, y, z = q.unbind(0)
        a, b, c = omega.unbind(0)
        return torch.stack((-x * a - y * b - z * c, w * a - z * b + y * c, z * a + w * b - x * c,
                            -y * a + x * b + w * c))
    eq = (mul @ q).view(3, 4, q.shape[-1])  # E_k q, one GEMM for the batch
    return torch.addcmul(torch.addcmul(eq[0] * omega[0], eq[1], omega[1]), eq[2], omega[2])


def integrate_quat_rows(q: torch.Tensor, omega: torch.Tensor, dt: float, mul: torch.Tensor) -> torch.Tensor:
    """Exact exponential-map update q <- q x (cos(|w| dt/2), sin(|w| dt/2) w/|w|), then renormalise.

    q: (4, N); omega: (3, N) body rates, rad/s; mul: :attr:`Consts.quat_mul` (see
    :func:`quat_pure_product_matrix`). Returns (4, N).
    """
    rate = torch.linalg.vecdot(omega, omega, dim=0).sqrt()
    half = rate * (0.5 * dt)
    sin_over_rate = torch.sin(half) / rate.clamp_min(1e-30)  # -> dt/2 as rate -> 0; 0 * (w = 0) is exact
    out = torch.addcmul(q * torch.cos(half), _quat_times_pure(q, omega, mul), sin_over_rate)
    return out * torch.linalg.vecdot(out, out, dim=0).rsqrt()
