"""Drone mocap + IMU filter on simulated sensor streams: velocity RMSE and lag, attitude, biases."""

from __future__ import annotations

import numpy as np
import pytest

from jugglerl.estimation.drone_filter import DroneFilterConfig, DroneKalmanFilter, quat_exp, quat_log
from jugglerl.estimation.sensor_sim import SensorConfig, evaluate_drone_filter


def test_velocity_from_mocap_and_imu_beats_finite_differences_without_lag():
    r = evaluate_drone_filter(seconds=5.0, seed=1)
    assert r["filter"]["rmse"] < 0.03  # m/s (measured ~0.01)
    assert r["filter"]["rmse"] < 0.2 * r["mocap_finite_difference"]["rmse"]  # FD of 1 mm mocap: ~0.3 m/s
    assert abs(r["filter"]["lag_s"]) <= 0.002
    assert r["attitude_error_rad_rms"] < 0.005
    assert r["gyro_bias_error"] < 0.002 and r["accel_bias_error"] < 0.03


def test_noisier_mocap_gives_a_worse_estimate():
    noisy = SensorConfig(mocap_pos_sigma=5e-3)
    good = evaluate_drone_filter(seconds=3.0, seed=2)["filter"]["rmse"]
    bad = evaluate_drone_filter(seconds=3.0, seed=2, sensor_cfg=noisy,
                                filter_cfg=DroneFilterConfig(mocap_pos_sigma=5e-3))["filter"]["rmse"]
    assert bad > good


def test_without_imu_a_constant_velocity_is_not_invented_and_gaps_reinitialise():
    kf = DroneKalmanFilter()
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(60):  # hover: IMU reads +g, mocap fixed
        t = k / 200.0
        kf.imu(t, np.array([0.0, 0.0, 9.81]), np.zeros(3))
        if k % 2 == 0:
            kf.mocap(t + 1e-4, np.array([0.0, 0.0, 1.0]), q)
    assert np.linalg.norm(kf.vel) < 0.01 and abs(kf.pos[2] - 1.0) < 2e-3
    kf.imu(1.0, np.array([0.0, 0.0, 9.81]), np.zeros(3))  # 0.7 s gap > max_dt
    assert not kf.initialised
    kf.mocap(1.001, np.array([1.0, 0.0, 1.0]), q)
    assert kf.initialised and kf.pos[0] == 1.0


def test_quaternion_helpers_round_trip():
    v = np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(quat_log(quat_exp(v)), v, atol=1e-12)


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="mocap_pos_sigma"):
        DroneFilterConfig(mocap_pos_sigma=0.0)
