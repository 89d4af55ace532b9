"""Known measurement delays: the drone filter and the ball tracker fuse a mocap sample received at t as the
state at t - delay, and publish the state at t.

Closed-form motion with noise-free sensors and 15 ms of mocap latency: the compensated estimate at t
matches the true state at t as closely as a filter fed latency-free mocap does, and the uncompensated one
is off by about v * delay. A zero delay is bitwise the filter without the mechanism (tests/reference).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from jugglerl.estimation.ball_tracker import BallTrackerBank, BallTrackerConfig
from jugglerl.estimation.delay import SampleQueue, check_delay
from jugglerl.estimation.drone_filter import (
    DroneFilterBank,
    DroneFilterConfig,
    DroneKalmanFilter,
    quat_conj,
    quat_exp,
    quat_log,
    quat_matrix,
    quat_mul,
)
from jugglerl.estimation.sensor_sim import ball_streams, drone_streams
from tests.reference.ball_tracker_bank_v2 import BallTrackerBank as BallTrackerBankV2
from tests.reference.drone_filter_bank_v2 import DroneFilterBank as DroneFilterBankV2

DELAY = 0.015
G = np.array([0.0, 0.0, -9.81])
IMU_DT, MOCAP_PERIOD = 0.005, 1.0 / 120.0


# --------------------------------------------------------------------------------------------------
# drone: closed-form motion, 2 rows with their own mocap phase, fed as the twin feeds them
def _constant_acceleration(t: np.ndarray) -> tuple[np.ndarray, ...]:
    """(2, 1) times -> position, velocity (2, 3), attitude (2, 4), body rate, world acceleration (2, 3)."""
    p0 = np.array([[0.1, -0.2, 1.0], [0.0, 0.3, 1.2]])
    v0 = np.array([[1.0, 0.5, -0.2], [-0.4, 0.8, 0.3]])
    a = np.array([[0.3, -0.2, 0.1], [-0.5, 0.1, 0.4]])
    q = quat_exp(np.array([[0.1, -0.05, 0.3], [-0.08, 0.12, -1.0]]))  # fixed tilts and headings
    return p0 + v0 * t + 0.5 * a * t * t, v0 + a * t, q, np.zeros((2, 3)), a


_RATE = np.array([[0.3, -0.2, 2.0], [0.0, 0.0, -1.5]])


def _constant_body_rate(t: np.ndarray) -> tuple[np.ndarray, ...]:
    """Hovering in place, turning at a constant body rate (row 0 about a tilted axis, row 1 yaw only)."""
    q0 = quat_exp(np.array([[0.05, 0.02, 0.0], [0.0, 0.0, 0.4]]))
    q = quat_mul(q0, quat_exp(_RATE * t))
    return np.tile([[0.0, 0.0, 1.0]], (2, 1)), np.zeros((2, 3)), q, _RATE.copy(), np.zeros((2, 3))


def _fly_drone(truth, latency: float, delay: float, seconds: float = 2.5) -> dict[str, np.ndarray]:
    """Noise-free IMU (200 Hz) and mocap (120 Hz, received ``latency`` s after it is taken) into a bank told
    ``delay``; per IMU time after 1.5 s: estimate errors (position, velocity (T, 2, 3), attitude angle
    (T, 2)) and the true speed (T, 2)."""
    bank = DroneFilterBank(2, DroneFilterConfig(measurement_delay_s=delay))
    rows, nxt = np.arange(2), np.array([0.0013, 0.0047])
    ep, ev, ea, speed = [], [], [], []
    for k in range(int(round(seconds / IMU_DT))):
        t1 = (k + 1) * IMU_DT
        due = rows[nxt + latency <= t1]
        while due.size:  # mocap samples received by this IMU sample, fed first
            p, _, q, _, _ = truth(nxt[:, None])
            bank.mocap(due, nxt[due] + latency, p[due], q[due])
            nxt[due] += MOCAP_PERIOD
            due = rows[nxt + latency <= t1]
        p, v, q, w, a = truth(np.full((2, 1), t1))
        bank.imu(rows, t1, (np.swapaxes(quat_matrix(q), -1, -2) @ (a - G)[..., None])[..., 0], w)
        if t1 > 1.5:
            pe, ve, qe, _ = bank.estimate(rows)
            ep.append(pe - p)
            ev.append(ve - v)
            ea.append(np.linalg.norm(quat_log(quat_mul(quat_conj(q), qe)), axis=-1))
            speed.append(np.linalg.norm(v, axis=-1))
    return {"pos": np.array(ep), "vel": np.array(ev), "att": np.array(ea), "speed": np.array(speed)}


def test_drone_constant_acceleration_delay_compensated():
    ideal = _fly_drone(_constant_acceleration, 0.0, 0.0)
    comp = _fly_drone(_constant_acceleration, DELAY, DELAY)
    late = _fly_drone(_constant_acceleration, DELAY, 0.0)
    # compensated: within 20 um / 0.2 mm/s of the truth, as close as with latency-free mocap
    assert np.abs(comp["pos"]).max() < 2e-5 and np.abs(comp["vel"]).max() < 2e-4
    assert np.abs(comp["pos"]).max() < 2.0 * np.abs(ideal["pos"]).max() + 1e-6
    # uncompensated: the estimate trails the truth by v * delay (|v| 0.6-1.2 m/s: 9-18 mm)
    ratio = np.linalg.norm(late["pos"], axis=-1) / (late["speed"] * DELAY)
    assert ratio.min() > 0.9 and ratio.max() < 1.1
    assert np.abs(late["pos"]).max() > 500 * np.abs(comp["pos"]).max()


def test_drone_constant_body_rate_delay_compensated():
    ideal = _fly_drone(_constant_body_rate, 0.0, 0.0)
    comp = _fly_drone(_constant_body_rate, DELAY, DELAY)
    late = _fly_drone(_constant_body_rate, DELAY, 0.0)
    # compensated attitude within 0.5 mrad (the latency-free filter's own error: 0.3 mrad)
    assert comp["att"].max() < 5e-4 and comp["att"].max() < 1.2 * ideal["att"].max()
    assert np.abs(comp["pos"]).max() < 2e-4
    # uncompensated: behind by |omega| * delay (30 mrad, 22 mrad)
    ratio = late["att"] / (np.linalg.norm(_RATE, axis=-1) * DELAY)
    assert ratio.min() > 0.9 and ratio.max() < 1.1


def test_drone_delayed_horizon_is_the_latency_free_filter():
    """With the latency known, the filter (on its delayed horizon) is the filter fed the same mocap samples
    on time: at every IMU time it reaches, equal to 1e-9 (noisy, biased sensors)."""
    s = drone_streams(2.0, seed=3)
    on_time, comp = DroneKalmanFilter(), DroneKalmanFilter(DroneFilterConfig(measurement_delay_s=DELAY))
    history, j, compared = {}, 0, 0
    t_moc = s["t_mocap"]
    for k, t1 in enumerate(s["t_imu"]):
        while j < t_moc.size and t_moc[j] <= t1:  # the on-time filter: each sample when it is taken
            on_time.mocap(t_moc[j], s["mocap_pos"][j], s["mocap_quat"][j])
            j += 1
        on_time.imu(t1, s["acc"][k], s["gyro"][k])
        history[round(t1, 9)] = (on_time.bank.p[0].copy(), on_time.bank.v[0].copy(), on_time.bank.q[0].copy(),
                                 on_time.bank.cov[0].copy())
    j = 0
    for k, t1 in enumerate(s["t_imu"]):
        while j < t_moc.size and t_moc[j] + DELAY <= t1:  # received DELAY later
            comp.mocap(t_moc[j] + DELAY, s["mocap_pos"][j], s["mocap_quat"][j])
            j += 1
        comp.imu(t1, s["acc"][k], s["gyro"][k])
        ref = history.get(round(comp.t, 9))
        if ref is not None and abs(comp.t - round(comp.t, 9)) < 1e-12:
            b = comp.bank
            for got, want in zip((b.p[0], b.v[0], b.q[0], b.cov[0]), ref, strict=True):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
            compared += 1
    assert compared > 300


def test_drone_estimate_is_the_filter_integrated_forward():
    """The published estimate is what the filter state becomes once the queued IMU samples reach it."""
    s = drone_streams(1.0, seed=4)
    kf = DroneKalmanFilter(DroneFilterConfig(measurement_delay_s=DELAY))
    j = 0
    for k, t1 in enumerate(s["t_imu"][:150]):
        while s["t_mocap"][j] + DELAY <= t1:
            kf.mocap(s["t_mocap"][j] + DELAY, s["mocap_pos"][j], s["mocap_quat"][j])
            j += 1
        kf.imu(t1, s["acc"][k], s["gyro"][k])
    pub = kf.estimate()
    assert kf.bank.queue.count[0] == 3 and kf.t < s["t_imu"][149] - DELAY + 1e-9
    kf.bank._release(np.zeros(1, dtype=np.int64), np.array([np.inf]))  # feed the filter the queue
    assert kf.t == s["t_imu"][149]
    for got, want in zip(pub, (kf.bank.p[0], kf.bank.v[0], kf.bank.q[0], kf.bank.omega[0]), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------------------
# ball: free flight without and with drag (RK4 reference, 0.1 ms steps)
def _rk4(p0: np.ndarray, v0: np.ndarray, k: float, t_end: float, h: float = 1e-4):
    """Ball state (6,) at any time t <= t_end: RK4 on an h grid, the last step to t itself."""
    def f(y):
        v = y[3:]
        return np.concatenate([v, G - k * np.linalg.norm(v) * v])

    def step(y, h):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    ys = np.empty((int(t_end / h) + 2, 6))
    ys[0] = np.concatenate([p0, v0])
    for i in range(1, ys.shape[0]):
        ys[i] = step(ys[i - 1], h)

    def at(t: float) -> np.ndarray:
        i = int(t // h)
        return step(ys[i], t - i * h)

    return at


_P0 = np.array([[0.0, 0.0, 1.0], [0.1, -0.1, 1.2]])
_V0 = np.array([[0.5, -0.3, 4.0], [-1.0, 0.4, 5.0]])


def _ball_truth(drag_k: float, seconds: float):
    if drag_k:
        refs = [_rk4(_P0[i], _V0[i], drag_k, seconds + 0.05) for i in range(2)]
        return lambda i, t: refs[i](t)
    return lambda i, t: np.concatenate([_P0[i] + _V0[i] * t + 0.5 * G * t * t, _V0[i] + G * t])


def _fly_ball(truth, drag_k: float, latency: float, delay: float, seconds: float = 0.8) -> dict[str, np.ndarray]:
    """Noise-free 120 Hz markers received ``latency`` s after they are taken, into a 2-row tracker told
    ``delay``; per 5 ms after 0.3 s the state flown to that time minus the truth (position, velocity
    (T, 2, 3)), the truth (T, 2, 6) and the times (T,)."""
    cfg = BallTrackerConfig(measurement_delay_s=delay)
    bank = BallTrackerBank(2, replace(cfg, filter=replace(cfg.filter, drag_k=drag_k)))
    rows, nxt = np.arange(2), np.array([0.0004, 0.0031])
    ep, ev, tr, ts = [], [], [], []
    for t1 in np.arange(1, int(round(seconds / IMU_DT))) * IMU_DT:
        due = rows[nxt + latency <= t1]
        while due.size:
            bank.marker(due, nxt[due] + latency, np.array([truth(i, nxt[i])[:3] for i in due]))
            nxt[due] += MOCAP_PERIOD
            due = rows[nxt + latency <= t1]
        if t1 > 0.3:
            p, v = bank.extrapolate(bank.t, bank.kf.pos.numpy(), bank.kf.vel.numpy(), np.full(2, t1))
            x = np.array([truth(i, t1) for i in range(2)])
            ep.append(p - x[:, :3])
            ev.append(v - x[:, 3:])
            tr.append(x)
            ts.append(t1)
    assert list(bank.resets) == [1, 1]  # the throw's first markers: one restart with the two-marker velocity
    return {"pos": np.array(ep), "vel": np.array(ev), "truth": np.array(tr), "t": np.array(ts)}


@pytest.mark.parametrize("drag_k, pos_tol, vel_tol", [(0.0, 1e-9, 1e-9), (7.7e-3, 3e-6, 1.5e-4)])
def test_ball_free_flight_delay_compensated(drag_k, pos_tol, vel_tol):
    truth = _ball_truth(drag_k, 0.8)
    comp = _fly_ball(truth, drag_k, DELAY, DELAY)
    late = _fly_ball(truth, drag_k, DELAY, 0.0)
    # compensated: the truth at t (no drag: exact to rounding; drag: within the filter's own model error)
    assert np.abs(comp["pos"]).max() < pos_tol and np.abs(comp["vel"]).max() < vel_tol
    # uncompensated: off by about v * delay (|v| 0.6-5 m/s: 9-70 mm) and g * delay in velocity
    speed = np.linalg.norm(late["truth"][..., 3:], axis=-1)
    ratio = np.linalg.norm(late["pos"], axis=-1) / (speed * DELAY)
    assert ratio.min() > 0.8 and ratio.max() < 1.25
    np.testing.assert_allclose(np.linalg.norm(late["vel"], axis=-1), 9.81 * DELAY, rtol=0.05)
    if not drag_k:  # exactly the state of t - delay
        lagged = np.array([[truth(i, t - DELAY) for i in range(2)] for t in late["t"]])
        np.testing.assert_allclose(late["pos"] + late["truth"][..., :3], lagged[..., :3], rtol=0, atol=1e-9)


def test_ball_tracker_clock_is_the_sample_time():
    tr = BallTrackerBank(1, BallTrackerConfig(measurement_delay_s=DELAY))
    tr.marker(np.zeros(1, dtype=np.int64), 1.0, np.array([[0.0, 0.0, 1.0]]))
    assert tr.t[0] == 1.0 - DELAY


# --------------------------------------------------------------------------------------------------
# a zero delay is the filter without the mechanism, bit for bit
def test_zero_delay_drone_bank_is_bitwise_the_undelayed_filter():
    n = 3
    streams = [drone_streams(1.5, seed=30 + i) for i in range(n)]
    offsets = [0.0, 0.0011, 0.0023]
    bank, ref = DroneFilterBank(n, DroneFilterConfig(measurement_delay_s=0.0)), DroneFilterBankV2(n)
    assert bank.queue is None
    nxt = [0] * n
    rows = np.arange(n)
    for k, t1 in enumerate(streams[0]["t_imu"]):
        while True:
            due = [i for i in range(n) if nxt[i] < len(streams[i]["t_mocap"])
                   and streams[i]["t_mocap"][nxt[i]] + offsets[i] <= t1]
            if not due:
                break
            args = (np.array(due), np.array([streams[i]["t_mocap"][nxt[i]] + offsets[i] for i in due]),
                    np.array([streams[i]["mocap_pos"][nxt[i]] for i in due]),
                    np.array([streams[i]["mocap_quat"][nxt[i]] for i in due]))
            bank.mocap(*args)
            ref.mocap(*args)
            for i in due:
                nxt[i] += 1
        args = (rows, t1, np.array([s["acc"][k] for s in streams]), np.array([s["gyro"][k] for s in streams]))
        bank.imu(*args)
        ref.imu(*args)
        pub = bank.estimate(rows)
        for got, want in zip(pub, (ref.p, ref.v, ref.q, ref.omega), strict=True):
            assert np.array_equal(got, want)
        for name in ("p", "v", "q", "b_a", "b_g", "cov", "t", "ignored", "initialised"):
            assert np.array_equal(getattr(bank, name), getattr(ref, name)), name


def test_zero_delay_ball_tracker_is_bitwise_the_undelayed_tracker():
    n = 2
    streams = [ball_streams(3.0, seed=40 + i) for i in range(n)]
    bank, ref = BallTrackerBank(n, BallTrackerConfig(measurement_delay_s=0.0)), BallTrackerBankV2(n)
    nxt = [0] * n
    for t1 in np.arange(0.0, 2.9, 0.005):
        due = [i for i in range(n) if streams[i]["t_meas"][nxt[i]] + 0.0013 * i <= t1]
        if due:
            args = (np.array(due), np.array([streams[i]["t_meas"][nxt[i]] + 0.0013 * i for i in due]),
                    np.array([streams[i]["meas"][nxt[i]] for i in due]))
            bank.marker(*args)
            ref.marker(*args)
            for i in due:
                nxt[i] += 1
        assert np.array_equal(bank.t, ref.t, equal_nan=True)
        assert bank.kf.pos.equal(ref.kf.pos) and bank.kf.vel.equal(ref.kf.vel) and bank.kf.cov.equal(ref.kf.cov)
    assert list(bank.resets) == list(ref.resets) and min(bank.resets) >= 3


# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [-0.001, math.nan, math.inf, 0.25])
def test_bad_delays_name_the_field(value):
    with pytest.raises(ValueError, match=r"^DroneFilterConfig\.measurement_delay_s must be .*\(got "):
        DroneFilterConfig(measurement_delay_s=value)
    with pytest.raises(ValueError, match=r"^BallTrackerConfig\.measurement_delay_s must be "):
        BallTrackerConfig(measurement_delay_s=value)
    with pytest.raises(ValueError, match="x.delay"):
        check_delay(value, "x.delay")
    check_delay(0.2, "x.delay")


def test_sample_queue_order_and_overflow():
    qu = SampleQueue(2, 3, 1)
    for t in (1.0, 2.0, 3.0):
        out = qu.push(np.array([0]), np.array([t]), np.array([[10 * t]]))
        assert out[0].size == 0
    out = qu.push(np.array([0, 1]), np.array([4.0, 0.5]), np.array([[40.0], [5.0]]))  # row 0 full: its oldest
    assert out[0].tolist() == [0] and out[1].tolist() == [1.0] and out[2].tolist() == [[10.0]]
    assert qu.newest(np.array([0, 1])).tolist() == [4.0, 0.5]
    got = qu.pop_through(np.array([0, 1]), np.array([3.0, 0.4]))
    assert [(r.tolist(), t.tolist()) for r, t, _ in got] == [([0], [2.0]), ([0], [3.0])]
    assert qu.count.tolist() == [1, 1] and qu.t[0, 0] == 4.0 and qu.x[0, 0, 0] == 40.0
    assert qu.newest(np.array([0])).tolist() == [4.0]
    qu.pop_through(np.array([0, 1]), np.array([9.0, 9.0]))
    assert qu.count.tolist() == [0, 0] and qu.newest(np.array([0, 1])).tolist() == [-math.inf, -math.inf]
