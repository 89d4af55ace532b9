"""Known measurement delays: the delay check and a per-row FIFO of timed samples (numpy).

A mocap sample received at time t was taken at t - d, d the pipeline's measured latency (what PX4's
EKF2 takes as ``EKF2_EV_DELAY``). The estimators fuse it at t - d: the drone filter runs its Kalman
filter on a horizon delayed by d, holding the IMU samples of the last d in a :class:`SampleQueue`, and
predicts its estimate forward through them (``drone_filter.DroneFilterBank``); the ball tracker stamps
each marker with t - d and its published state is flown forward with the flight model
(``ball_tracker.BallTrackerBank``). docs/estimation.md states the error bounds.
"""

from __future__ import annotations

import math

import numpy as np

MAX_MEASUREMENT_DELAY_S = 0.2
"""Longest measurement delay an estimator accepts, s."""


def check_delay(value: float, name: str) -> None:
    """ValueError naming the field ``name`` unless ``value`` is a finite delay in [0, 0.2] s."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 <= value <= MAX_MEASUREMENT_DELAY_S):
        raise ValueError(f"{name} must be a finite delay in [0, {MAX_MEASUREMENT_DELAY_S}] s (got {value})")


class SampleQueue:
    """N per-row FIFOs of timed samples, at most ``capacity`` each, oldest first.

    ``t`` (N, K) sample times, ``x`` (N, K, width) samples, ``count`` (N,) held per row. A row's times
    never decrease (its user drops older samples before ``push``).
    """

    def __init__(self, n: int, capacity: int, width: int) -> None:
        if capacity < 1:
            raise ValueError(f"SampleQueue: capacity must be >= 1 (got {capacity})")
        self.t = np.zeros((n, capacity))
        self.x = np.zeros((n, capacity, width))
        self.count = np.zeros(n, dtype=np.int64)
        self.capacity = capacity

    def newest(self, rows: np.ndarray) -> np.ndarray:
        """(k,) time of the newest sample of each of ``rows`` (-inf where empty)."""
        c = self.count[rows]
        return np.where(c > 0, self.t[rows, np.maximum(c - 1, 0)], -math.inf)

    def push(self, rows: np.ndarray, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Append sample ``x`` (k, width) at ``t`` (k,) to each of distinct ``rows`` (k,); a full row first
        gives up its oldest sample: returned as (rows, t, x) (none when no row was full)."""
        full = self.count[rows] >= self.capacity
        fr = rows[full]
        out = (fr, self.t[fr, 0].copy(), self.x[fr, 0].copy())
        if fr.size:
            self._drop(fr, np.ones(fr.size, dtype=np.int64))
        c = self.count[rows]
        self.t[rows, c], self.x[rows, c] = t, x
        self.count[rows] = c + 1
        return out

    def pop_through(self, rows: np.ndarray, t: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Remove the samples of distinct ``rows`` (k,) taken at or before ``t`` (k,) s; returns them as
        batches (rows, times, samples): batch j holds the j-th oldest removed sample of each row that had one."""
        c = self.count[rows]
        held = np.arange(self.capacity) < c[:, None]
        m = (held & (self.t[rows] <= t[:, None])).sum(axis=1)  # times are sorted: a leading run
        out = []
        for j in range(int(m.max(initial=0))):
            r = rows[m > j]
            out.append((r, self.t[r, j].copy(), self.x[r, j].copy()))
        go = m > 0
        if go.any():
            self._drop(rows[go], m[go])
        return out

    def _drop(self, rows: np.ndarray, m: np.ndarray) -> None:
        """Remove the ``m`` (k,) oldest samples of ``rows`` (k,)."""
        idx = np.minimum(np.arange(self.capacity)[None, :] + m[:, None], self.capacity - 1)
        self.t[rows] = np.take_along_axis(self.t[rows], idx, axis=1)
        self.x[rows] = np.take_along_axis(self.x[rows], idx[..., None], axis=1)
        self.count[rows] -= m
