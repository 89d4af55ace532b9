"""The seven reward terms on hand-made states, against the paper's Eq. 6."""

from __future__ import annotations

import math

import torch

from jugglerl.physics.rotations import quat_from_euler
from jugglerl.task.config import REWARD_TERMS, RewardWeights
from jugglerl.task.events import StepEvents
from jugglerl.task.rewards import reward_terms


def events(hit: bool, success: bool, radius: float, apex: float = 1.75, miss: float | None = None) -> StepEvents:
    """One env's step events; ``miss``: the horizontal distance of a miss (None: no miss)."""
    t = torch.tensor
    return StepEvents(contact=t([hit]), hit=t([hit]), rewarded_hit=t([hit]), wrong_hit=t([False]), apex=t([success]),
                      apex_z=t([1.7 if success else 0.0]), success=t([success]), scored_apex=t([success]),
                      contact_radius=t([radius]), contact_z=t([1.05]),
                      predicted_apex_z=t([apex if hit else 0.0]), miss=t([miss is not None]),
                      miss_distance=t([0.0 if miss is None else miss]))


def test_terms_match_equation_6():
    quad = torch.tensor([[0.3, 0.4, 1.0]])  # d_quad = 0.5
    ball = torch.tensor([[0.3, 1.4, 1.8]])  # d_xy = 1.0
    yaw = 0.2
    quat = quat_from_euler(torch.tensor([0.0]), torch.tensor([0.0]), torch.tensor([yaw]))
    a = torch.tensor([[0.1, 0.2, 0.0, 0.0]])
    a_prev = torch.tensor([[0.1, -0.1, 0.4, 0.0]])  # ||a - a_prev|| = 0.5
    terms = reward_terms(RewardWeights(), events(True, True, 0.02), quad, quat, ball, a, a_prev)
    assert tuple(terms) == REWARD_TERMS
    expect = {
        "hit": 50.0,
        "apex": 50.0,
        "rpos": 1.0 / (1.0 + 1.0),
        "contact": 10.0 * math.exp(-5 * 0.02),
        "xy": -0.5,
        "smooth": 2.0 * math.exp(-0.5),
        "spin": -10.0 * yaw,
    }
    for k, v in expect.items():
        assert abs(float(terms[k][0]) - v) < 1e-5, k


def test_rpos_saturates_below_20cm_and_indicators_off():
    quad = torch.tensor([[0.0, 0.0, 1.0]])
    ball = torch.tensor([[0.05, 0.0, 1.5]])
    quat = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    a = torch.zeros(1, 4)
    terms = reward_terms(RewardWeights(), events(False, False, 0.0), quad, quat, ball, a, a)
    assert abs(float(terms["rpos"][0]) - 1 / 1.2) < 1e-6
    assert float(terms["hit"][0]) == 0 and float(terms["apex"][0]) == 0 and float(terms["contact"][0]) == 0
    assert abs(float(terms["smooth"][0]) - 2.0) < 1e-6
    assert float(terms["xy"][0]) == 0 and abs(float(terms["spin"][0])) < 1e-6


def test_zero_weight_disables_a_term():
    quad = torch.tensor([[0.3, 0.4, 1.0]])
    quat = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    a = torch.zeros(1, 4)
    w = RewardWeights(xy=0.0, hit=0.0)
    terms = reward_terms(w, events(True, False, 0.0), quad, quat, quad, a, a)
    assert float(terms["xy"][0]) == 0.0 and float(terms["hit"][0]) == 0.0
    assert float(terms["contact"][0]) == 10.0


def test_apex_shaping_pays_at_the_hit_by_the_predicted_apex():
    """r_apex_shaping = w exp(-|z_pred - z_mid| / s) on a hit, 0 otherwise and 0 with weight 0 (the
    paper's recipe)."""
    import math

    w = RewardWeights(apex_shaping=25.0, apex_shaping_scale=0.2)
    z = torch.zeros(1, 3)
    q = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    a = torch.zeros(1, 4)
    ev = events(True, False, 0.0)
    terms = reward_terms(w, ev, z, q, z, a, a, apex_window=(1.6, 1.85))
    assert abs(float(terms["apex_shaping"][0]) - 25.0 * math.exp(-abs(1.75 - 1.725) / 0.2)) < 1e-5
    assert float(reward_terms(w, events(False, False, 0.0), z, q, z, a, a, apex_window=(1.6, 1.85))
                 ["apex_shaping"][0]) == 0.0
    assert float(reward_terms(RewardWeights(), ev, z, q, z, a, a, apex_window=(1.6, 1.85))["apex_shaping"][0]) == 0.0


def test_apex_shaping_peaks_where_apex_shaping_at_says():
    """``apex_shaping_at`` moves the peak inside the window: 0.25 of (2.85, 3.2) is 2.9375 m, where the
    term pays its full weight; the centre then pays less. Out-of-range fractions are refused."""
    import math

    import pytest

    from jugglerl.task.config import TaskConfig

    z = torch.zeros(1, 3)
    q = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    a = torch.zeros(1, 4)
    w = RewardWeights(apex_shaping=25.0, apex_shaping_scale=0.2, apex_shaping_at=0.25)
    at_peak = reward_terms(w, events(True, False, 0.0, apex=2.9375), z, q, z, a, a, apex_window=(2.85, 3.2))
    at_mid = reward_terms(w, events(True, False, 0.0, apex=3.025), z, q, z, a, a, apex_window=(2.85, 3.2))
    assert abs(float(at_peak["apex_shaping"][0]) - 25.0) < 1e-4
    assert abs(float(at_mid["apex_shaping"][0]) - 25.0 * math.exp(-0.0875 / 0.2)) < 1e-4
    with pytest.raises(ValueError, match="apex_shaping_at"):
        TaskConfig(rewards=RewardWeights(apex_shaping_at=1.5))


def test_near_miss_is_graded_by_distance_paid_on_a_miss_only_and_off_by_default():
    z, q, a = torch.tensor([[0.0, 0.0, 1.0]]), torch.tensor([[1.0, 0.0, 0.0, 0.0]]), torch.zeros(1, 4)
    w = RewardWeights(near_miss=50.0, near_miss_scale=0.05)
    near = float(reward_terms(w, events(False, False, 0.0, miss=0.06), z, q, z, a, a)["near_miss"][0])
    far = float(reward_terms(w, events(False, False, 0.0, miss=0.12), z, q, z, a, a)["near_miss"][0])
    assert abs(near - 50.0 * math.exp(-0.06 / 0.05)) < 1e-4 and abs(far - 50.0 * math.exp(-0.12 / 0.05)) < 1e-4
    assert float(reward_terms(w, events(True, False, 0.02), z, q, z, a, a)["near_miss"][0]) == 0.0
    # the paper's recipe: off
    assert float(reward_terms(RewardWeights(), events(False, False, 0.0, miss=0.06), z, q, z, a, a)
                 ["near_miss"][0]) == 0.0
    # never worth more than the hit it replaces
    assert near < RewardWeights().hit
