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
