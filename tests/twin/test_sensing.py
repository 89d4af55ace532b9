"""The twin's sensing with mocap latency: samples reach the filters at their receive time, and the
published state tracks the truth when the estimators are told the latency."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import torch

from jugglerl.twin.config import SensingEffects
from jugglerl.twin.sensing import SensorSuite

DT, LATENCY = 0.005, 0.015
G = np.array([0.0, 0.0, -9.81])


def _state(t: float) -> SimpleNamespace:
    """2 trials: the drone accelerating at a fixed attitude, the ball thrown up (gravity only)."""
    v0, a = np.array([[1.0, 0.5, 0.0], [-0.6, 0.2, 0.3]]), np.array([[0.2, -0.1, 0.1], [0.0, 0.3, -0.2]])
    bp0, bv0 = np.array([[0.0, 0.0, 1.0], [0.2, 0.1, 1.1]]), np.array([[0.3, -0.2, 6.0], [-0.4, 0.1, 6.5]])
    f = {"pos": v0 * t + 0.5 * a * t * t, "quat": np.tile([[1.0, 0.0, 0.0, 0.0]], (2, 1)), "vel": v0 + a * t,
         "omega": np.zeros((2, 3)), "ball_pos": bp0 + bv0 * t + 0.5 * G * t * t, "ball_vel": bv0 + G * t}
    return SimpleNamespace(**{k: torch.from_numpy(v) for k, v in f.items()})


def _errors(delay: float) -> tuple[float, float, int]:
    """Worst published drone / ball position error (m) after 0.6 s, and IMU samples the filter ignored."""
    cfg = SensingEffects(mocap_pos_sigma=0.0, mocap_att_sigma=0.0, ball_marker_sigma=0.0, accel_sigma=0.0,
                         gyro_sigma=0.0, accel_bias=(0.0, 0.0, 0.0), gyro_bias=(0.0, 0.0, 0.0), mocap_dropout=0.0,
                         ball_dropout=0.0, mocap_latency_s=LATENCY, estimator_mocap_delay_s=delay)
    suite = SensorSuite(cfg, 2, [1, 2], DT)
    prev, worst_d, worst_b = _state(0.0), 0.0, 0.0
    for k in range(200):
        t0 = k * DT
        state = _state(t0 + DT)
        pub = suite.step(t0, prev, state, np.arange(2))
        prev = state
        if t0 > 0.6:
            assert pub.vehicles.tolist() == [0, 1]
            truth = np.concatenate([state.pos.numpy(), state.ball_pos.numpy()], axis=-1)
            for j in range(2):
                m = pub.msg(j)
                worst_d = max(worst_d, float(np.abs(np.array(m.pos) - truth[j, :3]).max()))
                worst_b = max(worst_b, float(np.abs(np.array(m.ball_pos) - truth[j, 3:]).max()))
    return worst_d, worst_b, int(suite.drone.ignored.sum())


def test_mocap_latency_compensated_by_the_estimators():
    comp, late = _errors(LATENCY), _errors(0.0)
    assert comp[2] == 0 and late[2] == 0  # every IMU sample used: poses arrive in order with them
    # told the latency: within 0.2 mm of the truth (drone: up to 1.2 m/s; ball: up to 6.7 m/s)
    assert comp[0] < 2e-4 and comp[1] < 2e-4
    # not told: behind by about v * latency (drone ~10-18 mm, ball 15-100 mm)
    assert late[0] > 0.008 and late[1] > 0.05
