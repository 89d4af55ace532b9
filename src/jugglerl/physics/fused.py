"""The same step as :mod:`jugglerl.physics.sim`, written per scalar component for ``torch.compile``.

Every quantity here is an (N,) tensor (one per vector component), so all operations share one
iteration space and Inductor fuses a whole control step into a single loop over the envs with the
intermediates in registers, instead of materialising (3, N)/(4, N)/(9, N) buffers between
differently shaped loops. The equations, constants and operation order follow the rows-layout
modules (rate_controller, quadrotor, ball, racket); ``tests/physics/test_compile.py`` checks that
this path matches the eager one. Eagerly it is correct but slow (many tiny ops): ``make_step``
uses it only under ``torch.compile``.
"""

from __future__ import annotations

import torch

from jugglerl.params import SimParams
from jugglerl.physics.ball import ball_drag_k
from jugglerl.physics.consts import ROTOR_SPIN, Consts
from jugglerl.physics.quadrotor import mean_square_lag, step_lag
from jugglerl.physics.racket import contact_env, friction_impulse, restitution_factor
from jugglerl.physics.rate_controller import thrust_split

Vec = list[torch.Tensor]


def _rot(q: Vec) -> Vec:
    """Row-major rotation matrix entries (9 tensors) of a unit quaternion (4 tensors)."""
    w, x, y, z = q
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return [ww + xx - yy - zz, 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), ww - xx + yy - zz, 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), ww - xx - yy + zz]


def _body(rot: Vec, rel: Vec) -> Vec:
    """R^T rel."""
    return [rot[j] * rel[0] + rot[3 + j] * rel[1] + rot[6 + j] * rel[2] for j in range(3)]


def step_components(
    params: SimParams,
    c: Consts,
    rows: tuple[torch.Tensor, ...],
    per_env: tuple[torch.Tensor, ...],
    command: torch.Tensor,
) -> tuple[tuple[torch.Tensor, ...], torch.Tensor, torch.Tensor]:
    """Drop-in for ``sim._step_rows`` (masked contacts); same arguments and returns."""
    quad, ctrl, racket = params.quad, params.controller, params.racket
    dt, n_sub = params.dt, params.substeps
    p, q, v, w, r, bp, bv, integ, filt = (list(x.unbind(0)) for x in rows)
    e_sweet, e_outer, ball_mass, motor_tc, thrust_scale = per_env
    cmd = list(command.unbind(0))
    top = quad.omega_max**2
    base, headroom = thrust_split(cmd[0] if thrust_scale is None else cmd[0] * thrust_scale, quad)
    rate_cmd = cmd[1:]
    _, _, inv_mb, inv_k_lin = contact_env(e_sweet, e_outer, ball_mass, params).unbind(0)
    if params.ball_drag:
        k_drag = ball_drag_k(params.ball, ball_mass)
    decay, k1, k2 = step_lag(params, motor_tc)
    spin = ROTOR_SPIN
    half_top = 0.5 * top
    g = quad.gravity
    gyro = c.gyro_inv_j_f
    off, ball_r = racket.offset, params.ball.radius
    ix, iy = quad.inertia[0], quad.inertia[1]

    xl = c.x_layout
    j_axes = quad.inertia
    gain = [(j_axes[i] * ctrl.kp[i], j_axes[i] * ctrl.ki[i], -j_axes[i] * ctrl.kd[i] / dt) for i in range(3)]
    gyro_j = [float(x) * j_axes[i] for i, x in enumerate(c.gyro_inv_j_f)]  # omega x J omega coefficients

    rot = _rot(q)
    loc = _body(rot, [bp[i] - p[i] for i in range(3)])
    events: list[torch.Tensor] = []
    for _ in range(n_sub):
        # rate PID + mixer (rate_controller.rate_control_rows), X layout written out
        err = [rate_cmd[i] - w[i] for i in range(3)]
        integ = [torch.add(integ[i], err[i], alpha=dt).clamp(-ctrl.integral_limit, ctrl.integral_limit)
                 for i in range(3)]
        new_filt = [torch.lerp(filt[i], w[i], ctrl.rate_filter_alpha) for i in range(3)]
        prods = [w[1] * w[2], w[2] * w[0], w[0] * w[1]]
        tau = [gain[i][0] * err[i] + gain[i][1] * integ[i] + gain[i][2] * (new_filt[i] - filt[i])
               + gyro_j[i] * prods[i] for i in range(3)]
        filt = new_filt
        rp0 = xl["a01"] * tau[0] + xl["a02"] * tau[1]
        rp1 = xl["a11"] * tau[0] + xl["a12"] * tau[1]
        yaw = xl["y0"] * tau[2]
        scale = (headroom / torch.maximum(rp0.abs(), rp1.abs()).clamp_min(1e-12)).clamp_max(1.0)
        d0, d1 = rp0 * scale, rp1 * scale
        f = [base + d0, base + d1, base - d0, base - d1]
        u = [f[j] * spin[j] + (-half_top * spin[j]) for j in range(4)]
        u_min = torch.minimum(torch.minimum(u[0], u[1]), torch.minimum(u[2], u[3]))
        u_max = torch.maximum(torch.maximum(u[0], u[1]), torch.maximum(u[2], u[3]))
        z = torch.minimum(torch.maximum(yaw, -half_top - u_min), half_top - u_max)
        rotor_cmd = [(f[j] + z * spin[j]).clamp(0.0, top).sqrt() for j in range(4)]
        # rotor lag + rigid body (quadrotor.rigid_body_rows)
        sq = [mean_square_lag(r[j], rotor_cmd[j], k1, k2) for j in range(4)]
        r = [torch.lerp(rotor_cmd[j], r[j], decay) for j in range(4)]
        sum02, sum13, dif02, dif13 = sq[0] + sq[2], sq[1] + sq[3], sq[0] - sq[2], sq[1] - sq[3]
        thrust_dt = (xl["w_t"] * dt) * (sum02 + sum13)
        acc = [xl["w_x"] * (dif02 + dif13), xl["w_y"] * (dif13 - dif02), xl["w_z"] * (sum02 - sum13)]
        v = [v[0] + rot[2] * thrust_dt, v[1] + rot[5] * thrust_dt, (v[2] - g * dt) + rot[8] * thrust_dt]
        p = [torch.add(p[i], v[i], alpha=dt) for i in range(3)]
        w = [(w[i] + dt * acc[i]) - (dt * gyro[i]) * prods[i] for i in range(3)]
        # attitude: exact exponential map, renormalised (rotations.integrate_quat_rows)
        rate = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt()
        half = rate * (0.5 * dt)
        sor = torch.sin(half) / rate.clamp_min(1e-30)
        ch = torch.cos(half)
        qw, qx, qy, qz = q
        a, b, cc = w
        qv = [-qx * a - qy * b - qz * cc, qw * a - qz * b + qy * cc, qz * a + qw * b - qx * cc,
              -qy * a + qx * b + qw * cc]
        q = [q[k] * ch + qv[k] * sor for k in range(4)]
        inv_norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).rsqrt()
        q = [x * inv_norm for x in q]
        rot = _rot(q)
        # ball flight (ball.ball_step_rows)
        if params.ball_drag:
            kv = k_drag * (bv[0] * bv[0] + bv[1] * bv[1] + bv[2] * bv[2]).sqrt()
            bacc = [-bv[0] * kv, -bv[1] * kv, -g - bv[2] * kv]
        else:
            zero = torch.zeros_like(bv[0])
            bacc = [zero, zero, zero - g]
        bp = [bp[i] + dt * bv[i] + (0.5 * dt * dt) * bacc[i] for i in range(3)]
        bv = [bv[i] + dt * bacc[i] for i in range(3)]
        # contact (racket.resolve_contacts, masked)
        loc1 = _body(rot, [bp[i] - p[i] for i in range(3)])
        z0, z1 = loc[2], loc1[2]
        above = z0 - off
        pen = (off + ball_r) - z1
        s = ((above - ball_r) / (z0 - z1).clamp_min(1e-9)).clamp(0.0, 1.0)
        x_c, y_c = loc[0] + (loc1[0] - loc[0]) * s, loc[1] + (loc1[1] - loc[1]) * s
        radius = (x_c * x_c + y_c * y_c).sqrt()
        n = [rot[2], rot[5], rot[8]]
        u_n = (bv[0] - v[0]) * n[0] + (bv[1] - v[1]) * n[1] + (bv[2] + g * dt * (1.0 - s) - v[2]) * n[2]
        u_n = u_n - w[0] * y_c + w[1] * x_c
        cond = torch.minimum(torch.minimum(above, pen), torch.minimum(-u_n, racket.outer_radius - radius))
        mask = (cond > 0).to(cond.dtype)  # = heaviside(cond, 0), which Inductor does not vectorise
        e = torch.where(radius <= racket.sweet_radius, e_sweet, e_outer)
        k_n = inv_k_lin + x_c * x_c * (1.0 / iy) + y_c * y_c * (1.0 / ix) if params.ball_reaction else inv_k_lin
        ep1 = restitution_factor(e, k_n, inv_mb, params)
        j_neg = ep1 * u_n * mask / k_n
        if racket.friction > 0:  # the rows implementation, on stacked components
            rows_bv, rows_v, rows_w = torch.stack(bv), torch.stack(v), torch.stack(w)
            rows_bv, rows_v, rows_w = friction_impulse(rows_bv - rows_v, torch.stack(rot), rows_w,
                                                       torch.stack((x_c, y_c)), j_neg, inv_mb, rows_bv, rows_v,
                                                       params)
            bv, v, w = list(rows_bv.unbind(0)), list(rows_v.unbind(0)), list(rows_w.unbind(0))
        jb = j_neg * inv_mb
        bv = [bv[i] - n[i] * jb for i in range(3)]
        if params.ball_reaction:
            v = [v[i] + n[i] * j_neg * (1.0 / quad.mass) for i in range(3)]
            w = [w[0] + y_c * (j_neg / ix), w[1] + x_c * (j_neg / -iy), w[2]]
        depth = pen.clamp_min(0.0) * ep1 * mask
        bp = [bp[i] + n[i] * depth for i in range(3)]
        loc = [loc1[0], loc1[1], loc1[2] + depth]
        world = [p[i] + off * n[i] + rot[3 * i] * x_c + rot[3 * i + 1] * y_c for i in range(3)]
        events.append(torch.stack([mask, x_c, y_c, radius, -u_n, e] + world) * mask)

    out_rows = tuple(torch.stack(x) for x in (p, q, v, w, r, bp, bv, integ, filt))
    ev = torch.stack(events)
    return out_rows, ev, (ev[:, 0] > 0.5).T
