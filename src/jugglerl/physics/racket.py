"""Ball-racket impact: swept detection within a sub-step and a two-body impulse.

Detection (no tunnelling): the ball centre's height above the racket plane is evaluated at the start
(d0) and end (d1) of the sub-step, each in its own racket pose (body-frame coordinates
``loc = R^T (p_ball - p_drone)``, carried from one sub-step to the next). An impact happens when the
ball started above the plane (d0 > 0), ends closer than its radius (d1 < r) while approaching
(relative normal speed u_n < 0), and the contact point, interpolated at the time of impact
s = (d0 - r) / (d0 - d1), lies within the racket's outer radius. Because the test uses the swept
segment, relative speeds far above 15 m/s (7.5 cm per 5 ms sub-step) are caught.

Impulse: with contact arm r (CoG -> contact point, body frame (x, y, offset)), normal n (body z) and
relative velocity u = v_ball - (v + omega x r), the normal impulse is j = -(1 + e) u_n / k with the
effective inverse mass k = 1/m_ball + 1/m + (r x n)^T J^-1 (r x n) = 1/m_ball + 1/m + y^2/J_x + x^2/J_y.
The drone receives -j n (linear and angular). Optional Coulomb friction uses an impulse
min(mu j, |u_t| / k_t), k_t = 1/m_ball + 1/m (the rotational part of the tangential effective mass
is neglected, see docs/physics.md). Restitution depends on the contact radius: e_sweet inside
``sweet_radius`` (inclusive), e_outer in the annulus up to ``outer_radius``; by default these are
drop-test values (``RacketParams.restitution_meaning``), converted to the impulse's own coefficient by
:func:`restitution_factor`.

The equations (:func:`resolve_contacts`, :func:`friction_impulse`, :func:`body_coords_rows`) take
vectors in either layout of :mod:`jugglerl.physics.vec`. Two drivers share them, so they give the
same numbers: :func:`contact_masked` runs them on every env with a 0/1 float mask (fixed shapes, no
host sync: the compiled step on components, and the eager step on CUDA); :func:`contact_gathered`
(eager CPU, rows tensors) first finds the few envs whose ball crossed the racket plane, gathers
them, resolves only those and scatters the result back.
"""

from __future__ import annotations

import torch

from jugglerl.params import SimParams
from jugglerl.physics.consts import Consts
from jugglerl.physics.vec import Vec, cat, stack

EVENT_ROWS = 9
"""Rows of the per-sub-step event tensor: contact, x, y, radius, speed, e, world x, y, z."""


def body_coords_rows(ball_pos: Vec, pos: Vec, rot: Vec) -> Vec:
    """R^T (ball_pos - pos): (3, N) ball centre in body coordinates (from the CoG). rot: (9, N)."""
    rel = ball_pos - pos
    return torch.addcmul(torch.addcmul(rot[0:3] * rel[0], rot[3:6], rel[1]), rot[6:9], rel[2])


def restitution_factor(e: torch.Tensor, k_n: torch.Tensor, inv_mb: torch.Tensor, params: SimParams) -> torch.Tensor:
    """1 + e_intrinsic, the factor of the normal impulse j = (1 + e_intrinsic) u_n / k_n (any shape).

    ``e`` is the zone's restitution in the meaning of ``RacketParams.restitution_meaning``. For
    'drop_test' (the paper's measurement on a free, hovering drone) the impulse is chosen so that the
    ball leaves an unpowered drone at rest with speed ratio exactly e at that contact point:
    1 + e_intrinsic = (1 + e) m_ball k_n, i.e. e_intrinsic = e + (1 + e) mu with mu = m_ball k_n - 1
    (0.82 -> 0.898 for the 47 g ball at the centre; values of e above (1 - mu) / (1 + mu) ~ 0.917
    imply an energy-adding racket). For 'intrinsic', or when the drone ignores impacts, it is 1 + e.
    """
    if params.ball_reaction and params.racket.restitution_meaning == "drop_test":
        return (1.0 + e) * k_n / inv_mb
    return e + 1.0


def resolve_contacts(
    loc0: Vec,
    loc1: Vec,
    ball_pos: Vec,
    ball_vel: Vec,
    pos: Vec,
    rot: Vec,
    vel: Vec,
    omega: Vec,
    env: torch.Tensor,
    params: SimParams,
    c: Consts,
    prefiltered: bool = False,
) -> tuple[Vec, Vec, Vec, Vec, torch.Tensor, Vec]:
    """Impact test and impulse for n envs (pure; n = N or a gathered subset).

    loc0, loc1: (3, n) ball in body coordinates at the sub-step start and end; ball_pos, ball_vel:
    (3, n) world after free flight; pos (3, n), rot (9, n), vel (3, n) world and omega (3, n) body:
    the drone at the sub-step end. env: (4, n) per-env constants from :func:`contact_env`; ``c``: the
    constants of the vectors' layout.
    ``prefiltered``: every env already started above the racket plane and ended within a ball radius
    of it (the gathered candidates), so those two tests are skipped.

    Returns (ball_pos, ball_vel, vel, omega, depth (n,), events (9, n)): ``depth`` is how far the ball
    was pushed out along the normal (add it to loc1[2]); event rows are contact 0/1, contact x, y on
    the racket, radius, approach speed, restitution, world contact point x, y, z (zero if no contact).
    """
    racket, ball_r = params.racket, params.ball.radius
    ix, iy = params.quad.inertia[0], params.quad.inertia[1]
    off = racket.offset
    e_sweet, e_outer, inv_mb, inv_k_lin = env  # a (4, n) tensor unbinds, a Comps yields its components
    z0, z1 = loc0[2], loc1[2]
    above = z0 - off  # d0
    pen = (off + ball_r) - z1  # r - d1
    s = ((above - ball_r) / (z0 - z1).clamp_min(1e-9)).clamp(0.0, 1.0)
    xy = torch.addcmul(loc0[:2], loc1[:2] - loc0[:2], s)  # contact point at the time of impact
    radius = torch.linalg.vecdot(xy, xy, dim=0).sqrt()
    normal = rot[2::3]
    # relative normal velocity at the time of impact: ball_vel is the end-of-sub-step velocity, so add back
    # the gravity of the (1 - s) dt after the impact (otherwise bounces gain ~(1 + e) g (1 - s) dt of speed)
    u_n = torch.linalg.vecdot(ball_vel - vel, normal, dim=0)
    u_n = torch.addcmul(u_n, normal[2], (1.0 - s) * (params.quad.gravity * params.dt))
    u_n = torch.addcmul(torch.addcmul(u_n, omega[0], xy[1], value=-1.0), omega[1], xy[0])
    cond = torch.minimum(-u_n, racket.outer_radius - radius)
    if not prefiltered:
        cond = torch.minimum(torch.minimum(above, pen), cond)
    mask = (cond > 0).to(u_n.dtype)
    e = torch.where(radius <= racket.sweet_radius, e_sweet, e_outer)
    if params.ball_reaction:
        sq = xy * xy
        k_n = torch.add(inv_k_lin, sq[0], alpha=1.0 / iy).add_(sq[1], alpha=1.0 / ix)
    else:
        k_n = inv_k_lin
    ep1 = restitution_factor(e, k_n, inv_mb, params)
    j_neg = ep1 * u_n * mask / k_n  # = -j <= 0: the impulse on the ball is -j_neg n

    if racket.friction > 0:
        ball_vel, vel, omega = friction_impulse(ball_vel - vel, rot, omega, xy, j_neg, inv_mb, ball_vel,
                                                 vel, params, c)
    ball_vel = torch.addcmul(ball_vel, normal, j_neg * inv_mb, value=-1.0)
    if params.ball_reaction:
        vel = torch.addcmul(vel, normal, j_neg, value=1.0 / params.quad.mass)
        # omega -= J^-1 (r x (0, 0, j)) = J^-1 (y j, -x j, 0)
        omega = cat((torch.addcmul(omega[:2], xy.flip(0), j_neg * c.inv_inertia_xy), omega[2:]))
    # push the ball out of the racket: reflect the penetration, scaled by e (outgoing speed ratio)
    depth = pen.clamp_min(0.0) * ep1 * mask
    ball_pos = torch.addcmul(ball_pos, normal, depth)

    world = torch.addcmul(torch.addcmul(torch.add(pos, normal, alpha=off), rot[0::3], xy[0]), rot[1::3], xy[1])
    events = cat((mask, xy, radius, -u_n, e, world))
    return ball_pos, ball_vel, vel, omega, depth, events * mask


def contact_env(
    e_sweet: torch.Tensor, e_outer: torch.Tensor, ball_mass: torch.Tensor, params: SimParams, like: Vec | None = None
) -> Vec:
    """(4, N) per-env contact constants: e_sweet, e_outer, 1/m_ball, 1/m_ball + 1/m (or 1/m_ball when
    the drone ignores impacts), in the layout of ``like`` (default rows: one (4, N) tensor, which the
    gathered driver indexes at once; a Comps keeps the compiled graph from materialising it). Built once
    per control step."""
    inv_mb = ball_mass.reciprocal()
    inv_k_lin = inv_mb + 1.0 / params.quad.mass if params.ball_reaction else inv_mb
    return stack((e_sweet, e_outer, inv_mb, inv_k_lin), like=like)


def contact_masked(
    loc0: Vec, ball_pos: Vec, ball_vel: Vec, pos: Vec, rot: Vec, vel: Vec, omega: Vec, env: torch.Tensor,
    params: SimParams, c: Consts,
) -> tuple[Vec, Vec, Vec, Vec, Vec, Vec]:
    """Branch-free contact for all N envs (either layout). Shapes as :func:`resolve_contacts` with n = N.
    Returns (ball_pos, ball_vel, vel, omega, loc1, events)."""
    loc1 = body_coords_rows(ball_pos, pos, rot)
    ball_pos, ball_vel, vel, omega, depth, events = resolve_contacts(
        loc0, loc1, ball_pos, ball_vel, pos, rot, vel, omega, env, params, c
    )
    loc1 = cat((loc1[:2], loc1[2] + depth))
    return ball_pos, ball_vel, vel, omega, loc1, events


def contact_gathered(
    loc0: torch.Tensor, ball_pos: torch.Tensor, ball_vel: torch.Tensor, pos: torch.Tensor, rot: torch.Tensor,
    vel: torch.Tensor, omega: torch.Tensor, env: torch.Tensor, params: SimParams, c: Consts,
    events_out: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Eager contact on the candidate envs only (rows tensors; data-dependent shapes; host sync, cheap on CPU).

    Candidates are the envs whose ball centre started above the racket plane and ended within a
    radius of it, a superset of the impacts. ``ball_pos``, ``ball_vel``, ``vel`` and ``omega`` must be
    fresh tensors: they are updated in place. ``events_out`` (9, N) receives the candidates' events
    (other columns untouched). Returns (ball_pos, ball_vel, vel, omega, loc1).
    """
    off = params.racket.offset
    loc1 = body_coords_rows(ball_pos, pos, rot)
    cand = torch.minimum(loc0[2] - off, (off + params.ball.radius) - loc1[2]) > 0
    idx = cand.nonzero().squeeze(1)
    if idx.numel() == 0:
        return ball_pos, ball_vel, vel, omega, loc1
    sub = [t.index_select(1, idx) for t in (loc0, loc1, ball_pos, ball_vel, pos, rot, vel, omega, env)]
    bp, bv, v, w, depth, ev = resolve_contacts(*sub, params, c, prefiltered=True)
    ball_pos.index_copy_(1, idx, bp)
    ball_vel.index_copy_(1, idx, bv)
    vel.index_copy_(1, idx, v)
    omega.index_copy_(1, idx, w)
    loc1[2].index_add_(0, idx, depth)
    events_out.index_copy_(1, idx, ev)
    return ball_pos, ball_vel, vel, omega, loc1


def friction_impulse(
    dv: Vec,
    rot: Vec,
    omega: Vec,
    xy: Vec,
    j_neg: torch.Tensor,
    inv_mb: torch.Tensor,
    ball_vel: Vec,
    vel: Vec,
    params: SimParams,
    c: Consts,
) -> tuple[Vec, Vec, Vec]:
    """Coulomb friction impulse (only built when ``racket.friction > 0``), either layout.

    dv: (3, n) ball minus drone velocity (world); rot: (9, n); omega: (3, n) body; xy: (2, n) contact
    point; j_neg, inv_mb: (n,); ball_vel, vel: (3, n) world. Returns (ball_vel, vel, omega).
    """
    off, mu = params.racket.offset, params.racket.friction
    m = params.quad.mass
    # tangential relative velocity in body coordinates: R^T dv - omega x (x, y, off)
    dvb = torch.addcmul(torch.addcmul(rot[0:3] * dv[0], rot[3:6], dv[1]), rot[6:9], dv[2])
    ut_x = dvb[0] - (omega[1] * off - omega[2] * xy[1])
    ut_y = dvb[1] - (omega[2] * xy[0] - omega[0] * off)
    speed_t = (ut_x * ut_x + ut_y * ut_y).sqrt()
    reaction = params.ball_reaction
    k_t = inv_mb + (1.0 / m if reaction else 0.0)
    j_t = torch.minimum(-mu * j_neg, speed_t / k_t)  # >= 0
    scale = j_t / speed_t.clamp_min(1e-9)
    imp_x, imp_y = -scale * ut_x, -scale * ut_y  # tangential impulse on the ball, body frame
    imp_w = rot[0::3] * imp_x + rot[1::3] * imp_y
    ball_vel = torch.addcmul(ball_vel, imp_w, inv_mb)
    if reaction:
        vel = vel - imp_w / m
        # omega -= J^-1 (r x i), r = (x, y, off), i = (imp_x, imp_y, 0)
        cross = stack((-off * imp_y, off * imp_x, xy[0] * imp_y - xy[1] * imp_x), like=omega)
        omega = omega - cross / c.inertia
    return ball_vel, vel, omega
