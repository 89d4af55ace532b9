"""The ``behaviour`` experiment's analysis (the paper's Fig. 6-8).

* :func:`behaviour_geometry`: the sweet-spot and racket radii and the apex window the statistics and
  plots of a twin measure against.
* :func:`behaviour_summary`: the longest trial of a setting and its statistics (hits, length, mean ball
  displacement, share of hits in the sweet spot and of apexes in the window, the paper's mean beside
  them, the recorded trajectory): the ``behaviour`` entry of ``jugglerl experiment behaviour``'s JSON.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from jugglerl.twin.config import TwinConfig
    from jugglerl.twin.lockstep import TrialResult

PAPER_MEAN_BALL_XY_M = 0.129
"""The paper's mean horizontal ball displacement over its longest real-world trial, m."""


@dataclass(frozen=True)
class BehaviourGeometry:
    """What the behaviour statistics and plots measure against."""

    sweet_radius: float
    """Sweet-spot radius of the racket the twin flies, m."""
    outer_radius: float
    """Racket radius, m."""
    apex_window: tuple[float, float]
    """Apex window of the twin's task preset (low, high), m."""


def behaviour_geometry(twin: TwinConfig) -> BehaviourGeometry:
    """The twin's racket zones (its racket effects' when enabled, else the task preset's racket) and the
    task preset's apex window."""
    from jugglerl.task.config import TaskConfig

    task = TaskConfig.preset(twin.task_preset)
    racket = twin.racket if twin.racket.enabled else task.sim.racket
    return BehaviourGeometry(sweet_radius=racket.sweet_radius, outer_radius=racket.outer_radius,
                             apex_window=task.apex_window)


def behaviour_summary(trials: list[TrialResult], geometry: BehaviourGeometry) -> tuple[dict, TrialResult]:
    """(summary, longest trial) of ``trials`` (one setting's, recorded): the summary is ``{"trial": index
    of the longest, hits, seconds, end, mean_ball_xy_m, sweet_spot_fraction, apex_in_window_fraction,
    "paper_mean_ball_xy_m", "trajectory"}`` (JSON data; the first trial with the most successful hits)."""
    from jugglerl.twin.plots import behaviour_stats

    longest = max(trials, key=lambda r: r.successful_hits)
    summary = {"trial": trials.index(longest),
               **behaviour_stats(longest, geometry.sweet_radius, geometry.apex_window),
               "paper_mean_ball_xy_m": PAPER_MEAN_BALL_XY_M}
    summary["trajectory"] = longest.trajectory
    return summary, longest

