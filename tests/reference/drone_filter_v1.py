"""(Reference: the one-vehicle implementation before the filter banks.)

Drone state estimator: an error-state Kalman filter fusing mocap pose with an IMU (one vehicle, numpy).

Nominal state: position p (3, m, world), velocity v (3, m/s, world), attitude q (w, x, y, z,
body->world), accelerometer bias b_a (3, m/s^2) and gyro bias b_g (3, rad/s). World z is up,
gravity (0, 0, -g). The 15-d error state (dp, dv, dtheta, db_a, db_g) uses a local attitude error,
q_true = q (x) Exp(dtheta).

* IMU (``imu(t, acc, gyro)``, ~200 Hz): the accelerometer measures specific force in the body frame,
  f = R^T (a - g); the nominal state is integrated over each IMU interval with the mean of its two
  samples (and with the last sample held when a mocap sample falls inside the interval), and the
  error covariance with the linearised transition
  F = [[I, I dt, 0, 0, 0], [0, I, -R [f - b_a]x dt, -R dt, 0], [0, 0, Exp(-(w - b_g) dt), 0, -I dt],
  [0, 0, 0, I, 0], [0, 0, 0, 0, I]] and white-noise/random-walk process noise.
* Mocap (``mocap(t, pos, quat)``, ~120 Hz): the state is first propagated to ``t`` with the last
  IMU sample, then updated with the position and the attitude residual Log(q^-1 (x) q_meas);
  the error is injected and reset.

The estimate (``pos``, ``vel``, ``quat``, ``omega``) is available after every call; the deployment
publishes it at the IMU rate. Samples older than the filter time are ignored (counted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DroneFilterConfig:
    """Sensor noise and priors of :class:`DroneKalmanFilter`."""

    mocap_pos_sigma: float = 1e-3
    """Mocap position noise std per axis, m."""
    mocap_att_sigma: float = 5e-3
    """Mocap attitude noise std per axis, rad."""
    accel_sigma: float = 0.05
    """Accelerometer white noise std per sample at ``imu_rate``, m/s^2."""
    gyro_sigma: float = 5e-3
    """Gyro white noise std per sample at ``imu_rate``, rad/s."""
    accel_bias_walk: float = 1e-3
    """Accelerometer bias random walk, m/s^2/sqrt(s)."""
    gyro_bias_walk: float = 1e-4
    """Gyro bias random walk, rad/s/sqrt(s)."""
    imu_rate: float = 200.0
    """Nominal IMU rate, Hz (scales the per-sample noise to a density)."""
    init_vel_sigma: float = 1.0
    """Velocity prior std at initialisation, m/s."""
    init_accel_bias_sigma: float = 0.2
    """Accelerometer bias prior std, m/s^2."""
    init_gyro_bias_sigma: float = 0.02
    """Gyro bias prior std, rad/s."""
    gravity: float = 9.81
    """Gravity magnitude, m/s^2."""
    max_dt: float = 0.05
    """Longest propagation step accepted, s (a longer gap re-initialises at the next mocap sample)."""

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            if name != "gravity" and not getattr(self, name) > 0:
                raise ValueError(f"DroneFilterConfig.{name} must be > 0 (got {getattr(self, name)})")


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (4,) quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_exp(theta: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad -> unit quaternion."""
    angle = float(np.linalg.norm(theta))
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * theta)]) / math.sqrt(1.0 + 0.25 * angle * angle)
    axis = theta / angle
    return np.array([math.cos(angle / 2.0), *(math.sin(angle / 2.0) * axis)])


def quat_log(q: np.ndarray) -> np.ndarray:
    """Unit quaternion -> rotation vector (3,) rad (shortest rotation)."""
    q = q if q[0] >= 0 else -q
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-12:
        return 2.0 * q[1:]
    return 2.0 * math.atan2(s, q[0]) * q[1:] / s


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternion -> (3, 3) rotation matrix (v_world = R v_body)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


class DroneKalmanFilter:
    """Mocap + IMU error-state Kalman filter for one vehicle (see module docstring)."""

    def __init__(self, cfg: DroneFilterConfig | None = None) -> None:
        self.cfg = cfg or DroneFilterConfig()
        self.initialised = False
        self.t = -math.inf
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.b_a = np.zeros(3)
        self.b_g = np.zeros(3)
        self.cov = np.eye(15)
        self._imu: tuple[np.ndarray, np.ndarray] | None = None
        self.ignored = 0
        self._g = np.array([0.0, 0.0, -self.cfg.gravity])

    # ----------------------------------------------------------------------------------------------
    @property
    def pos(self) -> np.ndarray:
        """(3,) position, world, m."""
        return self.p.copy()

    @property
    def vel(self) -> np.ndarray:
        """(3,) velocity, world, m/s."""
        return self.v.copy()

    @property
    def quat(self) -> np.ndarray:
        """(4,) attitude (w, x, y, z), body->world."""
        return self.q.copy()

    @property
    def omega(self) -> np.ndarray:
        """(3,) body angular velocity, rad/s (last gyro sample minus the estimated bias)."""
        return np.zeros(3) if self._imu is None else self._imu[1] - self.b_g

    def _initialise(self, t: float, pos: np.ndarray, quat: np.ndarray) -> None:
        c = self.cfg
        self.t, self.p, self.v, self.q = t, pos.copy(), np.zeros(3), quat / np.linalg.norm(quat)
        self.b_a, self.b_g = np.zeros(3), np.zeros(3)
        sig = np.concatenate([[c.mocap_pos_sigma] * 3, [c.init_vel_sigma] * 3, [c.mocap_att_sigma] * 3,
                              [c.init_accel_bias_sigma] * 3, [c.init_gyro_bias_sigma] * 3])
        self.cov = np.diag(sig**2)
        self.initialised = True

    def _propagate(self, t: float) -> None:
        """Integrate nominal state and covariance from ``self.t`` to ``t`` with the held IMU sample."""
        dt = t - self.t
        if dt <= 0 or self._imu is None:
            self.t = max(self.t, t)
            return
        c = self.cfg
        acc, gyro = self._imu
        r = quat_matrix(self.q)
        f_b = acc - self.b_a
        w_b = gyro - self.b_g
        a_w = r @ f_b + self._g
        self.p = self.p + self.v * dt + 0.5 * a_w * dt * dt
        self.v = self.v + a_w * dt
        dq = quat_exp(w_b * dt)
        self.q = quat_mul(self.q, dq)
        self.q /= np.linalg.norm(self.q)
        f = np.eye(15)
        f[0:3, 3:6] = np.eye(3) * dt
        f[3:6, 6:9] = -r @ _skew(f_b) * dt
        f[3:6, 9:12] = -r * dt
        f[6:9, 6:9] = quat_matrix(dq).T
        f[6:9, 12:15] = -np.eye(3) * dt
        # per-sample noise std at the nominal IMU rate -> density, integrated over dt
        sa2 = c.accel_sigma**2 / c.imu_rate
        sg2 = c.gyro_sigma**2 / c.imu_rate
        qd = np.zeros(15)
        qd[3:6] = sa2 * dt
        qd[6:9] = sg2 * dt
        qd[9:12] = c.accel_bias_walk**2 * dt
        qd[12:15] = c.gyro_bias_walk**2 * dt
        self.cov = f @ self.cov @ f.T + np.diag(qd)
        self.t = t

    # ----------------------------------------------------------------------------------------------
    def imu(self, t: float, acc: np.ndarray, gyro: np.ndarray) -> None:
        """IMU sample at time ``t`` (s): specific force (3, m/s^2, body) and body rate (3, rad/s)."""
        acc, gyro = np.asarray(acc, float), np.asarray(gyro, float)
        if self.initialised:
            if t < self.t:
                self.ignored += 1
                return
            if t - self.t > self.cfg.max_dt:
                self.initialised = False  # sensor gap: wait for the next mocap sample
            else:  # integrate the interval with the mean of the held and the new sample
                held = self._imu
                if held is not None:
                    self._imu = (0.5 * (held[0] + acc), 0.5 * (held[1] + gyro))
                self._propagate(t)
        self._imu = (acc, gyro)
        if not self.initialised:
            self.t = t

    def mocap(self, t: float, pos: np.ndarray, quat: np.ndarray) -> None:
        """Mocap pose at time ``t`` (s): position (3, m) and attitude quaternion (4, w x y z)."""
        pos, quat = np.asarray(pos, float), np.asarray(quat, float)
        if not self.initialised:
            self._initialise(t, pos, quat)
            return
        if t < self.t:
            self.ignored += 1
            return
        self._propagate(t)
        c = self.cfg
        dq = quat_mul(quat_conj(self.q), quat / np.linalg.norm(quat))
        innov = np.concatenate([pos - self.p, quat_log(dq)])
        h = np.zeros((6, 15))
        h[0:3, 0:3] = np.eye(3)
        h[3:6, 6:9] = np.eye(3)
        rm = np.diag([c.mocap_pos_sigma**2] * 3 + [c.mocap_att_sigma**2] * 3)
        s = h @ self.cov @ h.T + rm
        k = np.linalg.solve(s, h @ self.cov).T
        dx = k @ innov
        ikh = np.eye(15) - k @ h
        self.cov = ikh @ self.cov @ ikh.T + k @ rm @ k.T
        self.cov = 0.5 * (self.cov + self.cov.T)
        self.p = self.p + dx[0:3]
        self.v = self.v + dx[3:6]
        self.q = quat_mul(self.q, quat_exp(dx[6:9]))
        self.q /= np.linalg.norm(self.q)
        self.b_a = self.b_a + dx[9:12]
        self.b_g = self.b_g + dx[12:15]
