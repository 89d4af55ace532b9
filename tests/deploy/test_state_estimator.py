"""Sensors -> StateEstimator -> LCP datagram -> the runtime's observation (the whole state path)."""

from __future__ import annotations

import numpy as np

from jugglerl.deploy.lcp import pack, unpack
from jugglerl.deploy.runtime import state_observation
from jugglerl.deploy.state_estimator import StateEstimator
from jugglerl.estimation.sensor_sim import ball_streams, drone_streams


def test_estimated_state_travels_through_lcp_into_the_observation():
    d, b = drone_streams(2.0, seed=4), ball_streams(2.0, seed=4)
    est = StateEstimator()
    events = sorted([(t, 0, i) for i, t in enumerate(d["t_imu"])] + [(t, 1, i) for i, t in enumerate(d["t_mocap"])]
                    + [(t, 2, i) for i, t in enumerate(b["t_meas"])])
    errs, seq = [], 0
    for t, kind, i in events:
        if kind == 0:
            est.imu(t, d["acc"][i], d["gyro"][i])
            msg = est.state(t)
            if msg is None or t < 1.0:
                continue
            got = unpack(pack(msg, seq)).msg
            seq += 1
            obs = state_observation(got)[0]
            errs.append(np.linalg.norm(obs[12:15] - d["truth"]["vel"][i]))
            np.testing.assert_allclose(obs[21:24], np.array(got.ball_pos) - np.array(got.pos), atol=1e-5)
        elif kind == 1:
            est.drone_pose(t, d["mocap_pos"][i], d["mocap_quat"][i])
        else:
            est.ball_marker(t, b["meas"][i])
    assert len(errs) > 150
    assert np.sqrt(np.mean(np.square(errs))) < 0.03


def test_a_known_mocap_delay_reaches_both_filters():
    from jugglerl.estimation.ball_tracker import BallTrackerConfig
    from jugglerl.estimation.drone_filter import DroneFilterConfig

    est = StateEstimator(mocap_delay_s=0.015)
    assert est.drone.cfg.measurement_delay_s == 0.015 and est.ball.cfg.measurement_delay_s == 0.015
    kept = StateEstimator(DroneFilterConfig(measurement_delay_s=0.01), BallTrackerConfig())
    assert kept.drone.cfg.measurement_delay_s == 0.01 and kept.ball.cfg.measurement_delay_s == 0.0
    assert StateEstimator().drone.cfg.measurement_delay_s == 0.0
