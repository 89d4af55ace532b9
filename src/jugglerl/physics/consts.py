"""Constants of the physics step derived once from :class:`SimParams` (rotor layout, PID + mixer
matrix, wrench map, gravity, inertia, quaternion maps), in both vector layouts of
:mod:`jugglerl.physics.vec`: (K, 1) tensors for the eager rows step, Python floats for the compiled
components step (``Consts.components``). The matrices are :class:`LinearMap` s, which serve both."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import torch

from jugglerl.params import QuadParams, SimParams
from jugglerl.physics.linmap import LinearMap
from jugglerl.physics.rotations import quat_pure_product_matrix
from jugglerl.physics.vec import Comps, Vec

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
    """Constants derived from :class:`SimParams` once per (params, device, dtype). Shapes in brackets;
    a vector constant is a [K, 1] tensor here and a Comps of K floats in :attr:`components`."""

    pid_mix: LinearMap
    """[5, 12] maps [e; I; dw_f; gyro products] to [4 roll/pitch deltas; yaw delta] in Omega^2 units
    (rotor force / k_f, (rad/s)^2), so the mixer output feeds the square root directly."""
    spin: Vec
    """[4, 1] rotor spin signs."""
    spin_half: Vec
    """[4, 1] -spin * Omega_max^2 / 2 (for the yaw headroom)."""
    wrench: LinearMap
    """[4, 4] maps Omega^2 to [T / m; tau / J] (linear and angular accelerations)."""
    gyro_inv_j: Vec
    """[3, 1] ((J_z - J_y) / J_x, ...): (omega x J omega) / J = gyro_inv_j * (w_y w_z, w_z w_x, w_x w_y)."""
    gravity_dt: Vec
    """[3, 1] (0, 0, -g dt)."""
    gravity: Vec
    """[3, 1] (0, 0, -g)."""
    inertia: Vec
    """[3, 1] (J_x, J_y, J_z), kg m^2."""
    inv_inertia_xy: Vec
    """[2, 1] (1 / J_x, -1 / J_y): the rate change per unit (y, x) lever of a normal impact impulse."""
    quat_from_outer: LinearMap
    """[9, 16] rotation matrix (row-major) from the outer product q q^T of a unit quaternion."""
    quat_mul: LinearMap
    """[12, 4] E with q x (0, v) = sum_k v_k E_k q (rotations.quat_pure_product_matrix)."""
    components: Consts | None = None
    """The same constants for the components layout (vectors as Comps of Python floats); None on
    that set itself."""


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
    kw = {"device": device, "dtype": dtype}
    wrench = a * quad.k_f
    wrench[0] /= quad.mass
    wrench[1:] /= j.unsqueeze(-1)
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
    vectors = {
        "spin": spin, "spin_half": -0.5 * quad.omega_max**2 * spin, "gyro_inv_j": gyro / j,
        "gravity_dt": torch.tensor((0.0, 0.0, -quad.gravity * params.dt), dtype=torch.float64),
        "gravity": torch.tensor((0.0, 0.0, -quad.gravity), dtype=torch.float64), "inertia": j,
        "inv_inertia_xy": torch.tensor((1.0 / quad.inertia[0], -1.0 / quad.inertia[1]), dtype=torch.float64),
    }
    maps = {"pid_mix": LinearMap(m.to(**kw)), "wrench": LinearMap(wrench.to(**kw)),
            "quat_from_outer": LinearMap(b.reshape(9, 16).to(**kw)),
            "quat_mul": LinearMap(quat_pure_product_matrix().to(**kw))}
    components = Consts(**maps, **{k: Comps(float(x) for x in v) for k, v in vectors.items()})
    return Consts(**maps, **{k: v.unsqueeze(-1).to(**kw) for k, v in vectors.items()}, components=components)
