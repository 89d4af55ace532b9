"""Per-env airframe perturbations (``SimState.motor_time_constant``, ``SimState.thrust_scale``):
closed-form rotor lag and thrust, the nominal values reproduce the default path, and the compiled
step's component implementation agrees with the rows step."""

from __future__ import annotations

import math

import torch

from jugglerl.params import SimParams
from jugglerl.physics import reset, step
from jugglerl.physics.consts import consts
from jugglerl.physics.fused import step_components
from jugglerl.physics.quadrotor import hover_rotor_speed
from jugglerl.physics.sim import state_to_rows, to_rows
from jugglerl.physics.substeps import step_vectors

from .helpers import F64, ctbr_from_action, drop_state, hover_command, run

P = SimParams()


def _hover(n: int, **kwargs: object):
    pos = torch.zeros(n, 3, dtype=F64)
    pos[:, 2] = 1.0
    ball = pos.clone()
    ball[:, 2] += 2.0
    return reset(P, pos, ball, **kwargs)


def test_rotor_lag_per_env_follows_its_own_time_constant() -> None:
    """A collective-thrust step on a level drone: every rotor's command is the same constant, so after
    one control step Omega = c + (Omega_0 - c) exp(-T_ctrl / T_m) with each env's own T_m."""
    tm = torch.tensor([0.5, 1.0, 2.0], dtype=F64) * P.quad.motor_time_constant
    s = _hover(3, motor_time_constant=tm)
    cmd = hover_command(P, 3)
    cmd[:, 0] *= 1.3
    out, _ = step(s, cmd, P)
    omega_0 = hover_rotor_speed(P.quad)
    c = math.sqrt(1.3) * omega_0
    expected = c + (omega_0 - c) * torch.exp(-P.control_dt / tm)
    assert torch.allclose(out.rotor_speed, expected.unsqueeze(-1).expand(3, 4), rtol=1e-9)


def test_thrust_scale_gives_the_closed_form_vertical_acceleration() -> None:
    """Hover command, thrust scale s: once the rotors settled, a level drone accelerates at (s - 1) g."""
    scale = torch.tensor([0.9, 1.0, 1.04], dtype=F64)
    s, _ = run(_hover(3, thrust_scale=scale), hover_command(P, 3), P, 25)
    v0 = s.vel[:, 2].clone()
    s, _ = run(s, hover_command(P, 3), P, 1)
    acc = (s.vel[:, 2] - v0) / P.control_dt
    assert torch.allclose(acc, (scale - 1.0) * P.quad.gravity, atol=1e-6)


def test_nominal_values_reproduce_the_default_path() -> None:
    gen = torch.Generator().manual_seed(0)
    a = drop_state(P, 32, 0.2)
    b = drop_state(P, 32, 0.2, motor_time_constant=torch.full((32,), P.quad.motor_time_constant, dtype=F64),
                   thrust_scale=torch.ones(32, dtype=F64))
    for _ in range(40):
        cmd = ctbr_from_action(0.3 * (2 * torch.rand(32, 4, generator=gen, dtype=F64) - 1), P)
        a, ev_a = step(a, cmd, P)
        b, ev_b = step(b, cmd, P)
        assert torch.equal(ev_a.contact, ev_b.contact)
    for name in ("pos", "quat", "vel", "omega", "rotor_speed", "ball_pos", "ball_vel"):
        assert torch.allclose(getattr(a, name), getattr(b, name), atol=1e-10), name
    assert a.motor_time_constant is None and b.motor_time_constant is not None
    assert torch.equal(b.where(torch.zeros(32, dtype=torch.bool), b).thrust_scale, b.thrust_scale)


def test_component_implementation_matches_rows_with_perturbed_airframe() -> None:
    """What torch.compile runs (physics/fused.py), executed eagerly, equals the rows step (float64)."""
    n = 64
    gen = torch.Generator().manual_seed(1)
    state = drop_state(P, n, 0.05 + 0.25 * torch.rand(n, generator=gen, dtype=F64),
                       motor_time_constant=P.quad.motor_time_constant * (0.8 + 0.5 * torch.rand(n, generator=gen,
                                                                                                dtype=F64)),
                       thrust_scale=0.9 + 0.15 * torch.rand(n, generator=gen, dtype=F64))
    c = consts(P, state.device, F64)
    rows_a, per_env = state_to_rows(state)
    rows_b = rows_a
    contacts = 0
    for _ in range(30):
        cmd = to_rows(ctbr_from_action(0.4 * (2 * torch.rand(n, 4, generator=gen, dtype=F64) - 1), P))
        rows_a, ev_a, ct_a = step_vectors(P, c, rows_a, per_env, cmd, True)
        rows_b, ev_b, ct_b = step_components(P, c, rows_b, per_env, cmd)
        assert torch.equal(ct_a, ct_b)
        contacts += int(ct_a.sum())
    assert contacts > 10
    for a, b in zip(rows_a, rows_b, strict=True):
        assert torch.allclose(a, b, atol=1e-8)
