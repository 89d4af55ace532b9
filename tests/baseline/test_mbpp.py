"""MBPP end to end: juggles from a high release through the one evaluation loop."""

import pytest
import torch

from jugglerl.baseline import MBPPConfig, MBPPController
from jugglerl.evaluation.evaluate import evaluate
from jugglerl.registry import make_task
from jugglerl.task.env import JuggleEnv


def test_end_to_end_episode_from_a_high_release_scores_at_least_5_hits():
    torch.manual_seed(0)
    task = make_task("paper-sim", release_height=4.0)  # restitution still randomised per env
    ctrl = MBPPController(task, 2)
    result = evaluate(ctrl, task, episodes=2, seconds=10.0, seed=0)
    assert result.min_successful_hits >= 5, result.successful_hits


@pytest.mark.slow
def test_mean_apex_height_follows_the_target_and_counts_the_misses_by_side():
    # MBPP aiming low vs high in paper-sim's window (2.85-3.2 m): the reported mean apex height moves
    # with the aim, and every scored apex is inside, below or above the window
    task = make_task("paper-sim", release_height=4.0, restitution=0.82)
    lo, hi = (evaluate(MBPPController(task, 2, MBPPConfig(target_apex=z)), task, episodes=2, seconds=10.0, seed=0)
              for z in (2.9, 3.15))
    assert lo.apex_window_m == [2.85, 3.2]
    assert lo.mean_apex_z_m + 0.1 < hi.mean_apex_z_m
    for r in (lo, hi):
        assert 2.6 < r.mean_apex_z_m < 3.4
        assert 0.0 <= r.apex_below_window + r.apex_above_window <= 1.0


def test_reset_clears_only_masked_rows_and_actions_are_bounded():
    task = make_task("paper-sim", release_height=4.0)
    env = JuggleEnv(task, 3, seed=0)
    ctrl = MBPPController(task, 3, MBPPConfig(seed=1))
    obs, _ = env.observations()
    for _ in range(5):
        act = ctrl.act(obs)
        assert act.shape == (3, 4) and bool((act.abs() <= 1).all())
        obs = env.step(act).obs
    before = ctrl.kf.pos.clone()
    ctrl.reset(torch.tensor([False, True, False]))
    assert bool(ctrl.need_init[1]) and not bool(ctrl.need_init[0])
    assert torch.equal(ctrl.kf.pos[0], before[0])


def test_bad_config_raises():
    with pytest.raises(ValueError, match="restitution"):
        MBPPConfig(restitution=1.5)
    with pytest.raises(ValueError, match="contact_heights"):
        MBPPController(make_task("paper-sim"), 1, MBPPConfig(contact_heights=(0.5,)))
