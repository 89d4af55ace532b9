"""Pure reset/step functions of the batched simulator, with optional ``torch.compile``.

``step(state, command, params)`` advances every env by one control period (``params.substeps``
physics sub-steps). Per sub-step: rate PID -> mixer -> rotor lag -> rigid body -> ball -> contact.
Device and dtype follow the state tensors.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from jugglerl.params import SimParams
from jugglerl.physics.ball import ball_drag_k, ball_step
from jugglerl.physics.quadrotor import hover_rotor_speed, rigid_body_step
from jugglerl.physics.racket import racket_contact
from jugglerl.physics.rate_controller import (
    control_constants,
    mix,
    rate_pid,
    rotor_speed_command,
)
from jugglerl.physics.rotations import quat_to_matrix
from jugglerl.physics.state import ContactEvents, SimState


def _per_env(value: float | torch.Tensor | None, default: float, n: int, like: torch.Tensor) -> torch.Tensor:
    if value is None:
        value = default
    t = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    return t.expand(n).clone() if t.dim() == 0 else t.clone()


def reset(
    params: SimParams,
    pos: torch.Tensor,
    ball_pos: torch.Tensor,
    ball_vel: torch.Tensor | None = None,
    quat: torch.Tensor | None = None,
    e_sweet: float | torch.Tensor | None = None,
    e_outer: float | torch.Tensor | None = None,
    ball_mass: float | torch.Tensor | None = None,
) -> SimState:
    """A hovering, level, motionless drone at ``pos`` (N, 3) and a ball at ``ball_pos`` (N, 3).

    Rotors spin at the hover speed, so a hover command (thrust m g, zero rates) holds the state.
    ``e_sweet``/``e_outer``/``ball_mass`` are scalars or (N,) tensors (defaults from params).
    Device and dtype follow ``pos``.
    """
    n = pos.shape[0]
    zeros3 = torch.zeros_like(pos)
    if quat is None:
        quat = torch.zeros(n, 4, dtype=pos.dtype, device=pos.device)
        quat[:, 0] = 1.0
    rotor = torch.full((n, 4), hover_rotor_speed(params.quad), dtype=pos.dtype, device=pos.device)
    return SimState(
        pos=pos.clone(),
        quat=quat.clone(),
        vel=zeros3.clone(),
        omega=zeros3.clone(),
        rotor_speed=rotor,
        ball_pos=ball_pos.clone(),
        ball_vel=zeros3.clone() if ball_vel is None else ball_vel.clone(),
        rate_integral=zeros3.clone(),
        rate_filtered=zeros3.clone(),
        e_sweet=_per_env(e_sweet, params.racket.e_sweet, n, pos),
        e_outer=_per_env(e_outer, params.racket.e_outer, n, pos),
        ball_mass=_per_env(ball_mass, params.ball.mass, n, pos),
    )


def step(state: SimState, command: torch.Tensor, params: SimParams) -> tuple[SimState, ContactEvents]:
    """Advance one control period.

    command: (N, 4) CTBR = [collective thrust (N), roll rate, pitch rate, yaw rate (rad/s, body)].
    Returns the new state and the contact events of every sub-step.
    """
    quad, dt = params.quad, params.dt
    c = control_constants(quad, params.controller, state.pos.device, state.pos.dtype)
    thrust, rate_cmd = command[:, 0], command[:, 1:]
    k_drag = ball_drag_k(params.ball, state.ball_mass) if params.ball_drag else None

    pos, quat, vel, omega, rotor = state.pos, state.quat, state.vel, state.omega, state.rotor_speed
    bpos, bvel = state.ball_pos, state.ball_vel
    integral, filtered = state.rate_integral, state.rate_filtered
    rot = quat_to_matrix(quat)
    events: list[tuple[torch.Tensor, ...]] = []
    for _ in range(params.substeps):
        torque, integral, filtered = rate_pid(rate_cmd, omega, integral, filtered, params.controller, c, dt)
        rotor_cmd = rotor_speed_command(mix(thrust, torque, quad, c), quad)
        pos0, rot0, bpos0 = pos, rot, bpos
        pos, quat, vel, omega, rotor = rigid_body_step(pos, quat, vel, omega, rotor, rotor_cmd, rot, quad, c, dt)
        rot = quat_to_matrix(quat)
        bpos, bvel = ball_step(bpos, bvel, k_drag, quad.gravity, dt)
        bpos, bvel, vel, omega, *ev = racket_contact(
            bpos0, bpos, bvel, pos0, rot0, pos, rot, vel, omega, state.e_sweet, state.e_outer,
            state.ball_mass, params.ball.radius, params.racket, quad, c.inertia, params.ball_reaction,
        )
        events.append(tuple(ev))

    new_state = SimState(
        pos=pos, quat=quat, vel=vel, omega=omega, rotor_speed=rotor, ball_pos=bpos, ball_vel=bvel,
        rate_integral=integral, rate_filtered=filtered, e_sweet=state.e_sweet, e_outer=state.e_outer,
        ball_mass=state.ball_mass,
    )
    contact, local_xy, radius, speed, e, world = (torch.stack(x, dim=1) for x in zip(*events, strict=True))
    return new_state, ContactEvents(contact, local_xy, radius, speed, e, world)


_COMPILED: dict[tuple, Callable] = {}


def make_step(
    params: SimParams, compiled: bool = False
) -> Callable[[SimState, torch.Tensor], tuple[SimState, ContactEvents]]:
    """``fn(state, command) -> (state, events)`` for fixed params; ``compiled`` wraps it in torch.compile.

    Compiled functions are cached per (params, num_envs, device, dtype): a new batch shape gets its own
    compiled graph instead of triggering recompilation of a shared one.
    """
    if not compiled:
        return lambda state, command: step(state, command, params)

    def run(state: SimState, command: torch.Tensor) -> tuple[SimState, ContactEvents]:
        key = (params, state.num_envs, str(state.device), state.dtype)
        fn = _COMPILED.get(key)
        if fn is None:
            fn = torch.compile(lambda s, u: step(s, u, params), dynamic=False, fullgraph=False)
            _COMPILED[key] = fn
        return fn(state, command)

    return run
