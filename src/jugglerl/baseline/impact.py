"""Ball flight prediction, impact prediction and the aim (outgoing velocity, racket normal and speed).

Flight model: gravity plus quadratic drag, a = -g e_z - k |v| v (the simulator's model, with the
planner's nominal k). The vertical motion is integrated in closed form with |v| ~ |v_z| (the
horizontal speeds of a juggled ball are < 0.5 m/s against 6 m/s vertical, so the coupling changes
the apex by well under 1 mm); with c = sqrt(g k) and the terminal speed v_t = sqrt(g / k):

* rising (v_z > 0): v_z(t) = v_t tan(phi0 - c t), phi0 = atan(v_z0 / v_t); apex after phi0 / c,
  apex gain h = ln(1 + v_z0^2 / v_t^2) / (2 k), z(t) = z0 + ln(cos(phi0 - c t) / cos phi0) / k;
* falling from the (possibly virtual, earlier) apex: v_z = -v_t tanh(c s), drop ln(cosh(c s)) / k
  after s seconds; a falling start v_z0 < 0 has its virtual apex s0 = atanh(-v_z0 / v_t) / c ago.

Horizontal velocity decays with the path length L travelled: v_xy(t) = v_xy0 exp(-k L(t)),
x(t) ~ x0 + v_xy0 t exp(-k L / 2). The aim inverts these: the vertical launch speed for an apex
gain h is v_t sqrt(exp(2 k h) - 1) (the shooting solve of the vertical drag ODE has this closed-form
root), the flight time to the next contact height follows from the two branches, and the
horizontal launch velocity returns the ball to the workspace centre in that time.

Bounce (frictionless racket, restitution e, drone mass m, ball mass m_b; contact at the racket
centre): the ball's velocity changes along the racket normal n by G (v_r - v_in) . n with
G = (1 + e) m / (m + m_b) (the reaction impulse on the drone included). So for a wanted v_out:
n = (v_out - v_in) / ||v_out - v_in|| and the racket's normal speed is
v_r . n = v_in . n + ||v_out - v_in|| / G (for G = 1 + e: (v_out . n + e v_in . n) / (1 + e)).
All functions are batched over any leading shape and work in the input dtype (float64 advised).
"""

from __future__ import annotations

import torch


def _consts(drag_k: float, gravity: float) -> tuple[float, float, float]:
    k = max(drag_k, 1e-9)  # k -> 0 is the drag-free limit; the formulas stay accurate in float64
    return k, (gravity * k) ** 0.5, (gravity / k) ** 0.5


def vertical_apex(z0: torch.Tensor, vz0: torch.Tensor, drag_k: float, gravity: float
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """(time to apex (negative: the virtual apex of a falling ball), apex height), same shape as z0."""
    k, c, vt = _consts(drag_k, gravity)
    ratio = vz0 / vt
    up = vz0 > 0
    t_up = torch.atan(ratio.clamp_min(0.0)) / c
    h_up = torch.log1p(ratio.clamp_min(0.0) ** 2) / (2 * k)
    r_dn = (-ratio).clamp(0.0, 1.0 - 1e-12)
    psi = torch.atanh(r_dn)
    t_dn = -psi / c
    h_dn = torch.log(torch.cosh(psi)) / k
    return torch.where(up, t_up, t_dn), z0 + torch.where(up, h_up, h_dn)


def ball_state_at(pos: torch.Tensor, vel: torch.Tensor, t: torch.Tensor, drag_k: float, gravity: float
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Predicted (..., 3) ball position and velocity ``t`` (...,) seconds ahead (closed form)."""
    k, c, vt = _consts(drag_k, gravity)
    z0, vz0 = pos[..., 2], vel[..., 2]
    t_apex, z_apex = vertical_apex(z0, vz0, drag_k, gravity)
    rising = t < t_apex
    phi0 = torch.atan((vz0 / vt).clamp_min(0.0))
    phi = (phi0 - c * t).clamp_min(0.0)
    z_r = z0 + (torch.log(torch.cos(phi)) - torch.log(torch.cos(phi0))) / k
    vz_r = vt * torch.tan(phi)
    s = (t - t_apex).clamp_min(0.0)
    z_f = z_apex - torch.log(torch.cosh(c * s)) / k
    vz_f = -vt * torch.tanh(c * s)
    z = torch.where(rising, z_r, z_f)
    vz = torch.where(rising, vz_r, vz_f)
    sign = torch.where(vz0 > 0, 1.0, -1.0).to(pos.dtype)
    path = torch.where(rising, z - z0, (z_apex - z) + sign * (z_apex - z0))
    decay = torch.exp(-k * path)
    xy = pos[..., :2] + vel[..., :2] * (t * torch.exp(-0.5 * k * path)).unsqueeze(-1)
    vxy = vel[..., :2] * decay.unsqueeze(-1)
    return torch.cat((xy, z.unsqueeze(-1)), -1), torch.cat((vxy, vz.unsqueeze(-1)), -1)


def time_to_height(pos: torch.Tensor, vel: torch.Tensor, height: torch.Tensor, drag_k: float,
                   gravity: float) -> torch.Tensor:
    """Time (...,) until the ball centre passes ``height`` (...,) on the way down, s.

    inf where the (virtual) apex is below ``height``; negative where it already passed it.
    """
    k, c, _ = _consts(drag_k, gravity)
    t_apex, z_apex = vertical_apex(pos[..., 2], vel[..., 2], drag_k, gravity)
    drop = z_apex - height
    s = torch.acosh(torch.exp(k * drop.clamp_min(0.0))) / c
    return torch.where(drop >= 0, t_apex + s, torch.full_like(s, float("inf")))


def outgoing_velocity(contact_pos: torch.Tensor, apex: float | torch.Tensor, land_xy: torch.Tensor, land_z: float,
                      drag_k: float, gravity: float, return_gain: float = 1.0, vxy_max: float = 1.0
                      ) -> torch.Tensor:
    """Outgoing ball velocity (..., 3) from (..., 3) ``contact_pos`` that peaks at ``apex`` m (float or
    (...,)) and comes
    back down to height ``land_z`` at (2,) or (..., 2) ``land_xy`` (times ``return_gain``; horizontal
    speed capped at ``vxy_max`` m/s)."""
    k, c, vt = _consts(drag_k, gravity)
    rise = (apex - contact_pos[..., 2]).clamp_min(1e-3)
    vz = vt * torch.sqrt(torch.expm1(2 * k * rise))
    t_up = torch.atan(vz / vt) / c
    drop = torch.as_tensor(apex - land_z, dtype=contact_pos.dtype, device=contact_pos.device).clamp_min(1e-3)
    t_down = torch.acosh(torch.exp(k * drop)) / c
    path = rise + drop
    flight = (t_up + t_down) * torch.exp(-0.5 * k * path)
    vxy = return_gain * (land_xy - contact_pos[..., :2]) / flight.unsqueeze(-1)
    norm = vxy.norm(dim=-1, keepdim=True)
    vxy = vxy * (vxy_max / norm.clamp_min(vxy_max))
    return torch.cat((vxy, vz.unsqueeze(-1)), -1)


def bounce_gain(restitution: float, drone_mass: float, ball_mass: float, drop_test: bool = True) -> float:
    """Ball velocity change per unit of approach speed along the normal at the racket centre.

    ``drop_test`` (the simulator's default ``RacketParams.restitution_meaning``): e is the speed ratio a
    drop test on the hovering drone measures, so G = 1 + e. Otherwise e is the intrinsic two-body
    coefficient and G = (1 + e) m / (m + m_b).
    """
    if drop_test:
        return 1.0 + restitution
    return (1.0 + restitution) * drone_mass / (drone_mass + ball_mass)


def racket_for_bounce(v_in: torch.Tensor, v_out: torch.Tensor, gain: torch.Tensor | float
                      ) -> tuple[torch.Tensor, torch.Tensor]:
    """Racket normal n (..., 3) and normal speed v_r . n (...,) in m/s that turn v_in into v_out.

    gain: G = (1 + e) m / (m + m_b), scalar or (...,).
    """
    d = v_out - v_in
    dn = d.norm(dim=-1)
    n = d / dn.clamp_min(1e-9).unsqueeze(-1)
    v_rn = (v_in * n).sum(-1) + dn / gain
    return n, v_rn
