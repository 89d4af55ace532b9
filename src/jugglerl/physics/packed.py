"""The simulator on one packed state buffer: the compiled step with nothing around it.

:func:`jugglerl.physics.sim.make_step` takes and returns a :class:`SimState` of (N, K) tensors and an
(N, 4) command. Around its compiled graph that costs per call: splitting the state into rows, the
command's transpose, the contact flag as a bool, and building the dataclasses (~170 µs at 4096 envs on
a 2-core CPU, about a third of a step; BENCHMARKS.md, "Simulator"). A caller that
steps the simulator in a loop and reads the state only now and then (a benchmark, a rollout that
keeps its own rows, a planner's forward simulation) can keep the state packed instead:

* :class:`PackedState`: ``rows`` (29, N), the nine state blocks of :data:`STATE_ROWS` stacked in
  rows layout, plus the per-env parameters (``SimState``'s last five fields, (N,) each or None);
* the command in rows layout, (4, N): thrust (N), roll, pitch, yaw rate (rad/s, body);
* the events as the simulator computes them, (S, 9, N) float: row 0 is 1.0 where the ball hit the
  racket in that sub-step, rows 1-8 are :class:`ContactEvents`' position (2), radius, relative speed,
  restitution and world position (3) (:func:`events_of` turns them into ``ContactEvents``).

Compiled, the graph takes the packed rows and writes the new packed rows itself (one buffer out,
no copy); eager, it runs the eager step's rows function. Both compute what ``make_step`` computes,
bit for bit against the same mode (``tests/physics/test_packed.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from jugglerl.params import SimParams
from jugglerl.physics.consts import consts
from jugglerl.physics.sim import compile_step_graph, to_rows, unpack_events
from jugglerl.physics.state import ContactEvents, SimState
from jugglerl.physics.substeps import step_vectors

STATE_ROWS: tuple[tuple[str, int], ...] = (
    ("pos", 3), ("quat", 4), ("vel", 3), ("omega", 3), ("rotor_speed", 4),
    ("ball_pos", 3), ("ball_vel", 3), ("rate_integral", 3), ("rate_filtered", 3),
)
"""(SimState field, rows) of :attr:`PackedState.rows`, top to bottom: 29 rows."""

_SIZES = [k for _, k in STATE_ROWS]
NUM_ROWS = sum(_SIZES)
"""Rows of :attr:`PackedState.rows` (29)."""


@dataclass
class PackedState:
    """A :class:`SimState` in one buffer (see the module docstring)."""

    rows: torch.Tensor
    """(29, N) the state blocks of :data:`STATE_ROWS`, stacked."""
    per_env: tuple[torch.Tensor | None, ...]
    """(e_sweet, e_outer, ball_mass, motor_time_constant, thrust_scale): (N,) each, the last two may be None."""

    @staticmethod
    def of(state: SimState) -> PackedState:
        """Pack ``state`` (one copy of its 29 rows)."""
        rows = torch.cat([to_rows(getattr(state, name)) for name, _ in STATE_ROWS])
        return PackedState(rows, (state.e_sweet, state.e_outer, state.ball_mass, state.motor_time_constant,
                                  state.thrust_scale))

    @property
    def num_envs(self) -> int:
        return self.rows.shape[1]

    def state(self) -> SimState:
        """The :class:`SimState` (views of ``rows``, no copy)."""
        return SimState(*(x.T for x in self.rows.split(_SIZES)), *self.per_env)


PackedStepFn = Callable[[PackedState, torch.Tensor], tuple[PackedState, torch.Tensor]]


def events_of(events: torch.Tensor) -> ContactEvents:
    """(S, 9, N) packed events -> :class:`ContactEvents` ((N, S, ...) views, the contact flag a new bool tensor)."""
    return unpack_events(events, (events[:, 0] > 0.5).T)


_COMPILED: dict[tuple, Callable] = {}


def _key(packed: PackedState) -> tuple:
    """What a compiled graph is specialised to besides the params (as ``sim._graph_key``)."""
    rows = packed.rows
    return (packed.num_envs, str(rows.device), rows.dtype, torch.get_num_threads(),
            tuple(x is None for x in packed.per_env))


def _graph(params: SimParams, packed: PackedState) -> Callable:
    rows = packed.rows
    key = (params, *_key(packed))
    fn = _COMPILED.get(key)
    if fn is None:
        from jugglerl.physics.fused import step_components

        c = consts(params, rows.device, rows.dtype)

        def packed_step(rows: torch.Tensor, per_env: tuple, cmd: torch.Tensor) -> tuple:
            out, ev, _ = step_components(params, c, tuple(rows.split(_SIZES)), per_env, cmd)
            return torch.cat(out), ev

        fn = _COMPILED[key] = compile_step_graph(packed_step, f"packed_step_{len(_COMPILED)}", rows.device)
    return fn


def _check(packed: PackedState, command: torch.Tensor) -> None:
    n = packed.num_envs
    if packed.rows.shape != (NUM_ROWS, n):
        raise ValueError(f"packed step: rows must have shape ({NUM_ROWS}, N) (got {tuple(packed.rows.shape)})")
    if command.shape != (4, n):
        raise ValueError(f"packed step: command must have shape (4, {n}) in rows layout (got {tuple(command.shape)})")


def make_packed_step(params: SimParams, compiled: bool = False) -> PackedStepFn:
    """``fn(packed, command (4, N)) -> (packed, events (S, 9, N))`` for fixed params.

    ``compiled``: one Inductor graph per (params, N, device, dtype, torch threads, which per-env
    fields are set), compiled on first use like ``make_step``'s. Eager: the eager step's rows function
    (:func:`jugglerl.physics.substeps.step_vectors` on rows tensors, gathered contacts on CPU).
    """
    if compiled:
        local: dict[tuple, Callable] = {}

        def run(packed: PackedState, command: torch.Tensor) -> tuple[PackedState, torch.Tensor]:
            _check(packed, command)
            key = _key(packed)
            fn = local.get(key)
            if fn is None:
                fn = local[key] = _graph(params, packed)
            rows, ev = fn(packed.rows, packed.per_env, command.to(packed.rows.dtype))
            return PackedState(rows, packed.per_env), ev

        return run

    def run_eager(packed: PackedState, command: torch.Tensor) -> tuple[PackedState, torch.Tensor]:
        _check(packed, command)
        c = consts(params, packed.rows.device, packed.rows.dtype)
        gather = packed.rows.device.type == "cpu"
        with torch.inference_mode(not packed.rows.requires_grad and not command.requires_grad):
            out, ev, _ = step_vectors(params, c, tuple(packed.rows.split(_SIZES)), packed.per_env,
                                      command.to(packed.rows.dtype), gather)
            rows = torch.cat(out)
        if torch.is_inference(rows) and not torch.is_inference_mode_enabled():
            rows, ev = rows.clone(), ev.clone()
        return PackedState(rows, packed.per_env), ev

    return run_eager
