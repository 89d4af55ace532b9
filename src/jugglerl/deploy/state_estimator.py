"""The sender side of LCP: drone filter (mocap + IMU) and ball tracker (mocap marker) -> ``StateMsg``.

Runs where the sensors arrive (the companion computer or the mocap PC): feed it samples as they come
(``imu``, ``drone_pose``, ``ball_marker``, each with its measurement time in s) and publish
``state(t)`` at the IMU rate (200 Hz) with ``LcpUdpSender``. Positions world (z up), m; attitude
(w, x, y, z) body->world.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from jugglerl.deploy.lcp import StateMsg
from jugglerl.estimation.ball_tracker import BallTracker, BallTrackerConfig
from jugglerl.estimation.drone_filter import DroneFilterConfig, DroneKalmanFilter


class StateEstimator:
    """Both estimators behind one interface (see module docstring)."""

    def __init__(self, drone_cfg: DroneFilterConfig | None = None, ball_cfg: BallTrackerConfig | None = None,
                 mocap_delay_s: float | None = None) -> None:
        """``mocap_delay_s``: the lab's measured mocap latency (s, the ``measurement_delay_s`` of both
        filters, which then fuse each pose / marker at the time it was taken); None keeps the configs'."""
        if mocap_delay_s is not None:
            drone_cfg = replace(drone_cfg or DroneFilterConfig(), measurement_delay_s=mocap_delay_s)
            ball_cfg = replace(ball_cfg or BallTrackerConfig(), measurement_delay_s=mocap_delay_s)
        self.drone = DroneKalmanFilter(drone_cfg)
        self.ball = BallTracker(ball_cfg)

    def imu(self, t: float, acc: np.ndarray, gyro: np.ndarray) -> None:
        """IMU sample: specific force (3, m/s^2, body) and body rate (3, rad/s)."""
        self.drone.imu(t, acc, gyro)

    def drone_pose(self, t: float, pos: np.ndarray, quat: np.ndarray) -> None:
        """Mocap pose of the drone: position (3, m), attitude (4, w x y z)."""
        self.drone.mocap(t, pos, quat)

    def ball_marker(self, t: float, pos: np.ndarray) -> None:
        """Mocap marker position of the ball (3, m)."""
        self.ball.marker(t, pos)

    @property
    def ready(self) -> bool:
        return self.drone.initialised and self.ball.t is not None

    def state(self, t: float) -> StateMsg | None:
        """The estimated state at time ``t`` (ball extrapolated to ``t``), or None before both have data."""
        snap = self.snapshot(t)
        return None if snap is None else snap.msg()

    def snapshot(self, t: float) -> StateSnapshot | None:
        """The estimate at time ``t`` as a :class:`StateSnapshot` (the ball extrapolation deferred until
        ``msg()``), or None before both estimators have data."""
        if not self.ready:
            return None
        p, v, q, om = self.drone.estimate()
        return StateSnapshot(t, (p, q, v, om), self.ball, self.ball.snapshot())


class StateSnapshot:
    """A published estimate: the drone filter's state at ``t`` and the ball tracker's last filtered state."""

    def __init__(self, t: float, drone: tuple[np.ndarray, ...], tracker: BallTracker, ball: tuple) -> None:
        self.t, self._drone, self._tracker, self._ball = t, drone, tracker, ball

    def msg(self) -> StateMsg:
        """The ``StateMsg`` (ball extrapolated to ``t``)."""
        bp, bv = self._tracker.extrapolate(self._ball, self.t)

        def tup(a):
            return tuple(float(x) for x in a)

        pos, quat, vel, omega = self._drone
        return StateMsg(tup(pos), tup(quat), tup(vel), tup(omega), tup(bp), tup(bv))
