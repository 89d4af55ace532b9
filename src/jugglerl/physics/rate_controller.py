"""Body-rate PID and mixer: CTBR command -> rotor-speed commands.

The PID runs once per physics sub-step (200 Hz by default), like a PX4 rate loop:

    e      = omega_cmd - omega
    I     <- clamp(I + e dt, +-integral_limit)                       (anti-windup)
    w_f   <- alpha omega + (1 - alpha) w_f                           (rate low-pass)
    acc    = kp e + ki I - kd (w_f_new - w_f_old) / dt               (derivative on measurement)
    tau    = J acc + omega x (J omega)                               (gyroscopic feed-forward)

The mixer inverts the X-layout allocation and keeps priorities when a rotor saturates:
collective thrust first (it is feasible whenever 0 <= T <= 4 f_max), then roll/pitch torque
(scaled down uniformly so every rotor force stays in [0, f_max]), then yaw torque (clipped to the
headroom left).

Internally every quantity is stored component-major, "rows" layout: a 3-vector field of N envs is a
(3, N) tensor, a per-env scalar is (N,). Each op then works on contiguous length-N rows, which is
several times faster on CPU than (N, 3) tensors with size-3 inner reductions. The linear parts (gains,
inertia, gyroscopic coefficients and the inverse allocation) are folded into one (5, 12) matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import torch

from jugglerl.params import QuadParams, SimParams
from jugglerl.physics.linmap import LinearMap
from jugglerl.physics.rotations import quat_pure_product_matrix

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
class Consts:
    """Tensors derived from :class:`SimParams` once per (params, device, dtype). Shapes in brackets."""

    pid_mix: LinearMap
    """[5, 12] maps [e; I; dw_f; gyro products] to [4 roll/pitch deltas; yaw delta] in Omega^2 units
    (rotor force / k_f, (rad/s)^2), so the mixer output feeds the square root directly."""
    spin: torch.Tensor
    """[4, 1] rotor spin signs."""
    spin_half: torch.Tensor
    """[4, 1] -spin * Omega_max^2 / 2 (for the yaw headroom)."""
    wrench: LinearMap
    """[4, 4] maps Omega^2 to [T / m; tau / J] (linear and angular accelerations)."""
    gyro_inv_j: torch.Tensor
    """[3, 1] ((J_z - J_y) / J_x, ...): (omega x J omega) / J = gyro_inv_j * (w_y w_z, w_z w_x, w_x w_y)."""
    gyro_inv_j_f: tuple[float, float, float]
    """The same as Python floats (for the per-component compiled step)."""
    gravity_dt: torch.Tensor
    """[3, 1] (0, 0, -g dt)."""
    gravity: torch.Tensor
    """[3, 1] (0, 0, -g)."""
    quat_from_outer: LinearMap
    """[9, 16] rotation matrix (row-major) from the outer product q q^T of a unit quaternion."""
    quat_mul: torch.Tensor
    """[12, 4] E with q x (0, v) = sum_k v_k E_k q (rotations.quat_pure_product_matrix)."""
    x_layout: dict[str, float]
    """Python-float coefficients of the X layout for the per-component compiled step: roll/pitch
    deltas rp0 = a01 tau_x + a02 tau_y, rp1 = a11 tau_x + a12 tau_y (rp2 = -rp0, rp3 = -rp1), yaw delta
    y0 tau_z (Omega^2 units per N m), and wrench gains w_t, w_x, w_y, w_z (see fused.py)."""


@lru_cache(maxsize=64)
def consts(params: SimParams, device: torch.device, dtype: torch.dtype) -> Consts:
    """Cached :class:`Consts` for ``params`` on ``device``/``dtype``."""
    quad, ctrl = params.quad, params.controller
    a = allocation_matrix(quad)
    a_inv = torch.linalg.inv(a)
    j = torch.tensor(quad.inertia, dtype=torch.float64)
    spin = torch.tensor(ROTOR_SPIN, dtype=torch.float64)
    yaw_col = a_inv[:, 3]
    y0 = float(yaw_col[0] * spin[0])
    if not torch.allclose(yaw_col, y0 * spin):
        raise ValueError("mixer: yaw column of the inverse allocation must be proportional to ROTOR_SPIN")
    kp, ki, kd = (torch.tensor(g, dtype=torch.float64) for g in (ctrl.kp, ctrl.ki, ctrl.kd))
    gyro = torch.tensor((j[2] - j[1], j[0] - j[2], j[1] - j[0]), dtype=torch.float64)  # omega x J omega
    # torque_i = J_i kp_i e_i + J_i ki_i I_i - J_i kd_i / dt dwf_i + gyro_i p_i, p = (wy wz, wz wx, wx wy)
    blocks = torch.stack((j * kp, j * ki, -j * kd / params.dt, gyro)) / quad.k_f  # (4 terms, 3 axes)
    m = torch.zeros(5, 12, dtype=torch.float64)
    for term in range(4):
        for axis in range(3):
            col = 3 * term + axis
            if axis < 2:
                m[:4, col] = a_inv[:, 1 + axis] * blocks[term, axis]
            else:
                m[4, col] = y0 * blocks[term, axis]
    wrench = a * quad.k_f
    wrench[0] /= quad.mass
    wrench[1:] /= j.unsqueeze(-1)
    nominal_wrench = wrench.clone()
    wrench = wrench * torch.tensor(quad.rotor_thrust_scale, dtype=torch.float64)  # the mixer keeps a_inv
    b = torch.zeros(9, 4, 4, dtype=torch.float64)
    w, x, y, z = range(4)
    for (r, cc), terms in {
        (0, 0): ((w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)),
        (0, 1): ((x, y, 2), (w, z, -2)),
        (0, 2): ((x, z, 2), (w, y, 2)),
        (1, 0): ((x, y, 2), (w, z, 2)),
        (1, 1): ((w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)),
        (1, 2): ((y, z, 2), (w, x, -2)),
        (2, 0): ((x, z, 2), (w, y, -2)),
        (2, 1): ((y, z, 2), (w, x, 2)),
        (2, 2): ((w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)),
    }.items():
        for p, q, coef in terms:
            b[3 * r + cc, p, q] += coef
    x_layout = _x_layout(a_inv, nominal_wrench, y0, quad.k_f)
    kw = {"device": device, "dtype": dtype}
    return Consts(
        pid_mix=LinearMap(m.to(**kw)),
        spin=spin.unsqueeze(-1).to(**kw),
        spin_half=(-0.5 * quad.omega_max**2 * spin).unsqueeze(-1).to(**kw),
        wrench=LinearMap(wrench.to(**kw)),
        gyro_inv_j=(gyro / j).unsqueeze(-1).to(**kw),
        gyro_inv_j_f=tuple(float(x) for x in gyro / j),
        gravity_dt=torch.tensor(((0.0,), (0.0,), (-quad.gravity * params.dt,)), **kw),
        gravity=torch.tensor(((0.0,), (0.0,), (-quad.gravity,)), **kw),
        quat_from_outer=LinearMap(b.reshape(9, 16).to(**kw)),
        quat_mul=quat_pure_product_matrix().to(**kw),
        x_layout=x_layout,
    )


def _x_layout(a_inv: torch.Tensor, wrench: torch.Tensor, y0: float, k_f: float) -> dict[str, float]:
    """Scalar coefficients of the X layout (checks the sign pattern the compiled step relies on)."""
    rp = a_inv[:, 1:3] / k_f
    pattern = {1: (1.0, 1.0, -1.0, -1.0), 2: (-1.0, 1.0, 1.0, -1.0), 3: ROTOR_SPIN}
    ok = torch.allclose(rp[2], -rp[0]) and torch.allclose(rp[3], -rp[1])
    for row, signs in pattern.items():
        ok = ok and torch.allclose(wrench[row], abs(float(wrench[row, 0])) * torch.tensor(signs, dtype=wrench.dtype))
    if not ok:
        raise ValueError("rotor layout: the compiled step assumes the X layout of ROTOR_ANGLES_DEG/ROTOR_SPIN")
    return {"a01": float(rp[0, 0]), "a02": float(rp[0, 1]), "a11": float(rp[1, 0]), "a12": float(rp[1, 1]),
            "y0": y0 / k_f, "w_t": float(wrench[0, 0]), "w_x": abs(float(wrench[1, 0])),
            "w_y": abs(float(wrench[2, 0])), "w_z": abs(float(wrench[3, 0]))}


def thrust_split(thrust: torch.Tensor, quad: QuadParams) -> tuple[torch.Tensor, torch.Tensor]:
    """Collective thrust (N,) in N -> (per-rotor base, roll/pitch headroom), (N,) each, Omega^2 units.

    The thrust is clipped to [0, 4 f_max]; base = T / (4 k_f) and the headroom
    min(base, Omega_max^2 - base) is how far any rotor may move from the base without leaving
    [0, f_max]. Computed once per control step.
    """
    base = thrust.clamp(0.0, 4.0 * quad.f_max) * (0.25 / quad.k_f)
    return base, torch.minimum(base, quad.omega_max**2 - base)


def mix_rows(
    base: torch.Tensor, headroom: torch.Tensor, rp: torch.Tensor, yaw: torch.Tensor, c: Consts, top: float
) -> torch.Tensor:
    """Prioritised mixing in rows layout, in Omega^2 units (force / k_f).

    base, headroom: (N,) from :func:`thrust_split`; rp: (4, N) roll/pitch deltas (they sum to zero);
    yaw: (N,) yaw delta per rotor (rotor j gets spin_j * yaw); top = Omega_max^2.
    Returns (4, N) squared rotor-speed commands in [0, top].
    """
    peak = rp.abs().amax(0).clamp_min(1e-12)
    scale = (headroom / peak).clamp_max(1.0)
    forces = torch.addcmul(base, rp, scale)
    # yaw: rotor j allows spin_j * z in [-f_j, top - f_j]; u_j = spin_j (f_j - top / 2)
    u = torch.addcmul(c.spin_half, forces, c.spin)
    half = 0.5 * top
    z = torch.minimum(torch.maximum(yaw, -half - u.amin(0)), half - u.amax(0))
    return torch.addcmul(forces, c.spin, z)


def mix(thrust: torch.Tensor, torque: torch.Tensor, params: SimParams) -> torch.Tensor:
    """Convenience (N, ...) wrapper: collective thrust (N,) and body torque (N, 3) -> rotor forces (N, 4).

    Same priority rule as the simulator's mixer (thrust, then roll/pitch, then yaw).
    """
    quad = params.quad
    a_inv = torch.linalg.inv(allocation_matrix(quad)).to(dtype=torque.dtype, device=torque.device)
    c = consts(params, torque.device, torque.dtype)
    base, headroom = thrust_split(thrust, quad)
    rp = a_inv[:, 1:3] @ torque[:, :2].T / quad.k_f
    yaw = a_inv[0, 3] * c.spin[0, 0] * torque[:, 2] / quad.k_f
    return (mix_rows(base, headroom, rp, yaw, c, quad.omega_max**2) * quad.k_f).T


def rate_control_rows(
    rate_cmd: torch.Tensor,
    omega: torch.Tensor,
    integral: torch.Tensor,
    filtered: torch.Tensor,
    base: torch.Tensor,
    headroom: torch.Tensor,
    params: SimParams,
    c: Consts,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """PID + mixer for one sub-step, rows layout.

    rate_cmd, omega, integral, filtered: (3, N) body frame. base, headroom: (N,).
    Returns (rotor-speed command (4, N) rad/s, new integral (3, N), new filtered (3, N),
    gyro products p = (w_y w_z, w_z w_x, w_x w_y) (3, N), reused by the rigid-body step).
    """
    ctrl, quad, dt = params.controller, params.quad, params.dt
    err = rate_cmd - omega
    integral = torch.add(integral, err, alpha=dt).clamp(-ctrl.integral_limit, ctrl.integral_limit)
    new_filtered = torch.lerp(filtered, omega, ctrl.rate_filter_alpha)
    w2 = torch.cat((omega, omega[:2]))
    prods = w2[1:4] * w2[2:5]
    feats = torch.cat((err, integral, new_filtered - filtered, prods))
    out = c.pid_mix(feats)
    top = quad.omega_max**2
    rotor_cmd = mix_rows(base, headroom, out[:4], out[4], c, top).clamp(0.0, top).sqrt()
    return rotor_cmd, integral, new_filtered, prods
