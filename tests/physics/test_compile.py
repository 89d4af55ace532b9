"""The compiled step (per-component implementation, torch.compile) matches the eager step."""

from __future__ import annotations

import shutil
from dataclasses import replace

import pytest
import torch

from jugglerl.params import RacketParams, SimParams
from jugglerl.physics import make_step
from jugglerl.physics.consts import consts
from jugglerl.physics.fused import step_components
from jugglerl.physics.sim import state_to_rows, to_rows
from jugglerl.physics.substeps import step_vectors

from .helpers import F64, ctbr_from_action, drop_state

FIELDS = ("pos", "quat", "vel", "omega", "rotor_speed", "ball_pos", "ball_vel", "rate_integral", "rate_filtered")


def _scenario(p: SimParams, n: int, dtype: torch.dtype, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    state = drop_state(p, n, 0.05 + 0.25 * torch.rand(n, generator=gen, dtype=F64), dtype=dtype)
    state = state.replace(ball_pos=state.ball_pos + 0.02 * torch.randn(n, 3, generator=gen, dtype=dtype))
    actions = [0.4 * (torch.rand(n, 4, generator=gen, dtype=dtype) * 2 - 1) for _ in range(30)]
    return state, [ctbr_from_action(a, p) for a in actions]


FRICTION = SimParams(racket=RacketParams(friction=0.3))


@pytest.mark.parametrize("params", [SimParams(), SimParams(ball_drag=False), SimParams(ball_reaction=False), FRICTION,
                                    replace(FRICTION, ball_reaction=False)])
def test_component_implementation_matches_rows_eagerly(params: SimParams) -> None:
    """What torch.compile runs, executed eagerly, equals the eager rows step (float64)."""
    state, commands = _scenario(params, 128, F64)
    c = consts(params, state.device, F64)
    rows_a, per_env = state_to_rows(state)
    rows_b = rows_a
    contacts = 0
    for cmd in commands:
        cmd_rows = to_rows(cmd)
        rows_a, ev_a, ct_a = step_vectors(params, c, rows_a, per_env, cmd_rows, True)
        rows_b, ev_b, ct_b = step_components(params, c, rows_b, per_env, cmd_rows)
        assert torch.equal(ct_a, ct_b)
        assert torch.allclose(ev_a, ev_b, atol=1e-9)
        contacts += int(ct_a.sum())
    assert contacts > 20
    for a, b in zip(rows_a, rows_b, strict=True):
        assert torch.allclose(a, b, atol=1e-8)


def test_component_implementation_matches_rows_with_a_rotor_thrust_spread() -> None:
    """The per-rotor thrust spread (``QuadParams.rotor_thrust_scale``, the twin's) runs in the components
    path too (it used to fall back to compiling the rows step)."""
    params = SimParams(quad=replace(SimParams().quad, rotor_thrust_scale=(1.03, 0.98, 1.0, 0.97)))
    state, commands = _scenario(params, 64, F64, seed=2)
    c = consts(params, state.device, F64)
    rows_a, per_env = state_to_rows(state)
    rows_b = rows_a
    for cmd in commands:
        rows_a, ev_a, ct_a = step_vectors(params, c, rows_a, per_env, to_rows(cmd), True)
        rows_b, ev_b, ct_b = step_components(params, c, rows_b, per_env, to_rows(cmd))
        assert torch.equal(ct_a, ct_b)
        assert torch.allclose(ev_a, ev_b, atol=1e-9)
    for a, b in zip(rows_a, rows_b, strict=True):
        assert torch.allclose(a, b, atol=1e-8)


def _compiler_available() -> bool:
    return shutil.which("gcc") is not None or shutil.which("g++") is not None or shutil.which("cc") is not None


@pytest.mark.skipif(not _compiler_available(), reason="torch.compile on CPU needs a C++ compiler")
def test_compiled_step_matches_eager() -> None:
    p = SimParams(control_dt=0.01)  # 2 sub-steps: a smaller graph compiles faster, same code paths
    n = 64
    state, commands = _scenario(p, n, torch.float32)
    eager, compiled = make_step(p), make_step(p, compiled=True)
    s_e, s_c = state, state
    contacts = 0
    for cmd in commands:
        s_e, ev_e = eager(s_e, cmd)
        s_c, ev_c = compiled(s_c, cmd)
        assert torch.equal(ev_e.contact, ev_c.contact)
        assert torch.allclose(ev_e.relative_speed, ev_c.relative_speed, atol=1e-4)
        assert torch.allclose(ev_e.world_position, ev_c.world_position, atol=1e-5)
        contacts += int(ev_e.contact.sum())
    assert contacts >= 10
    for name in FIELDS:
        a, b = getattr(s_e, name), getattr(s_c, name)
        scale = max(1.0, float(a.abs().max()))
        assert torch.allclose(a, b, atol=2e-4 * scale), name
    assert s_c.pos.shape == (n, 3) and s_c.quat.dtype == torch.float32


@pytest.mark.skipif(not _compiler_available(), reason="torch.compile on CPU needs a C++ compiler")
@pytest.mark.slow
def test_compiled_steps_of_different_params_do_not_share_a_graph() -> None:
    """Two params at the same batch shape each run their own physics (regression: the graph compiled
    for the first params was reused for the second, because Dynamo caches per code object and the
    step keeps only tensor guards)."""
    a = SimParams(control_dt=0.01)
    b = replace(a, quad=replace(a.quad, gravity=5.0), ball_drag=False)
    n = 8
    state, commands = _scenario(a, n, torch.float32, seed=3)
    for p in (a, b):
        s_e, ev_e = make_step(p)(state, commands[0])
        s_c, ev_c = make_step(p, compiled=True)(state, commands[0])
        for name in FIELDS:
            assert torch.allclose(getattr(s_e, name), getattr(s_c, name), atol=1e-4), (p.quad.gravity, name)


@pytest.mark.skipif(not _compiler_available(), reason="torch.compile on CPU needs a C++ compiler")
@pytest.mark.slow
def test_compiled_step_sees_an_airframe_set_after_a_state_without_one() -> None:
    """One compiled step at one batch shape, first without and then with per-env rotor lag and thrust
    scale: the second call runs the perturbed physics (regression: the guard filter dropped Dynamo's
    guard on those inputs being None, so the graph traced without them ignored them)."""
    p = SimParams(control_dt=0.01)
    n = 8
    state, commands = _scenario(p, n, torch.float32, seed=4)
    perturbed = state.replace(motor_time_constant=torch.full((n,), 2.0 * p.quad.motor_time_constant),
                              thrust_scale=torch.full((n,), 0.8))
    fn = make_step(p, compiled=True)
    fn(state, commands[0])  # traces the graph without the optional fields
    s_c, _ = fn(perturbed, commands[0])
    s_e, _ = make_step(p)(perturbed, commands[0])
    s_nominal, _ = make_step(p)(state, commands[0])
    assert not torch.allclose(s_e.vel, s_nominal.vel, atol=1e-3)  # the perturbation matters in one step
    for name in FIELDS:
        assert torch.allclose(getattr(s_e, name), getattr(s_c, name), atol=1e-4), name
