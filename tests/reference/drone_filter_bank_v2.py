"""(Reference: the filter bank before measurement-delay compensation, kept to check that a zero delay is
bitwise the same filter.)

Drone state estimator: an error-state Kalman filter fusing mocap pose with an IMU (numpy).

:class:`DroneFilterBank` runs N independent filters as arrays (row i = one vehicle, each row with its
own clock: calls name the rows they feed); :class:`DroneKalmanFilter` is one vehicle, a bank of one
(the deployment's estimator), so the lockstep twin's batched filters and ``deploy run`` share this code.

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
    """(..., 3) vectors -> (..., 3, 3) cross-product matrices."""
    v = np.asarray(v, float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -z, y, -x
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = z, -y, x
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions (w, x, y, z)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def quat_exp(theta: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) rad -> unit quaternions (..., 4)."""
    theta = np.asarray(theta, float)
    angle = np.sqrt(np.einsum("...i,...i->...", theta, theta))[..., None]
    out = np.empty(theta.shape[:-1] + (4,))
    small = angle < 1e-12
    if small.any():  # first order, normalised
        norm = np.sqrt(1.0 + 0.25 * angle * angle)
        safe = np.where(small, 1.0, angle)
        out[..., :1] = np.where(small, 1.0 / norm, np.cos(safe / 2.0))
        out[..., 1:] = np.where(small, 0.5 * theta / norm, np.sin(safe / 2.0) * (theta / safe))
        return out
    out[..., :1] = np.cos(angle / 2.0)
    out[..., 1:] = np.sin(angle / 2.0) * (theta / angle)
    return out


def quat_log(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) -> rotation vectors (..., 3) rad (shortest rotation)."""
    q = np.asarray(q, float)
    q = np.where(q[..., :1] >= 0, q, -q)
    s = np.sqrt(np.einsum("...i,...i->...", q[..., 1:], q[..., 1:]))[..., None]
    small = s < 1e-12
    safe = np.where(small, 1.0, s)
    return np.where(small, 2.0 * q[..., 1:], 2.0 * np.arctan2(s, q[..., :1]) * q[..., 1:] / safe)


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) -> (..., 3, 3) rotation matrices (v_world = R v_body)."""
    q = np.asarray(q, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return out


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate of (..., 4) quaternions."""
    return np.asarray(q, float) * _CONJ


_CONJ = np.array([1.0, -1.0, -1.0, -1.0])
_EYE15 = np.eye(15)
_DIAG = np.arange(15)
_POSE = np.array([0, 1, 2, 6, 7, 8])
"""Error-state indices the mocap pose observes (position, attitude)."""


def _rows_times(rows, t, n: int) -> tuple[np.ndarray, np.ndarray]:
    rows = np.asarray(rows, dtype=np.int64).reshape(-1)
    return rows, np.broadcast_to(np.asarray(t, float), rows.shape).astype(float)


class DroneFilterBank:
    """N independent mocap + IMU error-state Kalman filters (see module docstring), as arrays.

    State per row: ``p``, ``v`` (N, 3), ``q`` (N, 4), ``b_a``, ``b_g`` (N, 3), ``cov`` (N, 15, 15), the
    filter time ``t`` (N,), ``initialised`` (N,) bool and ``ignored`` (N,) int. ``imu`` and ``mocap``
    take ``rows`` (k,) distinct row indices, times (k,) (or one time for all) and (k, ...) samples; each
    row does exactly what a one-vehicle filter does with that sample.
    """

    def __init__(self, n: int, cfg: DroneFilterConfig | None = None) -> None:
        if n < 1:
            raise ValueError(f"DroneFilterBank: n must be >= 1 (got {n})")
        self.cfg = c = cfg or DroneFilterConfig()
        self.n = n
        self.initialised = np.zeros(n, dtype=bool)
        self.t = np.full(n, -math.inf)
        self.p, self.v = np.zeros((n, 3)), np.zeros((n, 3))
        self.q = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n, 1))
        self.b_a, self.b_g = np.zeros((n, 3)), np.zeros((n, 3))
        self.cov = np.tile(_EYE15, (n, 1, 1))
        self.has_imu = np.zeros(n, dtype=bool)
        self.acc, self.gyro = np.zeros((n, 3)), np.zeros((n, 3))
        """The held IMU sample per row (valid where ``has_imu``)."""
        self.ignored = np.zeros(n, dtype=np.int64)
        self._all = np.arange(n)
        self._g = np.array([0.0, 0.0, -c.gravity])
        self._init_cov = np.diag(np.concatenate([[c.mocap_pos_sigma] * 3, [c.init_vel_sigma] * 3,
                                                 [c.mocap_att_sigma] * 3, [c.init_accel_bias_sigma] * 3,
                                                 [c.init_gyro_bias_sigma] * 3]) ** 2)
        # per-sample noise std at the nominal IMU rate -> density; times dt gives the process noise
        self._qd_rate = np.concatenate([[0.0] * 3, [c.accel_sigma**2 / c.imu_rate] * 3,
                                        [c.gyro_sigma**2 / c.imu_rate] * 3, [c.accel_bias_walk**2] * 3,
                                        [c.gyro_bias_walk**2] * 3])
        self._rm = np.diag([c.mocap_pos_sigma**2] * 3 + [c.mocap_att_sigma**2] * 3)

    @property
    def omega(self) -> np.ndarray:
        """(N, 3) body angular velocity, rad/s (last gyro sample minus the estimated bias; 0 before one)."""
        return np.where(self.has_imu[:, None], self.gyro - self.b_g, 0.0)

    def _initialise(self, rows: np.ndarray, t: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
        self.t[rows], self.p[rows], self.v[rows] = t, pos, 0.0
        self.q[rows] = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
        self.b_a[rows], self.b_g[rows] = 0.0, 0.0
        self.cov[rows] = self._init_cov
        self.initialised[rows] = True

    def _propagate(self, rows: np.ndarray, t: np.ndarray) -> None:
        """Integrate nominal state and covariance of ``rows`` from their time to ``t`` with the held IMU sample."""
        dt = t - self.t[rows]
        go = (dt > 0) & self.has_imu[rows]
        if not go.all():
            stay = rows[~go]
            self.t[stay] = np.maximum(self.t[stay], t[~go])
            rows, t, dt = rows[go], t[go], dt[go]
            if rows.size == 0:
                return
        ix = slice(None) if rows.size == self.n and np.array_equal(rows, self._all) else rows  # all: views
        d = dt[:, None]
        q0 = self.q[ix]
        r = quat_matrix(q0)
        f_b = self.acc[ix] - self.b_a[ix]
        w_b = self.gyro[ix] - self.b_g[ix]
        a_w = (r @ f_b[..., None])[..., 0] + self._g
        v0 = self.v[ix]
        self.p[ix] = self.p[ix] + v0 * d + 0.5 * a_w * d * d
        self.v[ix] = v0 + a_w * d
        dq = quat_exp(w_b * d)
        q = quat_mul(q0, dq)
        self.q[ix] = q / np.linalg.norm(q, axis=-1, keepdims=True)
        d3 = d[:, :, None]
        f = np.tile(_EYE15, (rows.size, 1, 1))
        f[:, 0:3, 3:6] = np.eye(3) * d3
        f[:, 3:6, 6:9] = -(r @ _skew(f_b)) * d3
        f[:, 3:6, 9:12] = -r * d3
        f[:, 6:9, 6:9] = np.swapaxes(quat_matrix(dq), -1, -2)
        f[:, 6:9, 12:15] = -np.eye(3) * d3
        cov = f @ self.cov[ix] @ np.swapaxes(f, -1, -2)
        cov[:, _DIAG, _DIAG] += self._qd_rate * d
        self.cov[ix] = cov
        self.t[ix] = t

    def imu(self, rows, t, acc: np.ndarray, gyro: np.ndarray) -> None:
        """IMU samples of ``rows`` at times ``t`` (s): specific force (k, 3, m/s^2, body), body rate (k, 3, rad/s)."""
        rows, t = _rows_times(rows, t, self.n)
        acc, gyro = np.asarray(acc, float).reshape(-1, 3), np.asarray(gyro, float).reshape(-1, 3)
        init = self.initialised[rows]
        old = init & (t < self.t[rows])
        self.ignored[rows[old]] += 1
        gap = init & ~old & (t - self.t[rows] > self.cfg.max_dt)
        self.initialised[rows[gap]] = False  # sensor gap: wait for the next mocap sample
        prop = init & ~old & ~gap  # integrate the interval with the mean of the held and the new sample
        pr = rows[prop]
        held = pr[self.has_imu[pr]]
        hm = self.has_imu[pr]
        self.acc[held] = 0.5 * (self.acc[held] + acc[prop][hm])
        self.gyro[held] = 0.5 * (self.gyro[held] + gyro[prop][hm])
        self._propagate(pr, t[prop])
        keep = ~old
        kr = rows[keep]
        self.acc[kr], self.gyro[kr], self.has_imu[kr] = acc[keep], gyro[keep], True
        lost = keep & ~self.initialised[rows]
        self.t[rows[lost]] = t[lost]

    def mocap(self, rows, t, pos: np.ndarray, quat: np.ndarray) -> None:
        """Mocap poses of ``rows`` at times ``t`` (s): positions (k, 3, m), attitude quaternions (k, 4, w x y z)."""
        rows, t = _rows_times(rows, t, self.n)
        pos, quat = np.asarray(pos, float).reshape(-1, 3), np.asarray(quat, float).reshape(-1, 4)
        init = self.initialised[rows]
        if not init.all():
            self._initialise(rows[~init], t[~init], pos[~init], quat[~init])
        old = init & (t < self.t[rows])
        self.ignored[rows[old]] += 1
        upd = init & ~old
        if not upd.any():
            return
        rows, t, pos, quat = rows[upd], t[upd], pos[upd], quat[upd]
        self._propagate(rows, t)
        qm = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
        innov = np.concatenate([pos - self.p[rows], quat_log(quat_mul(quat_conj(self.q[rows]), qm))], -1)
        cov = self.cov[rows]
        hp = cov[:, _POSE, :]  # H P, (k, 6, 15)
        s = hp[:, :, _POSE] + self._rm
        k = np.swapaxes(np.linalg.solve(s, hp), -1, -2)  # (k, 15, 6)
        dx = (k @ innov[..., None])[..., 0]
        ikh = np.tile(_EYE15, (rows.size, 1, 1))
        ikh[:, :, _POSE] -= k
        cov = ikh @ cov @ np.swapaxes(ikh, -1, -2) + k @ self._rm @ np.swapaxes(k, -1, -2)
        self.cov[rows] = 0.5 * (cov + np.swapaxes(cov, -1, -2))
        self.p[rows] = self.p[rows] + dx[:, 0:3]
        self.v[rows] = self.v[rows] + dx[:, 3:6]
        q = quat_mul(self.q[rows], quat_exp(dx[:, 6:9]))
        self.q[rows] = q / np.linalg.norm(q, axis=-1, keepdims=True)
        self.b_a[rows] = self.b_a[rows] + dx[:, 9:12]
        self.b_g[rows] = self.b_g[rows] + dx[:, 12:15]


_ROW0 = np.zeros(1, dtype=np.int64)


class DroneKalmanFilter:
    """Mocap + IMU error-state Kalman filter for one vehicle: a :class:`DroneFilterBank` of one."""

    def __init__(self, cfg: DroneFilterConfig | None = None) -> None:
        self.bank = DroneFilterBank(1, cfg)
        self.cfg = self.bank.cfg

    @property
    def initialised(self) -> bool:
        return bool(self.bank.initialised[0])

    @property
    def t(self) -> float:
        """Filter time, s."""
        return float(self.bank.t[0])

    @property
    def ignored(self) -> int:
        """Samples older than the filter time (ignored)."""
        return int(self.bank.ignored[0])

    @property
    def pos(self) -> np.ndarray:
        """(3,) position, world, m."""
        return self.bank.p[0].copy()

    @property
    def vel(self) -> np.ndarray:
        """(3,) velocity, world, m/s."""
        return self.bank.v[0].copy()

    @property
    def quat(self) -> np.ndarray:
        """(4,) attitude (w, x, y, z), body->world."""
        return self.bank.q[0].copy()

    @property
    def omega(self) -> np.ndarray:
        """(3,) body angular velocity, rad/s (last gyro sample minus the estimated bias)."""
        return self.bank.omega[0]

    @property
    def b_a(self) -> np.ndarray:
        """(3,) accelerometer bias estimate, m/s^2."""
        return self.bank.b_a[0].copy()

    @property
    def b_g(self) -> np.ndarray:
        """(3,) gyro bias estimate, rad/s."""
        return self.bank.b_g[0].copy()

    @property
    def cov(self) -> np.ndarray:
        """(15, 15) error-state covariance."""
        return self.bank.cov[0].copy()

    def imu(self, t: float, acc: np.ndarray, gyro: np.ndarray) -> None:
        """IMU sample at time ``t`` (s): specific force (3, m/s^2, body) and body rate (3, rad/s)."""
        self.bank.imu(_ROW0, t, np.asarray(acc, float)[None], np.asarray(gyro, float)[None])

    def mocap(self, t: float, pos: np.ndarray, quat: np.ndarray) -> None:
        """Mocap pose at time ``t`` (s): position (3, m) and attitude quaternion (4, w x y z)."""
        self.bank.mocap(_ROW0, t, np.asarray(pos, float)[None], np.asarray(quat, float)[None])
