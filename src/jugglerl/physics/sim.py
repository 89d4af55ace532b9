"""Pure reset/step functions of the batched simulator, with optional ``torch.compile``.

``step(state, command, params)`` advances every env by one control period (``params.substeps``
physics sub-steps). Per sub-step: rate PID -> mixer -> rotor lag -> rigid body -> ball -> contact.
Device and dtype follow the state tensors.

Internally the step transposes the state to component-major "rows" (a (3, N) tensor per 3-vector
field), runs the sub-steps there and transposes back, so the public :class:`SimState` keeps its
(N, ...) fields. The sub-step loop and its equations (:mod:`jugglerl.physics.substeps`) are shared
with the compiled step, which runs them on the (N,) components of the same rows
(:mod:`jugglerl.physics.fused`). See ``docs/physics.md`` for the model and ``BENCHMARKS.md`` ("Simulator") for speed.
"""

from __future__ import annotations

import types
from collections.abc import Callable

import torch

from jugglerl.params import SimParams
from jugglerl.physics.consts import consts
from jugglerl.physics.fused import step_components
from jugglerl.physics.quadrotor import hover_rotor_speed
from jugglerl.physics.racket import EVENT_ROWS
from jugglerl.physics.state import ContactEvents, SimState
from jugglerl.physics.substeps import step_vectors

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


def to_rows(x: torch.Tensor) -> torch.Tensor:
    """(N, K) -> (K, N) contiguous (rows layout); free when ``x`` is already a transposed view (as step returns)."""
    t = x.T
    return t if t.is_contiguous() else torch.stack(x.unbind(1))


def state_to_rows(state: SimState) -> tuple[tuple[torch.Tensor, ...], tuple[torch.Tensor, ...]]:
    """``state`` in the rows layout of :func:`jugglerl.physics.substeps.step_vectors`: (rows, per_env) with rows
    (pos, quat, vel, omega, rotor_speed, ball_pos, ball_vel, rate_integral, rate_filtered) as contiguous (K, N)
    tensors and per_env (e_sweet, e_outer, ball_mass, motor_time_constant, thrust_scale), (N,) each or None."""
    rows = tuple(to_rows(x) for x in (state.pos, state.quat, state.vel, state.omega, state.rotor_speed,
                                   state.ball_pos, state.ball_vel, state.rate_integral, state.rate_filtered))
    return rows, (state.e_sweet, state.e_outer, state.ball_mass, state.motor_time_constant, state.thrust_scale)


def _wrap(
    rows: tuple[torch.Tensor, ...], per_env: tuple[torch.Tensor, ...], ev: torch.Tensor, contact: torch.Tensor
) -> tuple[SimState, ContactEvents]:
    return SimState(*(x.T for x in rows), *per_env), unpack_events(ev, contact)


def unpack_events(ev: torch.Tensor, contact: torch.Tensor) -> ContactEvents:
    """(S, 9, N) packed events and the (N, S) bool contact flag -> ContactEvents (views of ``ev``)."""
    return ContactEvents(contact, ev[:, 1:3].permute(2, 0, 1), ev[:, 3].T, ev[:, 4].T, ev[:, 5].T,
                         ev[:, 6:9].permute(2, 0, 1))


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
    rows, per_env = state_to_rows(state)
    cmd = to_rows(command.to(state.dtype))
    gather = state.device.type == "cpu"
    if torch.is_inference_mode_enabled() or any(t is not None and t.requires_grad for t in (*rows, *per_env, cmd)):
        out_rows, ev, contact = step_vectors(params, c, rows, per_env, cmd, gather)
        return _wrap(out_rows, per_env, ev, contact)
    # The ~300 small ops of a step run ~15 % faster in inference mode (no autograd dispatch). Inference
    # tensors cannot be updated in place or saved for backward outside it, so the results are copied
    # out once (one packed copy of the state rows, and one of the events where the masked contacts made
    # them) as ordinary tensors.
    # The gathered contacts write their events into an ordinary tensor made here (no copy of them after).
    ev_out = rows[0].new_zeros(params.substeps, EVENT_ROWS, state.num_envs) if gather else None
    with torch.inference_mode():
        out_rows, ev, _ = step_vectors(params, c, rows, per_env, cmd, gather, ev_out)
    packed = torch.cat(out_rows)
    sizes = [x.shape[0] for x in out_rows]
    if not gather:
        ev = ev.clone()
    return _wrap(tuple(packed.split(sizes)), per_env, ev, (ev[:, 0] > 0.5).T)


_COMPILED: dict[tuple, Callable] = {}

COMPILE_OPTIONS_CPU: dict[str, object] = {"cpp_wrapper": True, "max_fusion_size": 1024,
                                           "cpp.enable_floating_point_contract_flag": "fast"}
"""Inductor options for CPU: a C++ wrapper (no per-call Python buffer allocation), one fused loop
per control step (the default fusion limit splits it into ~4 loops that pass state through memory),
and multiply-adds contracted to FMA instructions (Inductor's default ``off`` keeps eager's separate
roundings; the compiled step only has to match eager to rounding, and ~800 of its ~1950 vector
operations per 8 envs and control step are multiplies, most feeding an add)."""


def _own_code(fn: Callable, name: str) -> Callable:
    """A copy of ``fn`` with a code object of its own (same body, closure and globals)."""
    code = fn.__code__.replace(co_name=name, co_qualname=name)
    return types.FunctionType(code, fn.__globals__, name, fn.__defaults__, fn.__closure__)


def _graph_key(state: SimState) -> tuple:
    """What a compiled graph is specialised to besides the params: batch size, device, dtype, torch
    threads, and which optional per-env fields are set (the guard filter below drops Dynamo's guard on
    an input being None, so a graph traced without ``motor_time_constant`` would ignore one passed later)."""
    return (state.num_envs, str(state.device), state.dtype, torch.get_num_threads(),
            state.motor_time_constant is None, state.thrust_scale is None)


def _compiled_graph(params: SimParams, state: SimState) -> Callable:
    """The compiled rows step for ``state``'s :func:`_graph_key` (batch size, device, dtype, torch threads,
    optional fields set), shared by every ``make_step`` closure with equal params (``_COMPILED``)."""
    key = (params, *_graph_key(state))
    fn = _COMPILED.get(key)
    if fn is None:
        c = consts(params, state.device, state.dtype)

        def rows_step(rows: tuple, per_env: tuple, cmd: torch.Tensor) -> tuple:
            return step_components(params, c, rows, per_env, cmd)[:2]

        fn = _COMPILED[key] = compile_step_graph(rows_step, f"rows_step_{len(_COMPILED)}", state.device)
    return fn


def compile_step_graph(fn: Callable, name: str, device: torch.device) -> Callable:
    """``torch.compile`` of a step function whose closure (params, constants) is fixed for one cache key:
    one graph without breaks, static shapes, ``COMPILE_OPTIONS_CPU`` on CPU, and only tensor guards
    (the closure is not re-checked per call). Dynamo keeps its graphs on the function's code object, and
    the guard filter drops the guards on the closure and on the thread count, so ``fn`` gets a code
    object of its own (``name``): otherwise a graph compiled for one key would be reused for another."""
    fn = _own_code(fn, name)
    options = COMPILE_OPTIONS_CPU if device.type == "cpu" else None
    keep_tensor_guards = getattr(torch.compiler, "keep_tensor_guards_unsafe", None)
    if keep_tensor_guards is not None:
        options = {**(options or {}), "guard_filter_fn": keep_tensor_guards}
    return torch.compile(fn, dynamic=False, fullgraph=True, options=options)


def make_step(params: SimParams, compiled: bool = False) -> StepFn:
    """``fn(state, command) -> (state, events)`` for fixed params; ``compiled`` wraps it in torch.compile.

    Compiled functions are cached per (params, num_envs, device, dtype, torch threads, which optional
    per-env fields are set): a new batch
    shape gets its own compiled graph (``dynamic=False``, one graph without breaks) instead of
    recompiling a shared one. The first call for a new key compiles (30-60 s on a 2-core CPU; Inductor's
    on-disk cache makes later processes faster). The compiled path runs the eager step's equations on
    components (:func:`jugglerl.physics.fused.step_components`), which Inductor fuses into one loop.
    """
    if not compiled:
        return lambda state, command: step(state, command, params)

    local: dict[tuple, Callable] = {}  # this closure's graphs: its key needs no hash of params per call

    def run(state: SimState, command: torch.Tensor) -> tuple[SimState, ContactEvents]:
        _check_command(state, command)
        key = _graph_key(state)
        fn = local.get(key)
        if fn is None:
            fn = local[key] = _compiled_graph(params, state)
        rows, per_env = state_to_rows(state)
        out_rows, ev = fn(rows, per_env, to_rows(command.to(state.dtype)))
        contact = (ev[:, 0] > 0.5).T  # outside the graph: Inductor writes bool outputs with scalar loops
        return _wrap(out_rows, per_env, ev, contact)

    return run
