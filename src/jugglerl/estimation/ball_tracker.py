"""Ball tracking for deployment: the ball Kalman filter (one ball) plus racket-hit resets and extrapolation.

A racket hit is a velocity jump the smooth flight model cannot follow; when a marker position lies
more than ``reset_gate`` from the filter's prediction, the filter restarts at that position with the
velocity of the last two markers as its prior. ``estimate(t)`` extrapolates the filtered state to
time ``t`` with the same flight model, so the state can be published at 200 Hz from 120 Hz markers.

:class:`BallTrackerBank` tracks N balls (row i = one ball, each with its own marker clock; calls name
the rows they feed) with one batched :class:`BallKalmanFilter`; :class:`BallTracker` is one ball, a
bank of one (the deployment's tracker), so the lockstep twin and ``deploy run`` share this code.

Known mocap delay (``measurement_delay_s`` = d, ``estimation.delay``): a marker received at t was taken
at t - d, so it is filtered as the marker of t - d (the tracker's clock ``t`` is the sample time) and
the state published at t is the filtered state flown forward with the flight model (``estimate``,
``extrapolate``), the delay included. d = 0 takes each marker at its receive time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from jugglerl.estimation.ball_filter import BallFilterConfig, BallKalmanFilter, ball_flight
from jugglerl.estimation.delay import check_delay


@dataclass(frozen=True)
class BallTrackerConfig:
    """Filter parameters and the hit-reset gate."""

    filter: BallFilterConfig = field(default_factory=lambda: BallFilterConfig(init_vel_sigma=2.0))
    """Ball EKF parameters (a wide velocity prior: after a hit the ball moves at several m/s)."""
    reset_gate: float = 0.02
    """Innovation norm (m) above which the filter restarts (a racket hit or a lost marker)."""
    max_gap: float = 0.1
    """A marker gap longer than this (s) restarts the filter."""
    measurement_delay_s: float = 0.0
    """Known mocap delay (sample time -> receive time), s, in [0, 0.2]: a marker received at t is
    filtered at t - delay and the estimate flown forward (module docstring)."""

    def __post_init__(self) -> None:
        if not self.reset_gate > 0:
            raise ValueError(f"BallTrackerConfig.reset_gate must be > 0 m (got {self.reset_gate})")
        if not self.max_gap > 0:
            raise ValueError(f"BallTrackerConfig.max_gap must be > 0 s (got {self.max_gap})")
        check_delay(self.measurement_delay_s, "BallTrackerConfig.measurement_delay_s")


class BallTrackerBank:
    """N balls from mocap marker positions (see module docstring), float64 on the CPU.

    Per row: ``t`` (N,) sample time of the last marker (its receive time minus the measurement delay;
    NaN before one), ``resets`` (N,) filter restarts; the filtered state (at ``t``) is ``kf.pos`` /
    ``kf.vel`` (N, 3).
    """

    def __init__(self, n: int, cfg: BallTrackerConfig | None = None) -> None:
        self.cfg = cfg or BallTrackerConfig()
        self.n = n
        self.kf = BallKalmanFilter(self.cfg.filter, num_envs=n, dtype=torch.float64)
        self.t = np.full(n, np.nan)
        self.last_pos = np.zeros((n, 3))
        self.resets = np.zeros(n, dtype=np.int64)

    def marker(self, rows, t, pos: np.ndarray) -> None:
        """Marker positions (k, 3, m, world) of distinct ``rows`` (k,) received at times ``t`` (k,) s (taken
        ``measurement_delay_s`` earlier)."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        t = np.broadcast_to(np.asarray(t, float), rows.shape).astype(float)
        if self.cfg.measurement_delay_s:
            t = t - self.cfg.measurement_delay_s
        pos = np.asarray(pos, float).reshape(-1, 3)
        t_last = self.t[rows]
        seen = ~np.isnan(t_last)
        gap = np.where(seen, t - np.where(seen, t_last, 0.0), np.inf)
        fresh = ~seen | (gap > self.cfg.max_gap)  # start at the marker, at rest
        later = ~fresh & (t > t_last)  # predict, then update or (a racket hit) restart
        use = fresh | later  # out of order: ignored
        n = self.n
        z = np.zeros((n, 3))
        z[rows] = pos
        zt = torch.from_numpy(z)
        if later.any():
            lr = rows[later]
            dt = np.full(n, self.cfg.filter.max_substep)  # rows not predicted: one sub-step, discarded
            dt[lr] = t[later] - t_last[later]
            pred = np.zeros(n, dtype=bool)
            pred[lr] = True
            pm = torch.from_numpy(pred)
            self.kf.predict(torch.from_numpy(dt), pm)
            jump = pm & ((zt - self.kf.pos).norm(dim=-1) > self.cfg.reset_gate)
            if bool(jump.any()):
                v0 = np.zeros((n, 3))
                v0[lr] = (pos[later] - self.last_pos[lr]) / dt[lr, None]
                self.kf.reset(zt, mask=jump, vel=torch.from_numpy(v0))
                self.resets += jump.numpy()
            self.kf.update(zt, mask=pm & ~jump)
        if fresh.any():
            m = np.zeros(n, dtype=bool)
            m[rows[fresh]] = True
            self.kf.reset(zt, mask=torch.from_numpy(m))
        ur = rows[use]
        self.t[ur] = t[use]
        self.last_pos[ur] = pos[use]

    def extrapolate(self, t0: np.ndarray, pos: np.ndarray, vel: np.ndarray,
                    t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Filtered states (k, 3) of marker times ``t0`` (k,) flown to times ``t`` (k,) s (:func:`fly_ball`)."""
        return fly_ball(self.cfg.filter, t0, pos, vel, t)


def fly_ball(cfg: BallFilterConfig, t0: np.ndarray, pos: np.ndarray, vel: np.ndarray,
             t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k, 3) ball states at times ``t0`` (k,) flown with the filter's flight model to times ``t`` (k,) s
    (never back in time: rows with t <= t0 stay as they are)."""
    dt = np.maximum(np.asarray(t, float) - np.asarray(t0, float), 0.0)
    p, v = ball_flight(torch.as_tensor(np.asarray(pos, float)), torch.as_tensor(np.asarray(vel, float)),
                       torch.from_numpy(dt[:, None]), cfg.drag_k, cfg.gravity, cfg.max_substep)
    return p.numpy(), v.numpy()


_ROW0 = np.zeros(1, dtype=np.int64)


class BallTracker:
    """One ball from mocap marker positions (see module docstring): a :class:`BallTrackerBank` of one."""

    def __init__(self, cfg: BallTrackerConfig | None = None) -> None:
        self.bank = BallTrackerBank(1, cfg)
        self.cfg = self.bank.cfg

    @property
    def kf(self) -> BallKalmanFilter:
        """The filter (one row)."""
        return self.bank.kf

    @property
    def t(self) -> float | None:
        """Sample time of the last marker, s (receive time minus the measurement delay; None before one)."""
        t = float(self.bank.t[0])
        return None if math.isnan(t) else t

    @property
    def resets(self) -> int:
        """Filter restarts (racket hits, lost markers)."""
        return int(self.bank.resets[0])

    def marker(self, t: float, pos: np.ndarray) -> None:
        """Marker position (3, m, world) received at time ``t`` (s)."""
        self.bank.marker(_ROW0, t, np.asarray(pos, float)[None])

    def snapshot(self) -> tuple[float, torch.Tensor, torch.Tensor]:
        """(time of the last marker s, filtered position (1, 3), velocity (1, 3)), copied: a state that
        :meth:`extrapolate` can publish later (the twin defers the extrapolation to when it is read)."""
        if self.t is None:
            raise ValueError("BallTracker.snapshot: no marker received yet")
        return self.t, self.kf.pos.clone(), self.kf.vel.clone()

    def extrapolate(self, snap: tuple[float, torch.Tensor, torch.Tensor], t: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), velocity (3,)) of a :meth:`snapshot` extrapolated to time ``t`` (s)."""
        t0, p, v = snap
        p, v = self.bank.extrapolate(np.array([t0]), p.numpy(), v.numpy(), np.array([t]))
        return p[0], v[0]

    def estimate(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), velocity (3,)) extrapolated to time ``t`` (s) with the flight model."""
        if self.t is None:
            raise ValueError("BallTracker.estimate: no marker received yet")
        return self.extrapolate((self.t, self.kf.pos, self.kf.vel), t)


def with_noise(cfg: BallTrackerConfig, meas_sigma: float) -> BallTrackerConfig:
    """``cfg`` with the marker noise std replaced (m)."""
    return replace(cfg, filter=replace(cfg.filter, meas_sigma=meas_sigma))
