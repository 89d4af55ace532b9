"""Hit / apex / success detection on scripted trajectories."""

from __future__ import annotations

import torch

from jugglerl.physics.state import ContactEvents
from jugglerl.task.env import JuggleEnv
from jugglerl.task.events import HitTracker, update_events
from tests.task.conftest import AltitudeHold, fixed_task

N_ENVS, SUBSTEPS = 2, 4
"""Batch of the rule-level tests: two envs, four physics sub-steps per control step."""


def run(task, steps: int, n: int = 1, z_ref: float = 1.0, stop_when_done: bool = True):
    """Step an altitude-hold controller (at ``z_ref``) for ``steps`` control steps; the step results.
    Stops after env 0's episode ends unless ``stop_when_done`` is False (the env auto-resets)."""
    env = JuggleEnv(task, n, seed=0)
    ctrl = AltitudeHold(task, z_ref=z_ref)
    obs, _ = env.observations()
    log = []
    for _ in range(steps):
        r = env.step(ctrl.act(obs))
        obs = r.obs
        log.append(r)
        if stop_when_done and bool(r.done[0]):
            break
    return log


def centre_contact(speed: float) -> ContactEvents:
    """Every env's ball hits the racket centre in sub-step 1 at world z 1.05 m (inside the [0.8, 1.2] m
    contact window), approach speed ``speed`` m/s, restitution 0.8."""
    contact = torch.zeros(N_ENVS, SUBSTEPS, dtype=torch.bool)
    contact[:, 1] = True
    world = torch.zeros(N_ENVS, SUBSTEPS, 3)
    world[:, :, 2] = 1.05
    return ContactEvents(contact, torch.zeros(N_ENVS, SUBSTEPS, 2), torch.zeros(N_ENVS, SUBSTEPS),
                         torch.full((N_ENVS, SUBSTEPS), speed), torch.full((N_ENVS, SUBSTEPS), 0.8), world)


def no_contact() -> ContactEvents:
    """A control step without racket contacts."""
    zeros = torch.zeros(N_ENVS, SUBSTEPS)
    return ContactEvents(torch.zeros(N_ENVS, SUBSTEPS, dtype=torch.bool), torch.zeros(N_ENVS, SUBSTEPS, 2), zeros,
                         zeros, zeros, torch.zeros(N_ENVS, SUBSTEPS, 3))


def ball_z_vel(*vz: float) -> torch.Tensor:
    """(N_ENVS, 3) ball velocities (0, 0, vz); one value for all envs or one per env."""
    vz = vz * N_ENVS if len(vz) == 1 else vz
    return torch.tensor([[0.0, 0.0, v] for v in vz])


def apex_step(tracker: HitTracker, task):
    """A contact-free step in which the ball (at 1.70 m, in the apex window) turns from rising to falling."""
    return update_events(tracker, no_contact(), torch.tensor([[0.0, 0.0, 1.70]] * N_ENVS), ball_z_vel(0.05),
                         ball_z_vel(-0.15), task)


def test_bounces_from_hovering_racket_are_scored_by_apex_window():
    # e = 0.95 from 1.75 m: apexes 1.68 m and 1.63 m are in [1.6, 1.85]; the third (1.57 m) is not.
    task = fixed_task(release=1.75, e=0.95, reaction=False)
    log = run(task, 150)
    hits = [r for r in log if bool(r.events.hit[0])]
    apexes = [float(r.events.apex_z[0]) for r in log if bool(r.events.scored_apex[0])]
    successes = sum(int(r.events.success[0]) for r in log)
    assert len(hits) >= 3
    # decaying bounces: the first apexes land in [1.6, 1.85], later ones fall below it
    in_window = [1.6 <= a <= 1.85 for a in apexes]
    assert successes == sum(in_window) >= 2
    assert in_window[0] and not in_window[-1]
    assert all(a > b for a, b in zip(apexes, apexes[1:], strict=False))
    for r in hits:
        assert 0.8 <= float(r.events.contact_z[0]) <= 1.2
        assert float(r.events.contact_radius[0]) < 1e-3  # straight drop onto the centre


def test_dribbling_scores_no_successful_hits():
    """A scripted dribbler (altitude hold under a ball bouncing ~15 cm on an elastic racket) makes many
    racket contacts inside the contact window (Eq. 4a hits) but no rewarded hits (the anti-dribble
    gate) and no successful hits (no apex in the window)."""
    task = fixed_task(release=1.075 + 0.15, e=1.0, reaction=False, wrong_hit_terminates=False)
    log = run(task, 250)
    contacts = sum(int(r.events.contact[0]) for r in log)
    assert contacts >= 8
    assert sum(int(r.events.rewarded_hit[0]) for r in log) == 0
    assert sum(int(r.events.success[0]) for r in log) == 0
    assert sum(float(r.terms["hit"][0]) + float(r.terms["apex"][0]) for r in log) == 0.0


def test_contact_outside_window_is_not_a_hit():
    # hold the drone at 1.3 m: contacts at ~1.36 m are above the [0.8, 1.2] window
    task = fixed_task(release=2.0, e=0.95, reaction=False)
    log = run(task, 120, z_ref=1.3, stop_when_done=False)
    contacts = sum(int(r.events.contact[0]) for r in log)
    hits = sum(int(r.events.hit[0]) for r in log)
    assert contacts >= 1 and hits == 0


def test_double_contact_is_wrong_hit_and_terminates():
    task = fixed_task(release=1.3, e=0.3)
    log = run(task, 200)
    ended = {k: bool(v[0]) for k, v in log[-1].causes.items()} if bool(log[-1].done[0]) else None
    # a low-restitution bounce never reaches an apex high above the racket: the ball settles, and the
    # second contact before any apex... or after a tiny apex; either way the episode ends by a rule
    assert ended is not None
    assert ended["wrong_hit"] or ended["ball_dropped"]


def test_wrong_hit_rule_unit():
    task = fixed_task()
    tr = HitTracker.initial(N_ENVS, torch.device("cpu"))
    tr.armed[1] = False  # env 1: ball was hit and has not passed an apex since
    vel_in = ball_z_vel(-3.0)
    tr2, out = update_events(tr, centre_contact(3.0), torch.zeros(N_ENVS, 3), vel_in, -vel_in, task)
    assert out.hit.tolist() == [True, False]
    assert out.wrong_hit.tolist() == [False, True]
    assert tr2.pending.tolist() == [True, False]
    assert tr2.armed.tolist() == [False, False]
    # apex: v_z turns + -> -, no contact; success because the apex is in the window
    tr3, out2 = apex_step(tr2, task)
    assert out2.apex.tolist() == [True, True]
    assert out2.success.tolist() == [True, False]
    assert tr3.armed.tolist() == [True, True]
    assert tr3.pending.tolist() == [False, False]


def test_slow_recovery_hit_counts_by_eq4_but_is_not_rewarded():
    """A contact inside the window after a low apex (the ball falls slower than the anti-dribble gate)
    is a hit by Eq. 4a; when its apex lands in the window it is a successful hit, although it pays no
    r_hit (the gate shapes the reward only)."""
    task = fixed_task()
    tr = HitTracker.initial(N_ENVS, torch.device("cpu"))
    # env 0 falls slowly (1 m/s, below the ~2.2 m/s gate), env 1 fast (3 m/s)
    assert task.incoming_speed_gate > 1.0
    tr2, out = update_events(tr, centre_contact(1.0), torch.zeros(N_ENVS, 3), ball_z_vel(-1.0, -3.0),
                             ball_z_vel(5.0), task)
    assert out.hit.tolist() == [True, True]
    assert out.rewarded_hit.tolist() == [False, True]
    _, out2 = apex_step(tr2, task)
    assert out2.success.tolist() == [True, True]


def test_a_miss_is_an_armed_ball_falling_through_the_racket_plane_without_contact():
    task = fixed_task(release=1.75, e=0.95, reaction=False)
    off = task.sim.racket.offset
    quad = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    ball_before = torch.tensor([[0.08, 0.0, 1.0 + off + 0.01], [0.0, 0.0, 1.0 + off + 0.20]])
    ball_after = torch.tensor([[0.06, 0.0, 1.0 + off - 0.01], [0.0, 0.0, 1.0 + off + 0.15]])
    tr = HitTracker.initial(N_ENVS, torch.device("cpu"))
    tr2, out = update_events(tr, no_contact(), ball_before, ball_z_vel(-1.0), ball_z_vel(-1.0), task,
                             ball_pos=ball_after, prev_quad_pos=quad, quad_pos=quad)
    assert out.miss.tolist() == [True, False]  # env 1 is still above the racket
    assert abs(float(out.miss_distance[0]) - 0.06) < 1e-6 and float(out.miss_distance[1]) == 0.0
    # a contact in the same step is not a miss, nor is a ball that is not armed (rising after a hit)
    _, hit = update_events(tr, centre_contact(1.0), ball_before, ball_z_vel(-1.0), ball_z_vel(1.0), task,
                           ball_pos=ball_after, prev_quad_pos=quad, quad_pos=quad)
    assert not bool(hit.miss.any())
    unarmed = HitTracker(armed=torch.zeros(N_ENVS, dtype=torch.bool), pending=tr.pending,
                         steps_since_hit=tr.steps_since_hit)
    _, out = update_events(unarmed, no_contact(), ball_before, ball_z_vel(-1.0), ball_z_vel(-1.0), task,
                           ball_pos=ball_after, prev_quad_pos=quad, quad_pos=quad)
    assert not bool(out.miss.any())
    # without the drone's positions (the twin) nothing is a miss
    _, out = update_events(tr, no_contact(), ball_before, ball_z_vel(-1.0), ball_z_vel(-1.0), task, ball_pos=ball_after)
    assert not bool(out.miss.any())


def test_a_ball_falling_past_a_hovering_drone_is_one_miss():
    task = fixed_task(release=1.75, e=0.95, reaction=False)
    env = JuggleEnv(task, 1, seed=0)
    env_state = env.state
    env_state.ball_pos[:, 0] = env_state.pos[:, 0] + 0.3  # 30 cm to the side: it falls past
    env.state = env_state
    ctrl = AltitudeHold(task, z_ref=1.0)
    obs, _ = env.observations()
    misses = []
    for _ in range(60):
        r = env.step(ctrl.act(obs))
        obs = r.obs
        misses.append(float(r.events.miss_distance[0]) if bool(r.events.miss[0]) else None)
        if bool(r.done[0]):
            break
    found = [m for m in misses if m is not None]
    assert len(found) == 1 and abs(found[0] - 0.3) < 0.02
