"""Ball-racket impact: swept detection within a sub-step and a two-body impulse.

Detection (no tunnelling): the ball centre's signed height above the racket plane is evaluated at
the start (d0) and end (d1) of the sub-step, each in its own racket pose. An impact happens when the
ball started above the plane (d0 > 0), ends closer than its radius (d1 < r) while approaching
(relative normal speed < 0), and the swept contact point, interpolated at the time of impact,
lies within the racket's outer radius. Because the test uses the swept segment, relative speeds far
above 15 m/s (7.5 cm per 5 ms sub-step) are caught.

Impulse: with contact arm r (CoG -> contact point), normal n and relative velocity
u = v_ball - (v + omega x r), the normal impulse is j = -(1 + e) u_n / k with the effective inverse
mass k = 1/m_ball + 1/m + (r x n)^T J^-1 (r x n). The drone receives -j n (linear and angular).
Optional Coulomb friction uses an impulse min(mu j, |u_t| / k_t), k_t = 1/m_ball + 1/m (the
rotational part of the tangential effective mass is neglected, documented in docs/physics.md).
Restitution depends on the contact radius: e_sweet inside ``sweet_radius``, e_outer in the annulus.
"""

from __future__ import annotations

import torch

from jugglerl.params import QuadParams, RacketParams


def racket_contact(
    ball_pos0: torch.Tensor,
    ball_pos1: torch.Tensor,
    ball_vel: torch.Tensor,
    pos0: torch.Tensor,
    rot0: torch.Tensor,
    pos1: torch.Tensor,
    rot1: torch.Tensor,
    vel: torch.Tensor,
    omega: torch.Tensor,
    e_sweet: torch.Tensor,
    e_outer: torch.Tensor,
    ball_mass: torch.Tensor,
    ball_radius: float,
    racket: RacketParams,
    quad: QuadParams,
    inertia: torch.Tensor,
    reaction: bool = True,
) -> tuple[torch.Tensor, ...]:
    """Detect and resolve impacts for one sub-step.

    Positions (N, 3) world at sub-step start (0) and end (1); rot (N, 3, 3) body->world; vel (N, 3)
    world and omega (N, 3) body are the drone's end-of-sub-step velocities; e_*, ball_mass (N,).

    Returns (ball_pos, ball_vel, vel, omega, contact (N,) bool, local_xy (N, 2), radius (N,),
    approach_speed (N,), restitution (N,), world_point (N, 3)).
    """
    n0 = rot0[:, :, 2]
    n1 = rot1[:, :, 2]
    centre0 = pos0 + racket.offset * n0
    centre1 = pos1 + racket.offset * n1
    rel0 = ball_pos0 - centre0
    rel1 = ball_pos1 - centre1
    d0 = (rel0 * n0).sum(-1)
    d1 = (rel1 * n1).sum(-1)
    # time of impact as a fraction of the sub-step, and the contact point in racket coordinates
    s = ((d0 - ball_radius) / (d0 - d1).clamp_min(1e-9)).clamp(0.0, 1.0).unsqueeze(-1)
    local0 = torch.einsum("nij,ni->nj", rot0, rel0)
    local1 = torch.einsum("nij,ni->nj", rot1, rel1)
    local_xy = (local0 + s * (local1 - local0))[:, :2]
    radius = torch.linalg.vector_norm(local_xy, dim=-1)

    # contact arm from the CoG (body frame) and relative velocity at the contact point
    offset_col = torch.full_like(radius, racket.offset).unsqueeze(-1)
    arm_b = torch.cat((local_xy, offset_col), dim=-1)
    arm_w = torch.einsum("nij,nj->ni", rot1, arm_b)
    omega_w = torch.einsum("nij,nj->ni", rot1, omega)
    v_point = vel + torch.linalg.cross(omega_w, arm_w, dim=-1)
    u = ball_vel - v_point
    u_n = (u * n1).sum(-1)

    contact = (d0 > 0) & (d1 < ball_radius) & (u_n < 0) & (radius <= racket.outer_radius)
    e = torch.where(radius <= racket.sweet_radius, e_sweet, e_outer)

    inv_mb = 1.0 / ball_mass
    if reaction:
        ix, iy = inertia[0], inertia[1]
        rot_term = arm_b[:, 1] ** 2 / ix + arm_b[:, 0] ** 2 / iy  # (r x n)^T J^-1 (r x n), n = body z
        k_n = inv_mb + 1.0 / quad.mass + rot_term
    else:
        k_n = inv_mb
    j_n = torch.where(contact, -(1.0 + e) * u_n / k_n, torch.zeros_like(u_n))
    impulse = j_n.unsqueeze(-1) * n1  # on the ball, world frame

    if racket.friction > 0:
        u_t = u - u_n.unsqueeze(-1) * n1
        speed_t = torch.linalg.vector_norm(u_t, dim=-1)
        k_t = inv_mb + (1.0 / quad.mass if reaction else 0.0)
        j_t = torch.minimum(racket.friction * j_n, speed_t / k_t)
        impulse = impulse - (j_t / speed_t.clamp_min(1e-9)).unsqueeze(-1) * u_t

    ball_vel = ball_vel + impulse * inv_mb.unsqueeze(-1)
    if reaction:
        vel = vel - impulse / quad.mass
        impulse_b = torch.einsum("nij,ni->nj", rot1, impulse)
        omega = omega - torch.linalg.cross(arm_b, impulse_b, dim=-1) / inertia
    # push the ball out of the racket: reflect the penetration, scaled by e (outgoing speed ratio)
    depth = (ball_radius - d1).clamp_min(0.0) * (1.0 + e)
    ball_pos = ball_pos1 + torch.where(contact, depth, torch.zeros_like(depth)).unsqueeze(-1) * n1

    world_point = centre1 + torch.einsum("nij,nj->ni", rot1[:, :, :2], local_xy)
    zero = torch.zeros_like(radius)
    return (
        ball_pos,
        ball_vel,
        vel,
        omega,
        contact,
        local_xy * contact.unsqueeze(-1),
        torch.where(contact, radius, zero),
        torch.where(contact, -u_n, zero),
        torch.where(contact, e, zero),
        world_point * contact.unsqueeze(-1),
    )
