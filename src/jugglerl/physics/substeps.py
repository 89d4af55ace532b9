"""One control step of the simulator as equations over vectors: the sub-step loop both step layouts run.

Per sub-step: rate PID -> mixer -> rotor lag -> rigid body -> attitude -> ball -> contact, each a
function of :mod:`rate_controller`, :mod:`quadrotor`, :mod:`rotations`, :mod:`ball` and
:mod:`racket` that takes vectors in either layout of :mod:`jugglerl.physics.vec`. The eager step
(``sim.step``, ``packed``'s eager step) calls :func:`step_vectors` with (K, N) rows tensors, the compiled step
(``fused.step_components``) with Comps of (N,) tensors; the equations exist once.
"""

from __future__ import annotations

import torch

from jugglerl.params import SimParams
from jugglerl.physics.ball import ball_drag_k, ball_step_rows
from jugglerl.physics.consts import Consts
from jugglerl.physics.quadrotor import rigid_body_rows, step_lag
from jugglerl.physics.racket import EVENT_ROWS, body_coords_rows, contact_env, contact_gathered, contact_masked
from jugglerl.physics.rate_controller import rate_control_rows, thrust_split
from jugglerl.physics.rotations import quat_rows_to_matrix
from jugglerl.physics.vec import Comps, Vec


def step_vectors(
    params: SimParams,
    c: Consts,
    vectors: tuple[Vec, ...],
    per_env: tuple[torch.Tensor | None, ...],
    command: Vec,
    gather_contacts: bool,
    events_out: torch.Tensor | None = None,
) -> tuple[tuple[Vec, ...], torch.Tensor, torch.Tensor]:
    """Advance every env by one control period (``params.substeps`` sub-steps).

    vectors: (pos, quat, vel, omega, rotor_speed, ball_pos, ball_vel, rate_integral, rate_filtered),
    each K rows of N values in one layout, with ``c`` the constants of that layout; per_env:
    (e_sweet, e_outer, ball_mass, motor_time_constant, thrust_scale), (N,) tensors (the last two may
    be None); command: 4 rows of CTBR. ``gather_contacts`` selects the eager-CPU contact driver
    (rows tensors only; data-dependent shapes) instead of the masked one; it writes the events into
    ``events_out`` (a zeroed (S, 9, N) tensor) when given.
    Returns (new vectors, events (S, 9, N) tensor, contact (N, S) bool).
    """
    p, q, v, w, r, bp, bv, integ, filt = vectors
    e_sweet, e_outer, ball_mass, motor_tc, thrust_scale = per_env
    quad, dt, n_sub = params.quad, params.dt, params.substeps
    base, headroom = thrust_split(command[0] if thrust_scale is None else command[0] * thrust_scale, quad)
    lag = step_lag(params, motor_tc)
    rate_cmd = command[1:]
    env = contact_env(e_sweet, e_outer, ball_mass, params, like=command)
    k_drag = ball_drag_k(params.ball, ball_mass) if params.ball_drag else None

    rot = quat_rows_to_matrix(q, c.quat_from_outer)
    loc = body_coords_rows(bp, p, rot)
    if gather_contacts:
        ev = p.new_zeros(n_sub, EVENT_ROWS, p.shape[1]) if events_out is None else events_out
    else:
        events = []
    for k in range(n_sub):
        rotor_cmd, integ, filt, prods = rate_control_rows(rate_cmd, w, integ, filt, base, headroom, params, c)
        p, q, v, w, r = rigid_body_rows(p, q, v, w, r, rotor_cmd, rot, prods, params, c, lag)
        rot = quat_rows_to_matrix(q, c.quat_from_outer)
        bp, bv = ball_step_rows(bp, bv, k_drag, c.gravity, dt)
        if gather_contacts:
            bp, bv, v, w, loc = contact_gathered(loc, bp, bv, p, rot, v, w, env, params, c, ev[k])
        else:
            bp, bv, v, w, loc, e_k = contact_masked(loc, bp, bv, p, rot, v, w, env, params, c)
            events.append(e_k)
    if not gather_contacts:  # (S, 9, N); components: one stack of all S * 9 (the graph writes each once)
        if type(events[0]) is Comps:
            ev = torch.stack([x for e_k in events for x in e_k]).view(n_sub, EVENT_ROWS, -1)
        else:
            ev = torch.stack(events)
    return (p, q, v, w, r, bp, bv, integ, filt), ev, (ev[:, 0] > 0.5).T
