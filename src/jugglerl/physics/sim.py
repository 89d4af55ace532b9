"""Pure reset/step functions of the batched simulator, with optional ``torch.compile``.

``step(state, command, params)`` advances every env by one control period (``params.substeps``
physics sub-steps). Per sub-step: rate PID -> mixer -> rotor lag -> rigid body -> ball -> contact.
Device and dtype follow the state tensors.

Internally the step transposes the state to component-major "rows" (a (3, N) tensor per 3-vector
field), runs the sub-steps there and transposes back, so the public :class:`SimState` keeps its
(N, ...) fields. See ``docs/physics.md`` for the model and ``BENCHMARKS.md`` for speed.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from jugglerl.params import SimParams
from jugglerl.physics.ball import ball_drag_k, ball_step_rows
from jugglerl.physics.consts import Consts, consts
from jugglerl.physics.fused import step_components
from jugglerl.physics.quadrotor import hover_rotor_speed, rigid_body_rows, step_lag
from jugglerl.physics.racket import EVENT_ROWS, body_coords_rows, contact_env, contact_gathered, contact_masked
from jugglerl.physics.rate_controller import rate_control_rows, thrust_split
from jugglerl.physics.rotations import quat_rows_to_matrix
from jugglerl.physics.state import ContactEvents, SimState

StepFn = Callable[[SimState, torch.Tensor], tuple[SimState, ContactEvents]]


def _per_env(value: float | torch.Tensor | None, default: float, n: int, like: torch.Tensor) -> torch.Tensor:
    if value is None:
        value = default
    t = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    if t.dim() == 0:
        return t.expand(n).clone()
    if t.shape != (n,):
        raise ValueError(f"per-env value must be a scalar or have shape ({n},) (got {tuple(t.shape)})")
    return t.clone()


def reset(
    params: SimParams,
    pos: torch.Tensor,
    ball_pos: torch.Tensor,
    ball_vel: torch.Tensor | None = None,
    quat: torch.Tensor | None = None,
    e_sweet: float | torch.Tensor | None = None,
    e_outer: float | torch.Tensor | None = None,
    ball_mass: float | torch.Tensor | None = None,
    motor_time_constant: torch.Tensor | None = None,
    thrust_scale: torch.Tensor | None = None,
) -> SimState:
    """A hovering, motionless drone at ``pos`` (N, 3) and a ball at ``ball_pos`` (N, 3).

    The drone is level unless ``quat`` (N, 4) is given. Rotors spin at the hover speed, so a hover
    command (thrust m g, zero rates) holds the state. ``ball_vel`` (N, 3) defaults to rest;
    ``e_sweet``/``e_outer``/``ball_mass`` are scalars or (N,) tensors (defaults from params).
    ``motor_time_constant`` (s) and ``thrust_scale`` are optional (N,) tensors of per-env airframe
    perturbations (None: the nominal airframe, ``SimState`` docs). Device and dtype follow ``pos``.
    """
    if pos.dim() != 2 or pos.shape[1] != 3:
        raise ValueError(f"reset: pos must have shape (N, 3) (got {tuple(pos.shape)})")
    n = pos.shape[0]
    if ball_pos.shape != pos.shape:
        raise ValueError(f"reset: ball_pos must have shape ({n}, 3) (got {tuple(ball_pos.shape)})")
    zeros3 = torch.zeros_like(pos)
    if quat is None:
        quat = torch.zeros(n, 4, dtype=pos.dtype, device=pos.device)
        quat[:, 0] = 1.0
    rotor = torch.full((n, 4), hover_rotor_speed(params.quad), dtype=pos.dtype, device=pos.device)
    for name, value in (("ball_mass", ball_mass), ("e_sweet", e_sweet), ("e_outer", e_outer)):
        if isinstance(value, (int, float)):  # tensors are not checked here (that would sync a GPU)
            ok = value > 0 if name == "ball_mass" else 0.0 <= value <= 1.0
            if not ok:
                allowed = "> 0" if name == "ball_mass" else "in [0, 1]"
                raise ValueError(f"reset: {name} must be {allowed} (got {value!r})")
    mass = _per_env(ball_mass, params.ball.mass, n, pos)
    e_s = _per_env(e_sweet, params.racket.e_sweet, n, pos)
    e_o = _per_env(e_outer, params.racket.e_outer, n, pos)
    return SimState(
        pos=pos.clone(),
        quat=quat.to(dtype=pos.dtype).clone(),
        vel=zeros3.clone(),
        omega=zeros3.clone(),
        rotor_speed=rotor,
        ball_pos=ball_pos.to(dtype=pos.dtype).clone(),
        ball_vel=zeros3.clone() if ball_vel is None else ball_vel.to(dtype=pos.dtype).clone(),
        rate_integral=zeros3.clone(),
        rate_filtered=zeros3.clone(),
        e_sweet=e_s,
        e_outer=e_o,
        ball_mass=mass,
        motor_time_constant=None if motor_time_constant is None else _per_env(motor_time_constant, 0.0, n, pos),
        thrust_scale=None if thrust_scale is None else _per_env(thrust_scale, 1.0, n, pos),
    )


def _rows(x: torch.Tensor) -> torch.Tensor:
    """(N, K) -> (K, N) contiguous; free when ``x`` is already a transposed view (as step returns)."""
    t = x.T
    return t if t.is_contiguous() else torch.stack(x.unbind(1))


def _step_rows(
    params: SimParams,
    c: Consts,
    rows: tuple[torch.Tensor, ...],
    per_env: tuple[torch.Tensor, ...],
    command: torch.Tensor,
    gather_contacts: bool,
) -> tuple[tuple[torch.Tensor, ...], torch.Tensor, torch.Tensor]:
    """Tensor-only step in rows layout (what ``torch.compile`` sees).

    rows: (pos, quat, vel, omega, rotor_speed, ball_pos, ball_vel, rate_integral, rate_filtered) as
    contiguous (K, N) tensors; per_env: (e_sweet, e_outer, ball_mass, motor_time_constant,
    thrust_scale), (N,) each (the last two may be None); command: (4, N) CTBR rows.
    ``gather_contacts`` selects the eager-CPU contact driver (data-dependent shapes) instead of the
    masked one. Returns (new rows, events (S, 9, N), contact (N, S) bool).
    """
    p, q, v, w, r, bp, bv, integ, filt = rows
    e_sweet, e_outer, ball_mass, motor_tc, thrust_scale = per_env
    quad, dt, n_sub = params.quad, params.dt, params.substeps
    base, headroom = thrust_split(command[0] if thrust_scale is None else command[0] * thrust_scale, quad)
    lag = step_lag(params, motor_tc)
    rate_cmd = command[1:]
    env = contact_env(e_sweet, e_outer, ball_mass, params)
    k_drag = ball_drag_k(params.ball, ball_mass) if params.ball_drag else None

    rot = quat_rows_to_matrix(q, c.quat_from_outer)
    loc = body_coords_rows(bp, p, rot)
    if gather_contacts:
        ev = p.new_zeros(n_sub, EVENT_ROWS, p.shape[1])
    else:
        events = []
    for k in range(n_sub):
        rotor_cmd, integ, filt, prods = rate_control_rows(rate_cmd, w, integ, filt, base, headroom, params, c)
        p, q, v, w, r = rigid_body_rows(p, q, v, w, r, rotor_cmd, rot, prods, params, c, lag)
        rot = quat_rows_to_matrix(q, c.quat_from_outer)
        bp, bv = ball_step_rows(bp, bv, k_drag, c.gravity, dt)
        if gather_contacts:
            bp, bv, v, w, loc = contact_gathered(loc, bp, bv, p, rot, v, w, env, params, ev[k])
        else:
            bp, bv, v, w, loc, e_k = contact_masked(loc, bp, bv, p, rot, v, w, env, params)
            events.append(e_k)
    if not gather_contacts:
        ev = torch.stack(events)  # (S, 9, N)
    return (p, q, v, w, r, bp, bv, integ, filt), ev, (ev[:, 0] > 0.5).T


def _state_rows(state: SimState) -> tuple[tuple[torch.Tensor, ...], tuple[torch.Tensor, ...]]:
    rows = tuple(_rows(x) for x in (state.pos, state.quat, state.vel, state.omega, state.rotor_speed,
                                   state.ball_pos, state.ball_vel, state.rate_integral, state.rate_filtered))
    return rows, (state.e_sweet, state.e_outer, state.ball_mass, state.motor_time_constant, state.thrust_scale)


def _wrap(
    rows: tuple[torch.Tensor, ...], per_env: tuple[torch.Tensor, ...], ev: torch.Tensor, contact: torch.Tensor
) -> tuple[SimState, ContactEvents]:
    state = SimState(*(x.T for x in rows), *per_env)
    events = ContactEvents(contact, ev[:, 1:3].permute(2, 0, 1), ev[:, 3].T, ev[:, 4].T, ev[:, 5].T,
                           ev[:, 6:9].permute(2, 0, 1))
    return state, events


def _check_command(state: SimState, command: torch.Tensor) -> None:
    if command.shape != (state.num_envs, 4):
        raise ValueError(f"step: command must have shape ({state.num_envs}, 4) (got {tuple(command.shape)})")


def step(state: SimState, command: torch.Tensor, params: SimParams) -> tuple[SimState, ContactEvents]:
    """Advance one control period.

    command: (N, 4) CTBR = [collective thrust (N), roll rate, pitch rate, yaw rate (rad/s, body)].
    Returns the new state and the contact events of every sub-step ((N, S, ...) tensors).
    The returned (N, K) tensors are transposed views of the simulator's component-major storage
    (``x.T`` is contiguous): use ``reshape`` rather than ``view`` on them.
    """
    _check_command(state, command)
    c = consts(params, state.device, state.dtype)
    rows, per_env = _state_rows(state)
    cmd = _rows(command.to(state.dtype))
    gather = state.device.type == "cpu"
    if torch.is_inference_mode_enabled() or any(t is not None and t.requires_grad for t in (*rows, *per_env, cmd)):
        out_rows, ev, contact = _step_rows(params, c, rows, per_env, cmd, gather)
        return _wrap(out_rows, per_env, ev, contact)
    # The ~300 small ops of a step run ~15 % faster in inference mode (no autograd dispatch). Inference
    # tensors cannot be updated in place or saved for backward outside it, so the results are copied
    # out once (one packed copy of the state rows and one of the events) as ordinary tensors.
    with torch.inference_mode():
        out_rows, ev, _ = _step_rows(params, c, rows, per_env, cmd, gather)
    packed = torch.cat(out_rows)
    sizes = [x.shape[0] for x in out_rows]
    ev = ev.clone()
    return _wrap(tuple(packed.split(sizes)), per_env, ev, (ev[:, 0] > 0.5).T)


_COMPILED: dict[tuple, Callable] = {}

COMPILE_OPTIONS_CPU: dict[str, object] = {"cpp_wrapper": True, "max_fusion_size": 1024}
"""Inductor options for CPU: a C++ wrapper (no per-call Python buffer allocation) and one fused loop
per control step (the default fusion limit splits it into ~4 loops that pass state through memory)."""


def make_step(params: SimParams, compiled: bool = False) -> StepFn:
    """``fn(state, command) -> (state, events)`` for fixed params; ``compiled`` wraps it in torch.compile.

    Compiled functions are cached per (params, num_envs, device, dtype, torch threads): a new batch
    shape gets its own compiled graph (``dynamic=False``, one graph without breaks) instead of
    recompiling a shared one. The first call for a new key compiles (30-60 s on a 2-core CPU; Inductor's
    on-disk cache makes later processes faster). The compiled path runs :mod:`jugglerl.physics.fused`
    (the same equations written per component, which Inductor fuses into one loop) unless the rotors
    have a thrust spread (``QuadParams.rotor_thrust_scale``), which only the rows implementation has.
    """
    if not compiled:
        return lambda state, command: step(state, command, params)

    def run(state: SimState, command: torch.Tensor) -> tuple[SimState, ContactEvents]:
        _check_command(state, command)
        key = (params, state.num_envs, str(state.device), state.dtype, torch.get_num_threads())
        fn = _COMPILED.get(key)
        if fn is None:
            c = consts(params, state.device, state.dtype)

            if params.quad.rotor_thrust_scale == (1.0, 1.0, 1.0, 1.0):

                def rows_step(rows: tuple, per_env: tuple, cmd: torch.Tensor) -> tuple:
                    return step_components(params, c, rows, per_env, cmd)[:2]
            else:  # a per-rotor thrust spread is only in the rows implementation

                def rows_step(rows: tuple, per_env: tuple, cmd: torch.Tensor) -> tuple:
                    return _step_rows(params, c, rows, per_env, cmd, False)[:2]

            options = COMPILE_OPTIONS_CPU if state.device.type == "cpu" else None
            keep_tensor_guards = getattr(torch.compiler, "keep_tensor_guards_unsafe", None)
            if keep_tensor_guards is not None:  # params/consts are fixed per cache key: only guard tensors
                options = {**(options or {}), "guard_filter_fn": keep_tensor_guards}
            fn = torch.compile(rows_step, dynamic=False, fullgraph=True, options=options)
            _COMPILED[key] = fn
        rows, per_env = _state_rows(state)
        out_rows, ev = fn(rows, per_env, _rows(command.to(state.dtype)))
        contact = (ev[:, 0] > 0.5).T  # outside the graph: Inductor writes bool outputs with scalar loops
        return _wrap(out_rows, per_env, ev, contact)

    return run
