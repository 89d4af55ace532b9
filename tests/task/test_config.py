from __future__ import annotations

import math

import pytest

from jugglerl.task.config import PRESETS, DomainRandomization, TaskConfig


def test_presets_and_unknown_name():
    real = TaskConfig.preset("real")
    assert real.apex_window == (1.6, 1.85) and real.dr.ball_z == (1.5, 2.0)
    sim = TaskConfig.preset("paper-sim")
    assert sim.apex_window == (2.85, 3.2) and sim.dr.ball_z[1] == 4.5
    with pytest.raises(ValueError, match="valid presets: .*real"):
        TaskConfig.preset("nope")
    assert set(PRESETS) >= {"real", "paper-sim"}


def test_cycle_limited_max():
    real = TaskConfig.preset("real")
    rise = 1.6 - 1.2
    t = 2 * math.sqrt(2 * rise / 9.81)
    assert abs(real.min_cycle_time - t) < 1e-9
    assert abs(real.cycle_limited_max_hits(60) - 60 / t) < 1e-9  # ~105 hits


def test_bad_config_values():
    with pytest.raises(ValueError, match="contact_window"):
        TaskConfig(contact_window=(1.2, 0.8))
    with pytest.raises(ValueError, match="restitution"):
        TaskConfig(dr=DomainRandomization(restitution=(0.5, 1.5)))
    with pytest.raises(ValueError, match="ball_z"):
        TaskConfig(dr=DomainRandomization(ball_z=(2.0,)))


def test_unchanged_overrides_are_reported() -> None:
    from jugglerl.task.overrides import unchanged_overrides
    from jugglerl.training.config import RECIPES

    task = TaskConfig.preset("paper-sim")
    recipe = list(RECIPES["adaptive"])
    assert "dr.ball_xy=-0.12,0.12" in recipe
    extra = ["dr.ball_xy=-0.12,0.12", "rewards.near_miss=50", "rewards.near_miss=50", "dr.ball_xy=-0.16,0.16"]
    assert unchanged_overrides(task, recipe, extra) == ["dr.ball_xy=-0.12,0.12", "rewards.near_miss=50"]
    assert unchanged_overrides(task, [], ["episode_length=500"]) == ["episode_length=500"]  # the default
