"""The bounce memory estimates the racket's drop-test restitution from consecutive observations."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from jugglerl.task.bounce_memory import BounceMemory, update_bounce_memory
from jugglerl.task.env import JuggleEnv
from tests.task.conftest import AltitudeHold, fixed_task


@pytest.mark.parametrize("e", [0.72, 0.82, 0.9])
def test_estimate_matches_the_drop_test_restitution(e: float) -> None:
    """Drops on the hovering drone (release 1.75 m): after the first bounce the feature says the
    restitution to within 0.02, and the observation is 26-d with the features last."""
    task = replace(fixed_task(release=1.75, e=e), bounce_features=True)
    env = JuggleEnv(task, 1, seed=0)
    ctrl = AltitudeHold(task)
    obs, _ = env.observations()
    assert obs.shape == (1, 26) and float(obs[0, 24]) == 0.0
    seen_at = None
    for k in range(60):
        r = env.step(ctrl.act(obs[:, :24]))
        obs = r.obs
        if bool(r.events.contact[0]):
            seen_at = k
            break
    assert seen_at is not None
    assert float(obs[0, 24]) == 1.0
    assert abs(float(obs[0, 25]) - e) < 0.02


def test_no_bounce_no_estimate_and_reset_clears() -> None:
    mem = BounceMemory.initial(2)
    obs = torch.zeros(2, 24)
    obs[:, 23] = 0.5  # ball 0.5 m above the drone, falling smoothly: no bounce
    obs[:, 20] = -2.0
    nxt = obs.clone()
    nxt[:, 20] = -2.2
    mem = update_bounce_memory(mem, obs, nxt, 0.02, 9.81)
    assert mem.seen.tolist() == [0.0, 0.0] and mem.restitution.tolist() == [0.0, 0.0]
    # a bounce right above the racket: v -3 -> +2.4 with the drone at rest: e = (5.4 + 0.196)/(3 + 0.098) - 1
    obs[:, 23], obs[:, 20] = 0.1, -3.0
    nxt[:, 20] = 2.4
    mem = update_bounce_memory(mem, obs, nxt, 0.02, 9.81)
    expected = (5.4 + 0.02 * 9.81) / (3.0 + 0.01 * 9.81) - 1.0
    assert torch.allclose(mem.restitution, torch.full((2,), expected))
    mem = mem.where(torch.tensor([True, False]), BounceMemory.initial(2))
    assert mem.seen.tolist() == [0.0, 1.0]


def test_apex_feature_is_the_ballistic_peak_of_a_synthetic_throw() -> None:
    """A drag-free ball thrown up at 3.1 m/s from 1.25 m, sampled every 20 ms: the apex feature is set
    once the velocity turns and equals the closed-form peak z0 + v0^2 / (2 g) to well under 1 mm."""
    g, dt, z0, v0 = 9.81, 0.02, 1.25, 3.1
    mem = BounceMemory.initial(1)
    prev = None
    for k in range(40):
        t = k * dt
        obs = torch.zeros(1, 24)
        obs[0, 2] = 1.0  # drone at 1 m, at rest
        obs[0, 17], obs[0, 20] = z0 + v0 * t - 0.5 * g * t * t, v0 - g * t
        obs[0, 23] = obs[0, 17] - 1.0
        if prev is not None:
            mem = update_bounce_memory(mem, prev, obs, dt, g)
            if float(obs[0, 20]) > 0:
                assert float(mem.apex_seen[0]) == 0.0  # still rising: no apex yet
        prev = obs
    assert float(mem.apex_seen[0]) == 1.0
    assert abs(float(mem.last_apex[0]) - (z0 + v0 * v0 / (2 * g))) < 2e-4
    assert mem.features(apex=True).shape == (1, 4) and mem.features().shape == (1, 2)


def test_no_apex_near_the_racket_and_apex_off_keeps_the_fields() -> None:
    """A velocity sign change with the ball 0.1 m above the drone (a dribble, or the contact itself) is
    not an apex; with ``apex=False`` the apex fields are left as they are."""
    mem = BounceMemory.initial(1)
    obs = torch.zeros(1, 24)
    obs[0, 17], obs[0, 23], obs[0, 20] = 1.1, 0.1, 0.05
    nxt = obs.clone()
    nxt[0, 20] = -0.15
    assert float(update_bounce_memory(mem, obs, nxt, 0.02, 9.81).apex_seen[0]) == 0.0
    obs[0, 17], obs[0, 23] = 1.7, 0.7
    assert float(update_bounce_memory(mem, obs, nxt, 0.02, 9.81).apex_seen[0]) == 1.0
    off = update_bounce_memory(mem, obs, nxt, 0.02, 9.81, apex=False)
    assert float(off.apex_seen[0]) == 0.0 and float(off.last_apex[0]) == 0.0


def test_env_apex_feature_follows_the_true_flight() -> None:
    """In the env (28-d observation, the apex features last): after the first bounce off the hovering
    drone, the last-apex feature is the highest ball height of that flight to within 3 mm (the control
    steps sample the flight every 20 ms; the feature extrapolates to the peak between them)."""
    task = replace(fixed_task(release=1.75, e=0.82), bounce_features=True, apex_features=True)
    env = JuggleEnv(task, 1, seed=0)
    ctrl = AltitudeHold(task)
    obs, _ = env.observations()
    assert obs.shape == (1, 28) and float(obs[0, 26]) == 0.0
    bounced, highest = False, -1.0
    for _ in range(150):
        r = env.step(ctrl.act(obs[:, :24]))
        obs = r.obs
        if bool(r.events.contact[0]):
            if bounced:
                break  # the second contact ends the first flight
            bounced, highest = True, -1.0
        if bounced:
            highest = max(highest, float(env.task_state.sim.ball_pos[0, 2]))
            if float(obs[0, 26]) == 1.0 and float(obs[0, 20]) < -1.0:
                break  # falling well past the apex
    assert bounced and float(obs[0, 26]) == 1.0
    assert 0.0 <= float(obs[0, 27]) - highest < 3e-3


def test_apex_features_need_the_bounce_features() -> None:
    from jugglerl.task.bounce_memory import StreamObservation, observation_names
    from jugglerl.task.interface import observation_width

    with pytest.raises(ValueError, match="bounce_features"):
        replace(fixed_task(), apex_features=True)
    with pytest.raises(ValueError, match="bounce"):
        observation_width(False, True)
    with pytest.raises(ValueError, match="bounce"):
        StreamObservation(False, 0.02, 9.81, apex_features=True)
    assert observation_width(True, True) == 28 and observation_names(True, True)[-2:] == ["apex_seen", "last_apex_z"]
