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

Every quantity is component-major ("rows"): a 3-vector field of N envs is 3 rows of N values, a
per-env scalar is (N,). The functions take vectors in either layout of :mod:`jugglerl.physics.vec`
(a (K, N) tensor eagerly, a Comps of (N,) tensors in the compiled step), so this is the only copy of
these equations. The linear parts (gains, inertia, gyroscopic coefficients and the inverse
allocation) are folded into one (5, 12) matrix.
"""

from __future__ import annotations

import torch

from jugglerl.params import QuadParams, SimParams
from jugglerl.physics.consts import Consts
from jugglerl.physics.vec import Vec, cat


def thrust_split(thrust: torch.Tensor, quad: QuadParams) -> tuple[torch.Tensor, torch.Tensor]:
    """Collective thrust (N,) in N -> (per-rotor base, roll/pitch headroom), (N,) each, Omega^2 units.

    The thrust is clipped to [0, 4 f_max]; base = T / (4 k_f) and the headroom
    min(base, Omega_max^2 - base) is how far any rotor may move from the base without leaving
    [0, f_max]. Computed once per control step.
    """
    base = thrust.clamp(0.0, 4.0 * quad.f_max) * (0.25 / quad.k_f)
    return base, torch.minimum(base, quad.omega_max**2 - base)


def mix_rows(
    base: torch.Tensor, headroom: torch.Tensor, rp: Vec, yaw: torch.Tensor, c: Consts, top: float
) -> Vec:
    """Prioritised mixing, in Omega^2 units (force / k_f).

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


def rate_control_rows(
    rate_cmd: Vec,
    omega: Vec,
    integral: Vec,
    filtered: Vec,
    base: torch.Tensor,
    headroom: torch.Tensor,
    params: SimParams,
    c: Consts,
) -> tuple[Vec, Vec, Vec, Vec]:
    """PID + mixer for one sub-step (either vector layout; ``c`` the constants of that layout).

    rate_cmd, omega, integral, filtered: (3, N) body frame. base, headroom: (N,).
    Returns (rotor-speed command (4, N) rad/s, new integral (3, N), new filtered (3, N),
    gyro products p = (w_y w_z, w_z w_x, w_x w_y) (3, N), reused by the rigid-body step).
    """
    ctrl, quad, dt = params.controller, params.quad, params.dt
    err = rate_cmd - omega
    integral = torch.add(integral, err, alpha=dt).clamp(-ctrl.integral_limit, ctrl.integral_limit)
    new_filtered = torch.lerp(filtered, omega, ctrl.rate_filter_alpha)
    w2 = cat((omega, omega[:2]))
    prods = w2[1:4] * w2[2:5]
    feats = cat((err, integral, new_filtered - filtered, prods))
    out = c.pid_mix(feats)
    top = quad.omega_max**2
    rotor_cmd = mix_rows(base, headroom, out[:4], out[4], c, top).clamp(0.0, top).sqrt()
    return rotor_cmd, integral, new_filtered, prods
