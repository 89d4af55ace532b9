"""(Reference: the one-vehicle implementation before the filter banks.)

Ball tracking for deployment: the ball Kalman filter (one ball) plus racket-hit resets and extrapolation.

A racket hit is a velocity jump the smooth flight model cannot follow; when a marker position lies
more than ``reset_gate`` from the filter's prediction, the filter restarts at that position with the
velocity of the last two markers as its prior. ``estimate(t)`` extrapolates the filtered state to
time ``t`` with the same flight model, so the state can be published at 200 Hz from 120 Hz markers.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import torch

from jugglerl.estimation.ball_filter import BallFilterConfig, BallKalmanFilter, ball_flight


@dataclass(frozen=True)
class BallTrackerConfig:
    """Filter parameters and the hit-reset gate."""

    filter: BallFilterConfig = field(default_factory=lambda: BallFilterConfig(init_vel_sigma=2.0))
    """Ball EKF parameters (a wide velocity prior: after a hit the ball moves at several m/s)."""
    reset_gate: float = 0.02
    """Innovation norm (m) above which the filter restarts (a racket hit or a lost marker)."""
    max_gap: float = 0.1
    """A marker gap longer than this (s) restarts the filter."""

    def __post_init__(self) -> None:
        if not self.reset_gate > 0:
            raise ValueError(f"BallTrackerConfig.reset_gate must be > 0 m (got {self.reset_gate})")
        if not self.max_gap > 0:
            raise ValueError(f"BallTrackerConfig.max_gap must be > 0 s (got {self.max_gap})")


class BallTracker:
    """One ball from mocap marker positions (see module docstring)."""

    def __init__(self, cfg: BallTrackerConfig | None = None) -> None:
        self.cfg = cfg or BallTrackerConfig()
        self.kf = BallKalmanFilter(self.cfg.filter, num_envs=1, dtype=torch.float64)
        self.t: float | None = None
        self._last: tuple[float, np.ndarray] | None = None
        self.resets = 0

    def marker(self, t: float, pos: np.ndarray) -> None:
        """Marker position (3, m, world) measured at time ``t`` (s)."""
        z = torch.as_tensor(np.asarray(pos, float)[None, :], dtype=torch.float64)
        if self.t is None or t - self.t > self.cfg.max_gap:
            self.kf.reset(z)
        elif t > self.t:
            self.kf.predict(t - self.t)
            if float((z - self.kf.pos).norm()) > self.cfg.reset_gate:
                lt, lp = self._last
                v0 = torch.as_tensor(((np.asarray(pos, float) - lp) / (t - lt))[None, :], dtype=torch.float64)
                self.kf = BallKalmanFilter(self.cfg.filter, num_envs=1, dtype=torch.float64)
                self.kf.reset(z, vel=v0)
                self.resets += 1
            else:
                self.kf.update(z)
        else:
            return  # out of order: ignore
        self.t = t
        self._last = (t, np.asarray(pos, float).copy())

    def snapshot(self) -> tuple[float, torch.Tensor, torch.Tensor]:
        """(time of the last marker s, filtered position (1, 3), velocity (1, 3)), copied: a state that
        :meth:`extrapolate` can publish later (the twin defers the extrapolation to when it is read)."""
        if self.t is None:
            raise ValueError("BallTracker.snapshot: no marker received yet")
        return self.t, self.kf.pos.clone(), self.kf.vel.clone()

    def extrapolate(self, snap: tuple[float, torch.Tensor, torch.Tensor], t: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), velocity (3,)) of a :meth:`snapshot` extrapolated to time ``t`` (s)."""
        t0, p, v = snap
        if t > t0:
            c = self.cfg.filter
            p, v = ball_flight(p, v, t - t0, c.drag_k, c.gravity, c.max_substep)
        return p[0].numpy().copy(), v[0].numpy().copy()

    def estimate(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), velocity (3,)) extrapolated to time ``t`` (s) with the flight model."""
        if self.t is None:
            raise ValueError("BallTracker.estimate: no marker received yet")
        return self.extrapolate((self.t, self.kf.pos, self.kf.vel), t)


def with_noise(cfg: BallTrackerConfig, meas_sigma: float) -> BallTrackerConfig:
    """``cfg`` with the marker noise std replaced (m)."""
    return replace(cfg, filter=replace(cfg.filter, meas_sigma=meas_sigma))
