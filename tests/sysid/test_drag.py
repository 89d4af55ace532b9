"""C_d from free-flight throws (target: within 10 %), and the fitting helper on an exact track."""

from __future__ import annotations

import numpy as np
import pytest

from jugglerl.sysid.drag import fit_drag
from jugglerl.sysid.fitting import fit_flight, integrate_ball
from jugglerl.sysid.log_format import make_log


def test_drag_coefficient_from_noisy_throws_within_10_percent(synth_logs, true_params):
    fit = fit_drag(synth_logs["throw"], true_params.ball, true_params.quad.gravity)
    assert abs(fit.drag_coefficient / true_params.ball.drag_coefficient - 1.0) < 0.10
    assert fit.tracks == 8 and fit.rms_m < 0.0015
    assert fit.drag_coefficient_std < 0.05  # the fit knows it is precise


def test_fit_flight_recovers_k_on_an_exact_track():
    t = np.arange(0.0, 1.2, 1 / 120)
    x0 = np.array([[0.0, 0.0, 1.0, 0.5, -0.3, 6.0]])
    p = integrate_ball(x0, 0.0, t, np.array([0.02]), 9.81)[0, :, :3]
    fit = fit_flight(t, p, 0.6, 9.81, k=0.005, fit_k=True, iterations=6)
    assert fit.k == pytest.approx(0.02, rel=1e-3) and fit.rms < 1e-6


def test_a_log_without_free_flight_is_refused(true_params):
    t = np.arange(240) / 120.0
    still = make_log(t, {"ball_x": np.zeros(240), "ball_y": np.zeros(240), "ball_z": np.ones(240)}, "still.csv")
    with pytest.raises(ValueError, match="still.csv: no free-flight ball track"):
        fit_drag(still, true_params.ball)
