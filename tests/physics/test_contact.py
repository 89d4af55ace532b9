"""Ball-racket impacts: restitution, two-body impulse, conservation laws, no tunnelling, events."""

from __future__ import annotations

import math

import pytest
import torch

from jugglerl.params import QuadParams, RacketParams, SimParams
from jugglerl.physics import SimState, reset, step
from jugglerl.physics.consts import consts
from jugglerl.physics.rotations import quat_to_matrix
from jugglerl.physics.sim import state_to_rows, to_rows
from jugglerl.physics.substeps import step_vectors

from .helpers import F64, drop_state, hover_command

G = 9.81


def _energy_apex(state: SimState, g: float = G) -> torch.Tensor:
    """Apex height of the ball's current ballistic arc (drag off): z + v_z^2 / 2g."""
    return state.ball_pos[:, 2] + state.ball_vel[:, 2] ** 2 / (2 * g)


def _first_bounce(state: SimState, params: SimParams, command: torch.Tensor, max_steps: int = 200):
    """Step until every env has had one contact; returns (state right after, events of that step)."""
    n = state.num_envs
    done = torch.zeros(n, dtype=torch.bool)
    after = state
    for _ in range(max_steps):
        state, ev = step(state, command, params)
        new = ev.any & ~done
        after = after.where(new, state) if done.any() else state.where(new, state)
        done |= ev.any
        if done.all():
            return after, ev
    raise AssertionError("not every ball hit the racket")


@pytest.mark.parametrize("height", [0.2, 0.5, 1.0])
def test_bounce_on_fixed_racket_reaches_e2_h(height: float) -> None:
    """Drag off, drone with infinite impact mass (ball_reaction=False) hovering: apex = e^2 h (1 %)."""
    p = SimParams(ball_reaction=False, ball_drag=False)
    # 16 envs with the drop shifted by fractions of a sub-step: every impact phase within a sub-step
    h = height + torch.linspace(0.0, 0.02, 16, dtype=F64)
    state = drop_state(p, 16, h)
    cmd = hover_command(p, 16)
    surface = state.pos[:, 2] + p.racket.offset + p.ball.radius  # ball centre height at contact
    for _ in range(int(math.sqrt(2 * 1.1 / G) / p.control_dt) + 10):
        state, _ = step(state, cmd, p)
        if (state.ball_vel[:, 2] > 0).all():
            break
    apex = _energy_apex(state) - surface
    assert torch.allclose(apex / h, torch.full_like(h, p.racket.e_sweet**2), rtol=1e-2)
    assert (state.pos[:, 2] - 1.0).abs().max() < 1e-9  # the racket did not move


def test_bounce_on_hovering_drone_feels_the_reaction() -> None:
    """Finite drone mass, centre hit, intrinsic restitution: v_ball' = -v (e M - m) / (M + m); the drone
    is pushed down."""
    p = SimParams(ball_drag=False, racket=RacketParams(restitution_meaning="intrinsic"))
    h = 0.5
    state = drop_state(p, 1, h)
    cmd = hover_command(p, 1)
    state, _ = _first_bounce(state, p, cmd)
    m, big_m, e = p.ball.mass, p.quad.mass, p.racket.e_sweet
    factor = (e * big_m - m) / (big_m + m)
    surface = 1.0 + p.racket.offset + p.ball.radius
    assert abs(float(_energy_apex(state)[0] - surface) / (factor**2 * h) - 1.0) < 1e-2
    v_in = math.sqrt(2 * G * h)
    assert abs(float(state.vel[0, 2]) + (1 + e) * m / (big_m + m) * v_in) < 0.02


@pytest.mark.parametrize("offset_x", [0.0, 0.05])
@pytest.mark.parametrize("e", [0.64, 0.82, 0.9])
def test_drop_test_on_hovering_drone_measures_the_parameter(e: float, offset_x: float) -> None:
    """The default 'drop_test' meaning (the paper's measurement): a ball dropped on the free, hovering
    drone rebounds with speed ratio exactly e, at the centre and off centre (drone recoil and spin
    included); the drone takes the equal and opposite impulse (1 + e) m v_in."""
    p = SimParams(ball_drag=False, racket=RacketParams(e_sweet=e, e_outer=e, outer_radius=0.1))
    h = 0.5
    state = drop_state(p, 1, h, xy=(offset_x, 0.0))
    state, ev = _first_bounce(state, p, hover_command(p, 1))
    # speeds at the impact: v_in = sqrt(2 g h) exactly (drag off); the rebound speed is read back from
    # the energy apex of the outgoing arc, measured from the contact height
    v_in = math.sqrt(2 * G * h)
    k = int(ev.contact[0].nonzero()[0])
    z_c = float(ev.world_position[0, k, 2]) + p.ball.radius
    v_out = math.sqrt(2 * G * (float(_energy_apex(state)[0]) - z_c))
    assert abs(v_out / v_in - e) < 2e-3
    m, big_m = p.ball.mass, p.quad.mass
    assert abs(float(state.vel[0, 2]) + (1 + e) * m * v_in / big_m) < 0.02  # recoil (PID acts after)


def test_drop_test_meaning_converts_to_intrinsic() -> None:
    """The reference audit's numbers: drop-test 0.82 / 0.75 / 0.90 at the centre are intrinsic
    0.898 / 0.825 / 0.982 for the 47 g ball on the 1.09 kg drone; intrinsic 0.82 drops as 0.745."""
    from jugglerl.physics.racket import restitution_factor

    p = SimParams()
    inv_mb = torch.tensor(1.0 / p.ball.mass, dtype=F64)
    k_n = inv_mb + 1.0 / p.quad.mass
    for measured, intrinsic in ((0.82, 0.898), (0.75, 0.825), (0.90, 0.982)):
        e_int = float(restitution_factor(torch.tensor(measured, dtype=F64), k_n, inv_mb, p)) - 1.0
        assert abs(e_int - intrinsic) < 1.5e-3
    mu = p.ball.mass / p.quad.mass
    assert abs((0.82 - mu) / (1 + mu) - 0.745) < 1e-3


def test_two_body_impulse_on_moving_racket() -> None:
    """No gravity, drag off: a ball at v_b hits a racket (drone) moving up at v_r, centre hit.
    Relative normal velocity flips with factor e; momentum is conserved; the impact is central."""
    intrinsic = RacketParams(restitution_meaning="intrinsic")
    p = SimParams(quad=QuadParams(gravity=0.0), ball_drag=False, control_dt=0.005, racket=intrinsic)
    v_b, v_r = -4.0, 1.5
    e = p.racket.e_sweet
    for reaction in (True, False):
        params = SimParams(quad=p.quad, ball_drag=False, control_dt=0.005, ball_reaction=reaction, racket=intrinsic)
        state = drop_state(params, 1, 0.01, ball_vel=torch.tensor([[0.0, 0.0, v_b]], dtype=F64))
        state = state.replace(vel=torch.tensor([[0.0, 0.0, v_r]], dtype=F64))
        cmd = torch.zeros(1, 4, dtype=F64)  # thrust 0 (= m g with g = 0)
        state, _ = _first_bounce(state, params, cmd)
        m, big_m = params.ball.mass, (params.quad.mass if reaction else math.inf)
        mu = 1.0 if not reaction else big_m / (big_m + m)
        vb_expected = v_b - (1 + e) * mu * (v_b - v_r)
        assert abs(float(state.ball_vel[0, 2]) - vb_expected) < 1e-9
        if reaction:
            vr_expected = v_r + (1 + e) * m / (big_m + m) * (v_b - v_r)
            assert abs(float(state.vel[0, 2]) - vr_expected) < 1e-9
        else:
            assert abs(float(state.vel[0, 2]) - v_r) < 1e-12
            assert abs(vb_expected - ((1 + e) * v_r - e * v_b)) < 1e-12
        assert state.omega.abs().max() < 1e-12  # central impact: no spin


def test_moving_racket_with_gravity_outgoing_speed() -> None:
    """Gravity on: racket rising at constant v_r (hover thrust), ball dropped from rest. The outgoing
    speed at the impact point is (1 + e) v_r + e v_in (infinite racket mass)."""
    p = SimParams(ball_reaction=False, ball_drag=False)
    v_r, h0 = 2.0, 0.6
    state = drop_state(p, 1, h0)
    state = state.replace(vel=torch.tensor([[0.0, 0.0, v_r]], dtype=F64))
    # closed-form impact time: h0 - g t^2 / 2 = v_r t
    t_i = (-v_r + math.sqrt(v_r**2 + 2 * G * h0)) / G
    v_in = G * t_i
    z_i = float(state.ball_pos[0, 2]) - 0.5 * G * t_i**2
    state, _ = _first_bounce(state, p, hover_command(p, 1))
    v_out = (1 + p.racket.e_sweet) * v_r + p.racket.e_sweet * v_in
    apex_expected = z_i + v_out**2 / (2 * G)
    assert abs(float(_energy_apex(state)[0]) - apex_expected) / (v_out**2 / (2 * G)) < 5e-3


def _momenta(state: SimState, params: SimParams) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(linear momentum (N, 3), angular momentum about the origin (N, 3), kinetic energy (N,))."""
    m, big_m = state.ball_mass.unsqueeze(-1), params.quad.mass
    j = torch.tensor(params.quad.inertia, dtype=state.dtype)
    rot = quat_to_matrix(state.quat)
    spin_w = torch.einsum("nij,nj->ni", rot, j * state.omega)
    lin = m * state.ball_vel + big_m * state.vel
    ang = (m * torch.linalg.cross(state.ball_pos, state.ball_vel) + big_m * torch.linalg.cross(state.pos, state.vel)
           + spin_w)
    ke = (0.5 * m.squeeze(-1) * (state.ball_vel**2).sum(-1) + 0.5 * big_m * (state.vel**2).sum(-1)
          + 0.5 * (j * state.omega**2).sum(-1))
    return lin, ang, ke


@pytest.mark.parametrize("restitution", [0.82, 1.0])
def test_impact_conserves_momentum(restitution: float) -> None:
    """Zero gravity and thrust, one sub-step per call: across the impact sub-step the linear momentum
    of ball + drone is conserved, the drone's angular impulse is (contact point - CoG) x its linear
    impulse (off-centre hits spin it up), and with e = 1 the kinetic energy is conserved."""
    quad = QuadParams(gravity=0.0)
    p = SimParams(quad=quad, ball_drag=False, control_dt=0.005,
                  racket=RacketParams(e_sweet=restitution, e_outer=restitution, restitution_meaning="intrinsic"))
    n = 4
    xy = torch.tensor([[0.0, 0.0], [0.03, 0.0], [-0.02, 0.04], [0.01, -0.035]], dtype=F64)
    pos = torch.zeros(n, 3, dtype=F64)
    ball = torch.cat((xy, torch.full((n, 1), p.racket.offset + p.ball.radius + 0.01, dtype=F64)), 1)
    state = reset(p, pos, ball, ball_vel=torch.tensor([[0.3, -0.2, -3.0]] * n, dtype=F64))
    state = state.replace(vel=torch.tensor([[0.1, 0.0, 0.5]] * n, dtype=F64))
    cmd = torch.zeros(n, 4, dtype=F64)
    for _ in range(10):
        new, ev = step(state, cmd, p)
        if ev.any.all():
            break
        assert not ev.any.any()
        state = new
    assert ev.any.all()
    lin0, _, ke0 = _momenta(state, p)
    lin1, _, ke1 = _momenta(new, p)
    assert torch.allclose(lin1, lin0, atol=1e-12)
    j = torch.tensor(p.quad.inertia, dtype=F64)
    spin = torch.einsum("nij,nj->ni", quat_to_matrix(new.quat), j * new.omega)  # R J omega (was 0)
    impulse_on_drone = p.quad.mass * (new.vel - state.vel)
    arm = ev.world_position[:, 0] - new.pos
    assert torch.allclose(spin, torch.linalg.cross(arm, impulse_on_drone), atol=1e-12)
    assert spin[1:].abs().max() > 5e-3 > spin[0].abs().max()  # env 0 hits (nearly) centrally
    if restitution == 1.0:
        assert torch.allclose(ke1, ke0, rtol=1e-12)
    else:
        assert (ke1 < ke0).all()


def test_momentum_with_gravity_over_the_impact_substep() -> None:
    """Gravity on, hovering drone: across the impact sub-step the total momentum changes only by the
    ball's weight impulse (the drone's thrust cancels its own weight)."""
    p = SimParams(control_dt=0.005, ball_drag=False)
    state = drop_state(p, 1, 0.3, xy=(0.02, -0.01))
    cmd = hover_command(p, 1)
    for _ in range(200):
        new, ev = step(state, cmd, p)
        if ev.any[0]:
            break
        state = new
    lin0, _, _ = _momenta(state, p)
    lin1, _, _ = _momenta(new, p)
    impulse = p.ball.mass * float(state.ball_vel[0, 2]) * (1 + p.racket.e_sweet)  # ~ impact size
    d = lin1 - lin0 - torch.tensor([0.0, 0.0, -p.ball.mass * G * p.dt], dtype=F64)
    assert d.abs().max() < 1e-3 * abs(impulse)


@pytest.mark.parametrize(("v_ball", "v_racket"), [(-15.0, 0.0), (-7.5, 7.5), (-30.0, 0.0)])
def test_no_tunnelling(v_ball: float, v_racket: float) -> None:
    """Impacts at 15 m/s (and 30 m/s) relative speed are caught for every phase within a sub-step."""
    for reaction in (False, True):
        p = SimParams(ball_drag=False, ball_reaction=reaction)
        n = 301
        travel = abs(v_ball - v_racket) * p.dt  # relative travel per sub-step
        h = torch.linspace(0.001, 0.001 + 2 * travel, n, dtype=F64)
        state = drop_state(p, n, h, ball_vel=torch.tensor([[0.0, 0.0, v_ball]] * n, dtype=F64))
        state = state.replace(vel=torch.tensor([[0.0, 0.0, v_racket]] * n, dtype=F64))
        state, ev = step(state, hover_command(p, n), p)
        assert (ev.contact.sum(1) == 1).all()
        assert (state.ball_vel[:, 2] > state.vel[:, 2]).all()  # separating
        plane = state.pos[:, 2] + p.racket.offset
        assert (state.ball_pos[:, 2] - plane > p.ball.radius - 1e-9).all()  # above the racket


def test_outer_annulus_uses_outer_restitution() -> None:
    racket = RacketParams(sweet_radius=0.03, outer_radius=0.055, e_sweet=0.82, e_outer=0.64)
    p = SimParams(racket=racket, ball_reaction=False, ball_drag=False)
    h = 0.4
    cases = [((0.0, 0.0), 0.82), ((0.01, -0.02), 0.82), ((0.04, 0.0), 0.64), ((-0.03, 0.035), 0.64)]
    for xy, e in cases:
        state = drop_state(p, 1, h, xy=xy)
        state, ev = _first_bounce(state, p, hover_command(p, 1))
        k = int(torch.nonzero(ev.contact[0])[0, 0])
        assert abs(float(ev.restitution[0, k]) - e) < 1e-12
        assert abs(float(ev.radius[0, k]) - math.hypot(*xy)) < 1e-9
        apex = float(_energy_apex(state)[0]) - (1.0 + p.racket.offset + p.ball.radius)
        assert abs(apex / (e**2 * h) - 1.0) < 1e-2


def test_ball_outside_the_racket_passes_by() -> None:
    p = SimParams(ball_drag=False)
    state = drop_state(p, 1, 0.2, xy=(0.06, 0.0))  # centre outside the 5.5 cm disk
    cmd = hover_command(p, 1)
    for _ in range(30):
        state, ev = step(state, cmd, p)
        assert not ev.contact.any()
    assert float(state.ball_pos[0, 2]) < 1.0


def test_contact_events_are_recorded() -> None:
    p = SimParams(ball_reaction=False, ball_drag=False)
    h, xy = 0.3, (0.012, -0.021)
    state = drop_state(p, 2, torch.tensor([h, 5.0], dtype=F64), xy=xy)
    cmd = hover_command(p, 2)
    for _ in range(100):
        state, ev = step(state, cmd, p)
        if ev.contact[0].any():
            break
    assert ev.contact.shape == (2, p.substeps) and ev.contact.dtype == torch.bool
    assert ev.position.shape == (2, p.substeps, 2) and ev.world_position.shape == (2, p.substeps, 3)
    assert int(ev.contact[0].sum()) == 1 and not ev.contact[1].any()
    k = int(torch.nonzero(ev.contact[0])[0, 0])
    assert torch.allclose(ev.position[0, k], torch.tensor(xy, dtype=F64), atol=1e-12)
    assert abs(float(ev.radius[0, k]) - math.hypot(*xy)) < 1e-12
    assert abs(float(ev.relative_speed[0, k]) - math.sqrt(2 * G * h)) < 1e-3
    assert abs(float(ev.restitution[0, k]) - p.racket.e_sweet) < 1e-12
    world = torch.tensor([xy[0], xy[1], 1.0 + p.racket.offset], dtype=F64)
    assert torch.allclose(ev.world_position[0, k], world, atol=1e-12)
    # zeros where there was no contact
    others = ~ev.contact
    for field in (ev.radius, ev.relative_speed, ev.restitution):
        assert (field[others] == 0).all()
    assert (ev.world_position[others] == 0).all() and (ev.position[others] == 0).all()
    radius, speed, e, world_first = ev.first()
    assert radius[0] == ev.radius[0, k] and speed[1] == 0 and e[0] == ev.restitution[0, k]
    assert torch.allclose(world_first[0], world, atol=1e-12)


def test_tilted_racket_reflects_about_its_normal() -> None:
    """A racket rolled by 20 deg (no gravity, fixed racket): the normal velocity flips with factor e,
    the tangential velocity is unchanged (frictionless)."""
    p = SimParams(quad=QuadParams(gravity=0.0), ball_reaction=False, ball_drag=False, control_dt=0.005)
    a = math.radians(20.0)
    quat = torch.tensor([[math.cos(a / 2), math.sin(a / 2), 0.0, 0.0]], dtype=F64)
    pos = torch.tensor([[0.0, 0.0, 1.0]], dtype=F64)
    n = quat_to_matrix(quat)[0, :, 2]
    ball = (pos[0] + (p.racket.offset + p.ball.radius + 0.002) * n).unsqueeze(0)
    v_in = torch.tensor([0.0, 0.0, -3.0], dtype=F64)
    state = reset(p, pos, ball, quat=quat, ball_vel=v_in.unsqueeze(0))
    state, ev = step(state, torch.zeros(1, 4, dtype=F64), p)
    assert ev.contact.any()
    v_expected = v_in - (1 + p.racket.e_sweet) * float(v_in @ n) * n
    assert torch.allclose(state.ball_vel[0], v_expected, atol=1e-12)
    assert float(state.ball_vel[0, 1]) < -0.5  # deflected sideways, away from the tilt


def test_gathered_and_masked_contact_drivers_agree() -> None:
    p = SimParams()
    n = 256
    torch.manual_seed(3)
    h = torch.rand(n, dtype=F64) * 0.3
    state = drop_state(p, n, h)
    state = state.replace(ball_pos=state.ball_pos + torch.randn(n, 3, dtype=F64) * 0.02)
    c = consts(p, state.device, F64)
    cmd = to_rows(hover_command(p, n))
    rows, per_env = state_to_rows(state)
    rows_g, rows_m = rows, rows
    contacts = 0
    for _ in range(30):
        rows_g, ev_g, ct_g = step_vectors(p, c, rows_g, per_env, cmd, True)
        rows_m, ev_m, ct_m = step_vectors(p, c, rows_m, per_env, cmd, False)
        assert torch.equal(ct_g, ct_m)
        assert torch.allclose(ev_g, ev_m, atol=1e-12)
        contacts += int(ct_g.sum())
    for a, b in zip(rows_g, rows_m, strict=True):
        assert torch.allclose(a, b, atol=1e-12)
    assert contacts > n // 2


@pytest.mark.parametrize(("mu", "expected_vx"), [(0.0, 1.0), (0.1, 1.0 - 0.1 * 1.82 * 3.0), (0.5, 0.0)])
def test_coulomb_friction_on_oblique_impact(mu: float, expected_vx: float) -> None:
    """Fixed racket, no gravity: tangential speed drops by mu (1 + e) |u_n| until the ball sticks."""
    racket = RacketParams(friction=mu)
    p = SimParams(quad=QuadParams(gravity=0.0), racket=racket, ball_reaction=False, ball_drag=False,
                  control_dt=0.005)
    state = drop_state(p, 1, 0.005, ball_vel=torch.tensor([[1.0, 0.0, -3.0]], dtype=F64))
    state, ev = step(state, torch.zeros(1, 4, dtype=F64), p)
    assert ev.contact.any()
    assert abs(float(state.ball_vel[0, 0]) - expected_vx) < 1e-9
    assert abs(float(state.ball_vel[0, 2]) - 0.82 * 3.0) < 1e-9


def test_first_contact_is_the_earliest_substep_and_zero_without_one() -> None:
    """``ContactEvents.first`` against the argmax + gather it replaced, on random contact patterns with
    several contacts in a step (the earliest sub-step wins) and rows without any (zeros)."""
    from jugglerl.physics.state import ContactEvents

    gen = torch.Generator().manual_seed(0)
    n, s = 257, 4
    contact = torch.rand(n, s, generator=gen) < 0.3
    contact[:5] = False  # rows without a contact
    contact[5] = True  # a contact in every sub-step

    def field(*shape):
        return torch.where(contact.view(n, s, *([1] * (len(shape) - 2))), torch.randn(*shape, generator=gen), 0.0)

    ev = ContactEvents(contact=contact, position=field(n, s, 2), radius=field(n, s), relative_speed=field(n, s),
                       restitution=field(n, s), world_position=field(n, s, 3))
    idx = torch.argmax(contact.to(torch.int8), dim=1)
    ar = torch.arange(n)
    expected = (ev.radius[ar, idx], ev.relative_speed[ar, idx], ev.restitution[ar, idx], ev.world_position[ar, idx])
    for got, want in zip(ev.first(), expected, strict=True):
        assert torch.equal(got, want)
    assert torch.equal(ev.first()[3][:5], torch.zeros(5, 3)) and int(idx[5]) == 0
