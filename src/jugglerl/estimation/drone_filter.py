"""Drone state estimator: an error-state Kalman filter fusing mocap pose with an IMU (numpy).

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

Known mocap delay (``measurement_delay_s`` = d > 0, ``estimation.delay``): a pose received at t was
taken at t - d. The Kalman filter above then runs on a horizon delayed by d: IMU samples wait in a
per-row queue and reach it once they are d older than the newest one, or when a pose arrives (those
up to t - d first, then the pose is fused at t - d). The published estimate (``estimate``) is the
filter's nominal state integrated forward through the queued IMU samples with the same integration
(the newest IMU sample's time; the covariance stays on the delayed horizon). d = 0 fuses each pose
at its receive time, with no queue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jugglerl.estimation.delay import SampleQueue, check_delay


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
    measurement_delay_s: float = 0.0
    """Known mocap delay (sample time -> receive time), s, in [0, 0.2]: a pose received at t is fused
    as the state at t - delay and the estimate predicted forward with the IMU (module docstring)."""

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            if name not in ("gravity", "measurement_delay_s") and not getattr(self, name) > 0:
                raise ValueError(f"DroneFilterConfig.{name} must be > 0 (got {getattr(self, name)})")
        check_delay(self.measurement_delay_s, "DroneFilterConfig.measurement_delay_s")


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


def _integrate(p: np.ndarray, v: np.ndarray, q0: np.ndarray, f_b: np.ndarray, w_b: np.ndarray, d: np.ndarray,
               g: np.ndarray) -> tuple[np.ndarray, ...]:
    """Nominal state (k, 3), (k, 3), (k, 4) integrated over (k, 1) ``d`` s with bias-corrected specific
    force ``f_b`` and body rate ``w_b`` (k, 3) held; returns (p, v, q, R(q0), dq)."""
    r = quat_matrix(q0)
    a_w = (r @ f_b[..., None])[..., 0] + g
    p = p + v * d + 0.5 * a_w * d * d
    v = v + a_w * d
    dq = quat_exp(w_b * d)
    q = quat_mul(q0, dq)
    return p, v, q / np.linalg.norm(q, axis=-1, keepdims=True), r, dq


def _rows_times(rows, t, n: int) -> tuple[np.ndarray, np.ndarray]:
    rows = np.asarray(rows, dtype=np.int64).reshape(-1)
    return rows, np.broadcast_to(np.asarray(t, float), rows.shape).astype(float)


class DroneFilterBank:
    """N independent mocap + IMU error-state Kalman filters (see module docstring), as arrays.

    State per row: ``p``, ``v`` (N, 3), ``q`` (N, 4), ``b_a``, ``b_g`` (N, 3), ``cov`` (N, 15, 15), the
    filter time ``t`` (N,), ``initialised`` (N,) bool and ``ignored`` (N,) int. ``imu`` and ``mocap``
    take ``rows`` (k,) distinct row indices, times (k,) (or one time for all) and (k, ...) samples; each
    row does exactly what a one-vehicle filter does with that sample. With a measurement delay these
    arrays are the filter on the delayed horizon and ``estimate(rows)`` is the published state.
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
        self.delay = c.measurement_delay_s
        self.queue: SampleQueue | None = None
        """IMU samples (acc, gyro) of the last ``delay`` not yet fed to the filter (None without a delay)."""
        if self.delay > 0:  # the samples of one delay at twice the nominal rate; more push the oldest out
            self.queue = SampleQueue(n, int(math.ceil(2.0 * self.delay * c.imu_rate)) + 4, 6)

    @property
    def omega(self) -> np.ndarray:
        """(N, 3) body angular velocity, rad/s (last gyro sample minus the estimated bias; 0 before one)."""
        return np.where(self.has_imu[:, None], self.gyro - self.b_g, 0.0)

    def estimate(self, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The published state of ``rows`` (k,): position (k, 3), velocity (k, 3), attitude (k, 4) and body
        rate (k, 3), at the newest IMU sample. With a measurement delay: the filter's nominal state
        integrated through the queued IMU samples as the filter will integrate them."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        p, v, q, om = self.p[rows], self.v[rows], self.q[rows], self.omega[rows]
        if self.queue is None or not self.queue.count[rows].any():
            return p, v, q, om
        qu, c = self.queue, self.cfg
        t, has = self.t[rows].copy(), self.has_imu[rows].copy()
        acc, gyro = self.acc[rows].copy(), self.gyro[rows].copy()
        b_a, b_g, live = self.b_a[rows], self.b_g[rows], self.initialised[rows].copy()
        count = qu.count[rows]
        for j in range(int(count.max())):  # what ``imu`` will do with each queued sample, nominal state only
            s = np.flatnonzero(count > j)
            tj, xj = qu.t[rows[s], j], qu.x[rows[s], j]
            dt = tj - t[s]
            live[s] &= dt <= c.max_dt
            go = has[s] & live[s] & (dt > 0)  # the interval's mean of the held and the queued sample
            g_ = s[go]
            if g_.size:
                f_b = 0.5 * (acc[g_] + xj[go, :3]) - b_a[g_]
                w_b = 0.5 * (gyro[g_] + xj[go, 3:]) - b_g[g_]
                p[g_], v[g_], q[g_], _, _ = _integrate(p[g_], v[g_], q[g_], f_b, w_b, dt[go][:, None], self._g)
            t[s] = np.maximum(t[s], tj)
            acc[s], gyro[s], has[s] = xj[:, :3], xj[:, 3:], True
        return p, v, q, np.where(has[:, None], gyro - b_g, 0.0)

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
        f_b = self.acc[ix] - self.b_a[ix]
        w_b = self.gyro[ix] - self.b_g[ix]
        self.p[ix], self.v[ix], self.q[ix], r, dq = _integrate(self.p[ix], self.v[ix], self.q[ix], f_b, w_b, d,
                                                               self._g)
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
        if self.queue is None:
            self._imu(rows, t, acc, gyro)
            return
        old = t < np.maximum(self.t[rows], self.queue.newest(rows))
        self.ignored[rows[old]] += 1
        keep = ~old
        rows, t = rows[keep], t[keep]
        out_r, out_t, out_x = self.queue.push(rows, t, np.concatenate([acc[keep], gyro[keep]], axis=-1))
        if out_r.size:  # a full queue: its oldest sample goes to the filter now
            self._imu(out_r, out_t, out_x[:, :3], out_x[:, 3:])
        self._release(rows, t - self.delay)

    def _release(self, rows: np.ndarray, t: np.ndarray) -> None:
        """Feed the filter the queued IMU samples of ``rows`` (k,) taken at or before ``t`` (k,) s, in order."""
        for r, tj, xj in self.queue.pop_through(rows, t):
            self._imu(r, tj, xj[:, :3], xj[:, 3:])

    def _imu(self, rows: np.ndarray, t: np.ndarray, acc: np.ndarray, gyro: np.ndarray) -> None:
        """The filter's IMU step (``imu`` on the filter's horizon)."""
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
        """Mocap poses of ``rows`` received at times ``t`` (s), taken ``measurement_delay_s`` earlier: positions
        (k, 3, m), attitude quaternions (k, 4, w x y z)."""
        rows, t = _rows_times(rows, t, self.n)
        pos, quat = np.asarray(pos, float).reshape(-1, 3), np.asarray(quat, float).reshape(-1, 4)
        if self.queue is not None:
            t = t - self.delay
            self._release(rows, t)
        self._mocap(rows, t, pos, quat)

    def _mocap(self, rows: np.ndarray, t: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
        """The filter's pose update at the sample times ``t`` (k,)."""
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
        """Filter time, s (the delayed horizon with a measurement delay)."""
        return float(self.bank.t[0])

    @property
    def ignored(self) -> int:
        """Samples older than the filter time (ignored)."""
        return int(self.bank.ignored[0])

    def estimate(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position (3,), velocity (3,), attitude (4,), body rate (3,)) at the newest IMU sample
        (:meth:`DroneFilterBank.estimate`)."""
        p, v, q, om = self.bank.estimate(_ROW0)
        return p[0], v[0], q[0], om[0]

    @property
    def pos(self) -> np.ndarray:
        """(3,) position, world, m (the published estimate)."""
        return self.estimate()[0]

    @property
    def vel(self) -> np.ndarray:
        """(3,) velocity, world, m/s (the published estimate)."""
        return self.estimate()[1]

    @property
    def quat(self) -> np.ndarray:
        """(4,) attitude (w, x, y, z), body->world (the published estimate)."""
        return self.estimate()[2]

    @property
    def omega(self) -> np.ndarray:
        """(3,) body angular velocity, rad/s (last gyro sample minus the estimated bias)."""
        return self.estimate()[3]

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
        """Mocap pose received at time ``t`` (s): position (3, m) and attitude quaternion (4, w x y z)."""
        self.bank.mocap(_ROW0, t, np.asarray(pos, float)[None], np.asarray(quat, float)[None])
