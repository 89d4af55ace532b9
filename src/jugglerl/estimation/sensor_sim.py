"""Simulated sensor streams and accuracy metrics for the estimators (tests and ``deploy bench estimation``).

* ``drone_streams``: a smooth 3-D flight with attitude changes (analytic), sampled as a 200 Hz IMU
  (specific force and body rate, white noise plus constant biases) and 120 Hz mocap (position and
  attitude with noise).
* ``ball_streams``: ball arcs thrown up from the racket height (gravity + quadratic drag, 1 ms
  integration) with 120 Hz noisy marker positions.
* ``velocity_metrics``: RMSE of an estimated velocity against the truth and its lag (the time shift
  that best aligns estimate and truth, searched in 0.5 ms steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jugglerl.estimation.drone_filter import quat_conj, quat_exp, quat_log, quat_matrix, quat_mul


@dataclass(frozen=True)
class SensorConfig:
    """Rates and noise of the simulated sensors."""

    imu_rate: float = 200.0
    """IMU rate, Hz."""
    mocap_rate: float = 120.0
    """Mocap rate, Hz."""
    accel_sigma: float = 0.05
    """Accelerometer noise std per sample, m/s^2."""
    gyro_sigma: float = 5e-3
    """Gyro noise std per sample, rad/s."""
    accel_bias: tuple[float, float, float] = (0.05, -0.04, 0.08)
    """Constant accelerometer bias, m/s^2."""
    gyro_bias: tuple[float, float, float] = (0.01, -0.006, 0.004)
    """Constant gyro bias, rad/s."""
    mocap_pos_sigma: float = 1e-3
    """Mocap position noise std, m."""
    mocap_att_sigma: float = 5e-3
    """Mocap attitude noise std per axis, rad."""


def _truth_pos(t: np.ndarray) -> np.ndarray:
    """(T,) s -> (T, 3) position: sways of 0.3/0.2 m and a 1.5 Hz 10 cm bob (juggling strokes)."""
    w = 2 * np.pi
    return np.stack((0.3 * np.sin(w * 0.5 * t), 0.2 * np.sin(w * 0.7 * t + 0.5),
                     1.0 + 0.1 * np.sin(w * 1.5 * t)), axis=-1)


def _truth_quat(t: float) -> np.ndarray:
    w = 2 * np.pi
    roll, pitch, yaw = 0.2 * math.sin(w * 0.8 * t), 0.15 * math.sin(w * 0.6 * t + 1.0), 0.3 * math.sin(w * 0.2 * t)
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    qy = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    return quat_mul(qz, quat_mul(qy, qx))


def drone_truth(t: np.ndarray) -> dict[str, np.ndarray]:
    """True position, velocity, acceleration (central differences of the analytic path), attitude
    and body rate at times ``t`` (T,)."""
    h = 1e-4
    p = _truth_pos(t)
    v = (_truth_pos(t + h) - _truth_pos(t - h)) / (2 * h)
    a = (_truth_pos(t + h) - 2 * p + _truth_pos(t - h)) / (h * h)
    q = np.stack([_truth_quat(float(x)) for x in t])
    omega = np.stack([quat_log(quat_mul(quat_conj(_truth_quat(float(x) - h)), _truth_quat(float(x) + h))) / (2 * h)
                      for x in t])
    return {"t": t, "pos": p, "vel": v, "acc": a, "quat": q, "omega": omega}


def drone_streams(seconds: float, cfg: SensorConfig | None = None, seed: int = 0) -> dict:
    """IMU and mocap samples of the simulated flight, and the truth at the IMU times."""
    cfg = cfg or SensorConfig()
    rng = np.random.default_rng(seed)
    t_imu = np.arange(0.0, seconds, 1.0 / cfg.imu_rate)
    truth = drone_truth(t_imu)
    g = np.array([0.0, 0.0, -9.81])
    acc = np.stack([quat_matrix(q).T @ (a - g) for q, a in zip(truth["quat"], truth["acc"], strict=True)])
    acc += np.array(cfg.accel_bias) + cfg.accel_sigma * rng.standard_normal(acc.shape)
    gyro = truth["omega"] + np.array(cfg.gyro_bias) + cfg.gyro_sigma * rng.standard_normal(truth["omega"].shape)
    t_moc = np.arange(0.0, seconds, 1.0 / cfg.mocap_rate) + 0.5 / cfg.imu_rate  # not aligned with the IMU
    mt = drone_truth(t_moc)
    m_pos = mt["pos"] + cfg.mocap_pos_sigma * rng.standard_normal(mt["pos"].shape)
    m_quat = np.stack([quat_mul(q, quat_exp(cfg.mocap_att_sigma * rng.standard_normal(3))) for q in mt["quat"]])
    return {"t_imu": t_imu, "acc": acc, "gyro": gyro, "t_mocap": t_moc, "mocap_pos": m_pos,
            "mocap_quat": m_quat, "truth": truth}


def ball_streams(seconds: float, rate: float = 120.0, sigma: float = 1e-3, drag_k: float | None = None,
                 seed: int = 0) -> dict:
    """Ball arcs: thrown up at ~4-5 m/s from z = 1.05 m, caught back at 1.05 m, thrown again.

    Returns 1 kHz truth (``t``, ``pos``, ``vel``, ``bounce`` times) and the ``rate`` Hz marker samples.
    """
    from jugglerl.params import BallParams

    k = BallParams().drag_k if drag_k is None else drag_k
    rng = np.random.default_rng(seed)
    dt = 1e-3
    n = int(round(seconds / dt))
    pos = np.array([0.0, 0.0, 1.05])
    vel = np.array([0.05, -0.03, 4.5])
    ts, ps, vs, bounces = [], [], [], []
    for i in range(n):
        ts.append(i * dt)
        ps.append(pos.copy())
        vs.append(vel.copy())
        acc = np.array([0.0, 0.0, -9.81]) - k * np.linalg.norm(vel) * vel
        pos = pos + vel * dt + 0.5 * acc * dt * dt
        vel = vel + acc * dt
        if pos[2] < 1.05 and vel[2] < 0:  # racket hit: a new throw
            vel = np.array([rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(4.0, 5.0)])
            pos[2] = 1.05
            bounces.append((i + 1) * dt)
    t, p, v = np.array(ts), np.array(ps), np.array(vs)
    idx = np.round(np.arange(0.0, seconds, 1.0 / rate) / dt).astype(int)
    idx = idx[idx < n]
    meas = p[idx] + sigma * rng.standard_normal((idx.size, 3))
    return {"t": t, "pos": p, "vel": v, "bounces": np.array(bounces), "t_meas": t[idx], "meas": meas}


def velocity_metrics(t: np.ndarray, est: np.ndarray, truth_fn, max_lag: float = 0.03,
                     mask: np.ndarray | None = None) -> dict:
    """RMSE (m/s) of (T, 3) ``est`` against ``truth_fn(t)`` and the lag (s) that minimises it.

    ``truth_fn`` maps times (T,) to (T, 3) true velocities; a positive lag means the estimate trails.
    """
    mask = np.ones(t.size, bool) if mask is None else mask
    def rmse(shift: float) -> float:
        err = est[mask] - truth_fn(t[mask] - shift)
        return float(np.sqrt(np.mean(np.sum(err * err, axis=-1))))
    lags = np.arange(-max_lag, max_lag + 1e-9, 5e-4)
    errs = [rmse(float(s)) for s in lags]
    best = int(np.argmin(errs))
    return {"rmse": rmse(0.0), "lag_s": float(lags[best]), "rmse_at_lag": errs[best]}


def evaluate_drone_filter(seconds: float = 20.0, seed: int = 0, settle: float = 1.0, filter_cfg=None,
                          sensor_cfg: SensorConfig | None = None) -> dict:
    """Run the drone filter on simulated streams; velocity RMSE/lag at the 200 Hz outputs after ``settle``
    s, attitude error, bias estimates, and the finite-differenced mocap velocity for comparison."""
    from jugglerl.estimation.drone_filter import DroneFilterConfig, DroneKalmanFilter

    sensor_cfg = sensor_cfg or SensorConfig()
    s = drone_streams(seconds, sensor_cfg, seed)
    kf = DroneKalmanFilter(filter_cfg or DroneFilterConfig())
    events = sorted([(t, 0, i) for i, t in enumerate(s["t_imu"])] + [(t, 1, i) for i, t in enumerate(s["t_mocap"])])
    out_t, out_v, att_err = [], [], []
    truth_q = dict(zip(s["t_imu"], s["truth"]["quat"], strict=True))
    for t, kind, i in events:
        if kind == 1:
            kf.mocap(t, s["mocap_pos"][i], s["mocap_quat"][i])
            continue
        kf.imu(t, s["acc"][i], s["gyro"][i])
        if kf.initialised and t >= settle:
            out_t.append(t)
            out_v.append(kf.vel)
            att_err.append(float(np.linalg.norm(quat_log(quat_mul(quat_conj(truth_q[t]), kf.quat)))))
    t, v = np.array(out_t), np.array(out_v)
    tm = s["t_mocap"]
    fd_t = tm[1:]
    fd_v = np.diff(s["mocap_pos"], axis=0) / np.diff(tm)[:, None]
    def truth_vel(x):
        h = 1e-4
        return (_truth_pos(x + h) - _truth_pos(x - h)) / (2 * h)
    return {"seconds": seconds, "filter": velocity_metrics(t, v, truth_vel),
            "mocap_finite_difference": velocity_metrics(fd_t, fd_v, truth_vel, mask=fd_t >= settle),
            "attitude_error_rad_rms": float(np.sqrt(np.mean(np.square(att_err)))),
            "accel_bias_error": float(np.linalg.norm(kf.b_a - np.array(sensor_cfg.accel_bias))),
            "gyro_bias_error": float(np.linalg.norm(kf.b_g - np.array(sensor_cfg.gyro_bias)))}


def evaluate_ball_tracker(seconds: float = 20.0, seed: int = 0, out_rate: float = 200.0, hit_window: float = 0.05,
                          tracker_cfg=None) -> dict:
    """Run the ball tracker on simulated arcs (120 Hz markers), read it out at ``out_rate`` Hz; velocity
    RMSE/lag away from racket hits (more than ``hit_window`` s from one) and overall."""
    from jugglerl.estimation.ball_tracker import BallTracker

    b = ball_streams(seconds, seed=seed)
    tracker = BallTracker(tracker_cfg)
    out_t, out_v = [], []
    j = 0
    for tt in np.arange(0.0, seconds, 1.0 / out_rate):
        while j < b["t_meas"].size and b["t_meas"][j] <= tt:
            tracker.marker(float(b["t_meas"][j]), b["meas"][j])
            j += 1
        if tracker.t is not None:
            out_t.append(tt)
            out_v.append(tracker.estimate(float(tt))[1])
    t, v = np.array(out_t), np.array(out_v)
    def truth_vel(x):
        return b["vel"][np.clip(np.round(x / 1e-3).astype(int), 0, b["t"].size - 1)]
    far = np.min(np.abs(t[:, None] - b["bounces"][None, :]), axis=1) > hit_window if b["bounces"].size else t >= 0
    settled = t >= 0.1
    return {"seconds": seconds, "hits": int(b["bounces"].size), "resets": tracker.resets,
            "away_from_hits": velocity_metrics(t, v, truth_vel, mask=far & settled),
            "overall": velocity_metrics(t, v, truth_vel, mask=settled)}
