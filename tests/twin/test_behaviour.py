"""The behaviour experiment's analysis (longest trial, its statistics, the racket zones)."""

from __future__ import annotations

import math
from dataclasses import replace

from jugglerl.task.config import TaskConfig
from jugglerl.twin.behaviour import (
    PAPER_MEAN_BALL_XY_M,
    BehaviourGeometry,
    behaviour_geometry,
    behaviour_summary,
)
from jugglerl.twin.config import RacketEffects, twin_preset
from jugglerl.twin.lockstep import TrialResult


def _trial(hits: int, contact_xy=(), apex_z=(), seconds: float = 10.0) -> TrialResult:
    return TrialResult(successful_hits=hits, hits=hits, contacts=hits, seconds=seconds, end="dropped",
                       release_height=1.65, mean_ball_xy_m=0.1 + hits / 1000, apex_z=list(apex_z),
                       contact_xy=list(contact_xy), trajectory={"t": [0.0, 0.02], "hits": [hits, hits]})


def test_geometry_is_the_twin_racket_when_it_has_one_else_the_preset_racket():
    paper = twin_preset("paper")
    g = behaviour_geometry(paper)
    assert g == BehaviourGeometry(paper.racket.sweet_radius, paper.racket.outer_radius,
                                  TaskConfig.preset(paper.task_preset).apex_window)
    odd = replace(paper, racket=RacketEffects(sweet_radius=0.03, outer_radius=0.2))
    assert behaviour_geometry(odd).sweet_radius == 0.03 and behaviour_geometry(odd).outer_radius == 0.2
    ideal = twin_preset("ideal")
    racket = TaskConfig.preset(ideal.task_preset).sim.racket
    assert not ideal.racket.enabled
    assert behaviour_geometry(ideal) == BehaviourGeometry(racket.sweet_radius, racket.outer_radius,
                                                          TaskConfig.preset(ideal.task_preset).apex_window)


def test_summary_of_the_longest_trial():
    g = BehaviourGeometry(sweet_radius=0.05, outer_radius=0.1, apex_window=(1.6, 1.85))
    trials = [_trial(3), _trial(7, contact_xy=[(0.0, 0.01), (0.04, 0.04), (0.0, -0.02), (0.09, 0.0)],
                                apex_z=[1.7, 1.9, 1.65, 1.5], seconds=42.0), _trial(7), _trial(1)]
    summary, longest = behaviour_summary(trials, g)
    assert longest is trials[1]  # the first of the longest
    assert list(summary) == ["trial", "hits", "seconds", "end", "mean_ball_xy_m", "sweet_spot_fraction",
                             "apex_in_window_fraction", "paper_mean_ball_xy_m", "trajectory"]  # the JSON's order
    assert summary["trial"] == 1 and summary["hits"] == 7 and summary["seconds"] == 42.0
    assert summary["end"] == "dropped" and summary["mean_ball_xy_m"] == trials[1].mean_ball_xy_m
    assert summary["sweet_spot_fraction"] == 0.5  # (0, .01) and (0, -.02) inside 5 cm; (.04, .04) is 5.7 cm out
    assert summary["apex_in_window_fraction"] == 0.5
    assert summary["paper_mean_ball_xy_m"] == PAPER_MEAN_BALL_XY_M == 0.129
    assert summary["trajectory"] is trials[1].trajectory
    empty, _ = behaviour_summary([_trial(0)], g)
    assert math.isnan(empty["sweet_spot_fraction"]) and math.isnan(empty["apex_in_window_fraction"])

