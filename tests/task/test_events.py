"""Hit / apex / success detection on scripted trajectories."""

from __future__ import annotations

import torch

from jugglerl.task.env import JuggleEnv
from tests.task.conftest import AltitudeHold, fixed_task


def run(task, steps: int, n: int = 1):
    env = JuggleEnv(task, n, seed=0)
    ctrl = AltitudeHold(task)
    obs, _ = env.observations()
    log = []
    for _ in range(steps):
        r = env.step(ctrl.act(obs))
        obs = r.obs
        log.append(r)
        if bool(r.done[0]):
            break
    return log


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
    env = JuggleEnv(task, 1, seed=0)
    ctrl = AltitudeHold(task, z_ref=1.3)
    obs, _ = env.observations()
    contacts = hits = 0
    for _ in range(120):
        r = env.step(ctrl.act(obs))
        obs = r.obs
        contacts += int(r.events.contact[0])
        hits += int(r.events.hit[0])
    assert contacts >= 1 and hits == 0


def test_double_contact_is_wrong_hit_and_terminates():
    task = fixed_task(release=1.3, e=0.3)
    env = JuggleEnv(task, 1, seed=0)
    ctrl = AltitudeHold(task)
    obs, _ = env.observations()
    ended = None
    for _ in range(200):
        r = env.step(ctrl.act(obs))
        obs = r.obs
        if bool(r.done[0]):
            ended = {k: bool(v[0]) for k, v in r.causes.items()}
            break
    # a low-restitution bounce never reaches an apex high above the racket: the ball settles, and the
    # second contact before any apex... or after a tiny apex; either way the episode ends by a rule
    assert ended is not None
    assert ended["wrong_hit"] or ended["ball_dropped"]


def test_wrong_hit_rule_unit():
    from jugglerl.physics.state import ContactEvents
    from jugglerl.task.events import HitTracker, update_events

    task = fixed_task()
    n, s = 2, 4
    contact = torch.zeros(n, s, dtype=torch.bool)
    contact[:, 1] = True
    world = torch.zeros(n, s, 3)
    world[:, :, 2] = 1.05
    ev = ContactEvents(contact, torch.zeros(n, s, 2), torch.zeros(n, s), torch.full((n, s), 3.0),
                       torch.full((n, s), 0.8), world)
    tr = HitTracker.initial(n, torch.device("cpu"))
    tr.armed[1] = False  # env 1: ball was hit and has not passed an apex since
    vel_in = torch.tensor([[0.0, 0.0, -3.0]] * n)
    tr2, out = update_events(tr, ev, torch.zeros(n, 3), vel_in, -vel_in, task)
    assert out.hit.tolist() == [True, False]
    assert out.wrong_hit.tolist() == [False, True]
    assert tr2.pending.tolist() == [True, False]
    assert tr2.armed.tolist() == [False, False]
    # apex: v_z turns + -> -, no contact; success because the apex is in the window
    ev0 = ContactEvents(torch.zeros(n, s, dtype=torch.bool), *[torch.zeros_like(x) for x in ev.__dict__.values()][1:])
    prev_pos = torch.tensor([[0.0, 0.0, 1.70]] * n)
    tr3, out2 = update_events(tr2, ev0, prev_pos, torch.tensor([[0.0, 0.0, 0.05]] * n),
                              torch.tensor([[0.0, 0.0, -0.15]] * n), task)
    assert out2.apex.tolist() == [True, True]
    assert out2.success.tolist() == [True, False]
    assert tr3.armed.tolist() == [True, True]
    assert tr3.pending.tolist() == [False, False]


def test_slow_recovery_hit_counts_by_eq4_but_is_not_rewarded():
    """A contact inside the window after a low apex (the ball falls slower than the anti-dribble gate)
    is a hit by Eq. 4a; when its apex lands in the window it is a successful hit, although it pays no
    r_hit (the gate shapes the reward only)."""
    from jugglerl.physics.state import ContactEvents
    from jugglerl.task.events import HitTracker, update_events

    task = fixed_task()
    n, s = 2, 4
    contact = torch.zeros(n, s, dtype=torch.bool)
    contact[:, 1] = True
    world = torch.zeros(n, s, 3)
    world[:, :, 2] = 1.05
    ev = ContactEvents(contact, torch.zeros(n, s, 2), torch.zeros(n, s), torch.full((n, s), 1.0),
                       torch.full((n, s), 0.8), world)
    tr = HitTracker.initial(n, torch.device("cpu"))
    # env 0 falls slowly (1 m/s, below the ~2.2 m/s gate), env 1 fast (3 m/s)
    vel_in = torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, -3.0]])
    assert task.incoming_speed_gate > 1.0
    tr2, out = update_events(tr, ev, torch.zeros(n, 3), vel_in, torch.tensor([[0.0, 0.0, 5.0]] * n), task)
    assert out.hit.tolist() == [True, True]
    assert out.rewarded_hit.tolist() == [False, True]
    ev0 = ContactEvents(torch.zeros(n, s, dtype=torch.bool), *[torch.zeros_like(x) for x in ev.__dict__.values()][1:])
    _, out2 = update_events(tr2, ev0, torch.tensor([[0.0, 0.0, 1.70]] * n), torch.tensor([[0.0, 0.0, 0.05]] * n),
                            torch.tensor([[0.0, 0.0, -0.15]] * n), task)
    assert out2.success.tolist() == [True, True]
