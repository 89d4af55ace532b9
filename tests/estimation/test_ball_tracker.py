"""Ball tracker (the shared ball EKF + racket-hit resets) on simulated 120 Hz marker streams."""

from __future__ import annotations

import numpy as np
import pytest

from jugglerl.estimation.ball_tracker import BallTracker, BallTrackerConfig
from jugglerl.estimation.sensor_sim import evaluate_ball_tracker


def test_velocity_rmse_and_lag_away_from_hits():
    r = evaluate_ball_tracker(seconds=4.0, seed=3)
    assert r["hits"] >= 3 and r["resets"] >= r["hits"]  # every racket hit restarts the filter
    assert r["away_from_hits"]["rmse"] < 0.12  # m/s (measured ~0.06; finite differences: ~0.3)
    assert abs(r["away_from_hits"]["lag_s"]) <= 0.002


def test_estimate_extrapolates_between_markers():
    tr = BallTracker()
    with pytest.raises(ValueError, match="no marker"):
        tr.estimate(0.0)
    g = 9.81
    for k in range(30):  # free fall from rest at 2 m, 120 Hz
        t = k / 120.0
        tr.marker(t, np.array([0.0, 0.0, 2.0 - 0.5 * g * t * t]))
    t_end = 29 / 120.0
    p, v = tr.estimate(t_end + 0.004)
    assert v[2] == pytest.approx(-g * (t_end + 0.004), abs=0.1)
    assert p[2] < 2.0 - 0.5 * g * t_end**2


def test_gate_must_be_positive():
    with pytest.raises(ValueError, match="reset_gate"):
        BallTrackerConfig(reset_gate=0.0)
