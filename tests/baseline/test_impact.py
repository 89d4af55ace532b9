"""Ball prediction and impact inversion, checked against the simulator's own physics."""

import math

import torch

from jugglerl.baseline.impact import (
    ball_state_at,
    bounce_gain,
    outgoing_velocity,
    racket_for_bounce,
    time_to_height,
)
from jugglerl.estimation.ball_filter import ball_flight
from jugglerl.params import BallParams, RacketParams, SimParams
from jugglerl.physics import make_step, reset

D = torch.float64
K = BallParams().drag_k
G = 9.81


def _apex_of_flight(pos, vel, dt=1e-4):
    """Numerically integrate (simulator update rule) until v_z turns negative; returns the apex z."""
    for _ in range(200000):
        pos, new = ball_flight(pos, vel, dt, K, G, max_substep=dt)
        if bool((new[..., 2] <= 0).all()):
            return pos[..., 2]
        vel = new
    raise AssertionError("no apex")


def test_closed_form_prediction_matches_numerical_flight():
    pos = torch.tensor([[0.0, 0.0, 1.0], [0.1, -0.2, 3.0], [0.0, 0.0, 2.0]], dtype=D)
    vel = torch.tensor([[0.3, -0.2, 6.5], [-0.1, 0.2, -1.0], [0.0, 0.0, 0.0]], dtype=D)
    for t in (0.2, 0.6, 1.1):
        p_num, v_num = ball_flight(pos, vel, t, K, G, max_substep=1e-4)
        p, v = ball_state_at(pos, vel, torch.full((3,), t, dtype=D), K, G)
        assert torch.allclose(p, p_num, atol=2e-3), (t, p - p_num)  # 2 mm after falls of up to 7 m
        assert torch.allclose(v, v_num, atol=2e-3), (t, v - v_num)
    t_hit = time_to_height(pos, vel, torch.full((3,), 1.0, dtype=D), K, G)
    p_hit, _ = ball_state_at(pos, vel, t_hit, K, G)
    assert torch.allclose(p_hit[:, 2], torch.ones(3, dtype=D), atol=1e-9)
    assert math.isinf(float(time_to_height(pos[:1], vel[:1], torch.tensor([9.0], dtype=D), K, G)))


def test_outgoing_velocity_reaches_the_apex_and_returns_to_centre():
    contact = torch.tensor([[0.2, -0.1, 1.05], [-0.05, 0.0, 0.95]], dtype=D)
    v_out = outgoing_velocity(contact, 3.0, torch.zeros(2, dtype=D), 1.0 + 0.02, K, G)
    apex = _apex_of_flight(contact, v_out)
    assert torch.allclose(apex, torch.full((2,), 3.0, dtype=D), atol=5e-3)
    # it comes back down to the landing height near the centre
    t_land = time_to_height(contact, v_out, torch.full((2,), 1.02, dtype=D), K, G)
    p_num, _ = ball_flight(contact, v_out, float(t_land[0]), K, G, max_substep=1e-4)
    assert float(p_num[0, :2].norm()) < 0.01


def _quat_from_normal(n: torch.Tensor) -> torch.Tensor:
    """Unit quaternion (w, x, y, z) rotating e_z onto unit n (N, 3), minimal rotation."""
    ez = torch.tensor([0.0, 0.0, 1.0], dtype=n.dtype).expand_as(n)
    axis = torch.linalg.cross(ez, n)
    s = axis.norm(dim=-1, keepdim=True)
    angle = torch.atan2(s, n[:, 2:3])
    axis = axis / s.clamp_min(1e-12)
    return torch.cat((torch.cos(angle / 2), axis * torch.sin(angle / 2)), -1)


def test_impact_inversion_on_the_simulator_reaches_the_apex_within_2cm():
    """For chosen v_in, restitution and target apex: put the drone at the planned attitude and
    velocity under the ball, let the simulator (contact impulse with the drone's reaction) bounce it,
    and fly the ball to its apex."""
    params = SimParams()
    step = make_step(params)
    cases = [(-6.2, 0.82, (0.0, 0.0)), (-5.0, 0.75, (0.15, -0.1)), (-7.0, 0.9, (-0.2, 0.05))]
    n = len(cases)
    v_in = torch.tensor([[0.05 * i, -0.03 * i, vz] for i, (vz, _, _) in enumerate(cases)], dtype=D)
    e = torch.tensor([c[1] for c in cases], dtype=D)
    contact = torch.tensor([[c[2][0], c[2][1], 1.02] for c in cases], dtype=D)  # ball centre at impact
    v_out = outgoing_velocity(contact, 3.0, torch.zeros(2, dtype=D), 1.02, K, G)
    gain = torch.tensor([bounce_gain(float(x), params.quad.mass, params.ball.mass) for x in e], dtype=D)
    normal, v_rn = racket_for_bounce(v_in, v_out, gain)
    # racket moving as planned: CoG under the contact along -n, velocity with normal part v_rn
    r = RacketParams().offset + params.ball.radius
    drone = contact - r * normal
    drone_vel = (v_rn / normal[:, 2]).unsqueeze(-1) * torch.tensor([0.0, 0.0, 1.0], dtype=D)
    # start the ball 6 ms before the impact (one or two sub-steps), drone 6 ms back along its velocity
    lead = 0.006
    g_vec = torch.tensor([0.0, 0.0, -G], dtype=D)
    ball0 = contact - v_in * lead - 0.5 * g_vec * lead**2  # arrives at the contact point with v_in
    state = reset(params, (drone - drone_vel * lead).float(), ball0.float(), ball_vel=(v_in - g_vec * lead).float(),
                  quat=_quat_from_normal(normal).float(), e_sweet=e.float())
    state = state.replace(vel=drone_vel.float())
    # constant thrust vector along n with zero vertical acceleration (as planned), zero body rates
    thrust = (params.quad.mass * G / normal[:, 2]).float()
    cmd = torch.cat((thrust.unsqueeze(-1), torch.zeros(n, 3)), -1)
    state = state.replace(rotor_speed=state.rotor_speed * (1.0 / normal[:, 2].float()).sqrt().unsqueeze(-1))
    state, events = step(state, cmd)
    assert bool(events.any.all())
    apex = _apex_of_flight(state.ball_pos.double(), state.ball_vel.double())
    assert torch.allclose(apex, torch.full((n,), 3.0, dtype=D), atol=0.02), apex
