"""k_f from hover throttle (target: within 2 %) and T_m from throttle steps (target: within 10 %)."""

from __future__ import annotations

import numpy as np
import pytest

from jugglerl.sysid.log_format import make_log
from jugglerl.sysid.thrust import fit_motor_time_constant, fit_thrust


def test_k_f_from_a_noisy_hover_log_within_2_percent(synth_logs, true_params):
    q = true_params.quad
    fit = fit_thrust(synth_logs["hover"], q.mass, q.omega_max, q.gravity)
    assert abs(fit.k_f / q.k_f - 1.0) < 0.02
    assert fit.segments == 4 and fit.duration_s > 20
    # the estimate scales with the measured mass: a 5 % heavier drone needs 5 % more thrust per throttle
    heavier = fit_thrust(synth_logs["hover"], 1.05 * q.mass, q.omega_max, q.gravity)
    assert heavier.k_f / fit.k_f == pytest.approx(1.05, rel=1e-9)


def test_motor_time_constant_from_throttle_steps_within_10_percent(synth_logs, true_params):
    fit = fit_motor_time_constant(synth_logs["step"])
    assert abs(fit.time_constant / true_params.quad.motor_time_constant - 1.0) < 0.10
    assert fit.steps >= 16 and fit.rms_m < 0.0015  # residual at the 1 mm noise level


def test_hover_without_steps_and_too_short_logs_are_refused(synth_logs, true_params):
    q = true_params.quad
    hover = synth_logs["hover"]
    t = np.arange(120) / 120.0
    steady = make_log(t, {"throttle": np.full(120, 0.27), "quad_z": np.ones(120), "quad_qw": np.ones(120),
                          "quad_qx": np.zeros(120), "quad_qy": np.zeros(120), "quad_qz": np.zeros(120)}, "short")
    with pytest.raises(ValueError, match="no throttle steps found"):
        fit_motor_time_constant(steady)
    with pytest.raises(ValueError, match=r"short: only 0.00 s of continuous hover data \(need >= 2 s"):
        fit_thrust(steady, q.mass, q.omega_max)
    no_throttle = make_log(hover.t, {k: v for k, v in hover.columns.items() if k != "throttle"}, "x.csv")
    with pytest.raises(ValueError, match=r"x.csv lacks column\(s\) throttle needed by sysid thrust"):
        fit_thrust(no_throttle, q.mass, q.omega_max)
    with pytest.raises(ValueError, match=r"mass must be a finite number in \[0.1, 10\] kg"):
        fit_thrust(hover, -1.0, q.omega_max)
