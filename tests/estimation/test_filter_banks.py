"""The filter banks (N rows, each on its own clock, fed in batched calls) compute exactly what N
one-vehicle filters of the previous implementation compute (tests/reference), row by row."""

from __future__ import annotations

import numpy as np

from jugglerl.estimation.ball_tracker import BallTrackerBank
from jugglerl.estimation.drone_filter import DroneFilterBank
from jugglerl.estimation.sensor_sim import ball_streams, drone_streams
from tests.reference.ball_tracker_v1 import BallTracker as BallTrackerV1
from tests.reference.drone_filter_v1 import DroneKalmanFilter as DroneFilterV1


def test_drone_filter_bank_rows_equal_one_vehicle_filters():
    n = 4
    streams = [drone_streams(1.5, seed=10 + i) for i in range(n)]
    offsets = [0.0, 0.0011, 0.0023, 0.0037]  # each row's mocap clock has its own phase
    gap = (100, 130)  # row 2 loses all sensors for 150 ms (> max_dt): its filter re-initialises
    bank, ref = DroneFilterBank(n), [DroneFilterV1() for _ in range(n)]
    nxt = [0] * n
    rows = np.arange(n)
    worst, lost = 0.0, set()
    for k in range(len(streams[0]["t_imu"]) - 1):
        t1 = streams[0]["t_imu"][k]
        # mocap samples up to this IMU time: one batched call per "round" (rows with a sample due)
        while True:
            due = [i for i in range(n) if nxt[i] < len(streams[i]["t_mocap"])
                   and streams[i]["t_mocap"][nxt[i]] + offsets[i] <= t1]
            if not due:
                break
            ts = np.array([streams[i]["t_mocap"][nxt[i]] + offsets[i] for i in due])
            pos = np.array([streams[i]["mocap_pos"][nxt[i]] for i in due])
            quat = np.array([streams[i]["mocap_quat"][nxt[i]] for i in due])
            fed = np.array([not (i == 2 and gap[0] <= k < gap[1] + 2) for i in due])  # IMU returns first
            bank.mocap(np.array(due)[fed], ts[fed], pos[fed], quat[fed])
            for j, i in enumerate(due):
                if fed[j]:
                    ref[i].mocap(ts[j], pos[j], quat[j])
                nxt[i] += 1
        imu_rows = rows if not gap[0] <= k < gap[1] else np.array([0, 1, 3])
        acc = np.array([streams[i]["acc"][k] for i in imu_rows])
        gyro = np.array([streams[i]["gyro"][k] for i in imu_rows])
        bank.imu(imu_rows, t1, acc, gyro)
        for j, i in enumerate(imu_rows):
            ref[i].imu(t1, acc[j], gyro[j])
        for i in range(n):
            assert bool(bank.initialised[i]) == ref[i].initialised
            if k > 20 and not ref[i].initialised:  # after the start
                lost.add(i)
            worst = max(worst, np.abs(bank.p[i] - ref[i].pos).max(), np.abs(bank.v[i] - ref[i].vel).max(),
                        np.abs(bank.q[i] - ref[i].quat).max(), np.abs(bank.cov[i] - ref[i].cov).max(),
                        np.abs(bank.omega[i] - ref[i].omega).max())
    assert worst < 1e-12
    assert lost == {2} and ref[2].initialised  # the gap re-initialised row 2 only, and it recovered


def test_ball_tracker_bank_rows_equal_one_ball_trackers():
    n = 3
    streams = [ball_streams(3.0, seed=20 + i) for i in range(n)]
    offsets = [0.0, 0.0017, 0.0041]
    bank, ref = BallTrackerBank(n), [BallTrackerV1() for _ in range(n)]
    nxt = [0] * n
    worst = 0.0
    for t1 in np.arange(0.0, 2.9, 0.005):
        due = [i for i in range(n) if nxt[i] < streams[i]["t_meas"].size
               and streams[i]["t_meas"][nxt[i]] + offsets[i] <= t1]
        if due:
            ts = np.array([streams[i]["t_meas"][nxt[i]] + offsets[i] for i in due])
            pos = np.array([streams[i]["meas"][nxt[i]] for i in due])
            bank.marker(np.array(due), ts, pos)
            for j, i in enumerate(due):
                ref[i].marker(float(ts[j]), pos[j])
                nxt[i] += 1
        seen = [i for i in range(n) if ref[i].t is not None]
        if seen:
            p, v = bank.extrapolate(bank.t[seen], bank.kf.pos.numpy()[seen], bank.kf.vel.numpy()[seen],
                                    np.full(len(seen), t1 + 0.003))
            for j, i in enumerate(seen):
                pr, vr = ref[i].estimate(t1 + 0.003)
                worst = max(worst, np.abs(p[j] - pr).max(), np.abs(v[j] - vr).max())
    assert worst < 1e-12
    assert [int(r) for r in bank.resets] == [r.resets for r in ref] and min(bank.resets) >= 3  # racket hits
