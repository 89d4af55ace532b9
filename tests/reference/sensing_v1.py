"""(Reference: the implementation before the batched one.)

The twin's sensors, the deployment estimators they feed, and the state transport to the runtime.

Per trial, every physics sub-step (the IMU rate, 200 Hz) :class:`SensorSuite`:

* samples the mocap (``mocap_rate``, per-trial clock phase) at the sample times that fall inside the
  sub-step, interpolating the true state linearly between the sub-step's ends (quaternions by
  normalised lerp), adds noise, drops samples with the dropout probabilities, and feeds the drone pose
  and the ball marker to the trial's ``deploy.state_estimator.StateEstimator`` (the filters the
  deployment runs);
* samples the IMU at the sub-step end (specific force R^T (dv/dt - g) of the sub-step, body rates,
  noise and constant biases) and feeds it;
* publishes the estimator's state stamped with the sub-step end (``StateEstimator.snapshot``).

With sensing off the published state is the true state (the ideal simulator).

:class:`Channel` delivers published states to the runtime with a latency drawn per message from the
transport's quantile table: LCP delivers each datagram independently (the receiver keeps the newest
sequence number); the baseline TCP stream delivers in order, so a late message holds back the ones
behind it. ``latest(now)`` is what a runtime draining its socket at ``now`` holds.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch

from jugglerl.deploy.lcp import StateMsg
from jugglerl.deploy.state_estimator import StateEstimator
from jugglerl.estimation.ball_tracker import BallTrackerConfig, with_noise
from jugglerl.estimation.drone_filter import DroneFilterConfig, quat_exp, quat_mul
from jugglerl.physics.state import SimState
from jugglerl.twin.config import SensingEffects, TransportEffects, sample_latency


class TrueState:
    """A published true state (sensing off): same interface as ``deploy.state_estimator.StateSnapshot``."""

    def __init__(self, values: tuple[float, ...]) -> None:
        self._values = values

    def msg(self) -> StateMsg:
        return StateMsg.from_values(self._values)


def _state_rows(s: SimState) -> np.ndarray:
    """(N, 19) float64: pos, quat, vel, omega, ball_pos, ball_vel (the StateMsg order)."""
    return torch.cat((s.pos, s.quat, s.vel, s.omega, s.ball_pos, s.ball_vel), dim=-1).double().numpy()


class SensorSuite:
    """Sensors + estimators of N trials (see module docstring). ``seeds``: one per trial; ``t_start``: the
    first sub-step's start time, s."""

    def __init__(self, cfg: SensingEffects, n: int, seeds: list[int], dt: float, gravity: float = 9.81,
                 t_start: float = 0.0) -> None:
        self.cfg, self.n, self.dt = cfg, n, dt
        self.rngs = [np.random.default_rng([s, 0x5E45]) for s in seeds]
        self.g = np.array([0.0, 0.0, -gravity])
        if cfg.enabled:
            dcfg = DroneFilterConfig(mocap_pos_sigma=max(cfg.mocap_pos_sigma, 1e-5),
                                     mocap_att_sigma=max(cfg.mocap_att_sigma, 1e-5),
                                     accel_sigma=max(cfg.accel_sigma, 1e-4), gyro_sigma=max(cfg.gyro_sigma, 1e-5),
                                     imu_rate=1.0 / dt)
            bcfg = with_noise(BallTrackerConfig(), max(cfg.ball_marker_sigma, 1e-5))
            self.estimators = [StateEstimator(dcfg, bcfg) for _ in range(n)]
            period = 1.0 / cfg.mocap_rate
            self.period = period
            self.next_mocap = np.array([t_start + r.uniform(0.0, period) for r in self.rngs])
        self.ba = np.asarray(cfg.accel_bias, float)
        self.bg = np.asarray(cfg.gyro_bias, float)

    def step(self, t0: float, prev: SimState, state: SimState, active: list[int]) -> list:
        """Sense the sub-step [t0, t0 + dt] of the ``active`` trials; returns one published state per
        active trial (``StateSnapshot`` / ``TrueState``, or None while the estimator is not ready)."""
        t1 = t0 + self.dt
        b = _state_rows(state)
        if not self.cfg.enabled:
            return [TrueState(tuple(b[i].tolist())) for i in active]
        a = _state_rows(prev)
        c, out = self.cfg, []
        lat = c.mocap_latency_s
        for i in active:
            est, rng = self.estimators[i], self.rngs[i]
            tm = self.next_mocap[i]
            while tm <= t1:  # mocap samples inside this sub-step (at most one at 120 Hz / 200 Hz)
                w = (tm - t0) / self.dt
                row = a[i] + w * (b[i] - a[i])
                if rng.random() >= c.mocap_dropout:
                    q = row[3:7] / np.linalg.norm(row[3:7])
                    q = quat_mul(q, quat_exp(c.mocap_att_sigma * rng.standard_normal(3)))
                    est.drone_pose(tm + lat, row[0:3] + c.mocap_pos_sigma * rng.standard_normal(3), q)
                if rng.random() >= c.ball_dropout:
                    est.ball_marker(tm + lat, row[13:16] + c.ball_marker_sigma * rng.standard_normal(3))
                tm += self.period
            self.next_mocap[i] = tm
            q = b[i, 3:7]
            w_, x, y, z = q
            rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w_ * z), 2 * (x * z + w_ * y)],
                            [2 * (x * y + w_ * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w_ * x)],
                            [2 * (x * z - w_ * y), 2 * (y * z + w_ * x), 1 - 2 * (x * x + y * y)]])
            acc = (b[i, 7:10] - a[i, 7:10]) / self.dt
            f = rot.T @ (acc - self.g) + self.ba + c.accel_sigma * rng.standard_normal(3)
            gyro = b[i, 10:13] + self.bg + c.gyro_sigma * rng.standard_normal(3)
            est.imu(t1, f, gyro)
            out.append(est.snapshot(t1))
        return out


class Datagram:
    """What the runtime's state source holds: ``seq``, ``stamp_ns``, ``msg`` and ``rx_ns`` (the arrival
    on the receiver's clock, here simulated time: the runtime judges staleness on it), as
    ``deploy.lcp.Datagram``."""

    def __init__(self, seq: int, stamp_ns: int, published) -> None:
        self.seq, self.stamp_ns, self._published, self._msg = seq, stamp_ns, published, None
        self.rx_ns = 0

    @property
    def msg(self) -> StateMsg:
        if self._msg is None:
            self._msg = self._published.msg()
        return self._msg


class _Filter:
    """Receive counters with the interface the runtime reads (``transport`` receivers' ``filter``)."""

    def __init__(self) -> None:
        self.accepted = 0
        self.rejected: dict[str, int] = {"stale_seq": 0}

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


class Channel:
    """One trial's state transport + the runtime's receive side (``latest``, ``filter``)."""

    def __init__(self, cfg: TransportEffects, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        self.q = cfg.quantiles()
        self.in_order = cfg.kind == "baseline"
        self.pending: deque[tuple[float, Datagram]] = deque()
        self.latest: Datagram | None = None
        self.filter = _Filter()
        self.seq = 0
        self._last_arrival = -np.inf
        self.latencies: list[float] = []

    def send(self, t: float, published) -> None:
        """Publish a state stamped ``t`` (s)."""
        if published is None:
            return
        lat = sample_latency(self.q, float(self.rng.random())) if self.cfg.enabled else 0.0
        arrival = t + lat
        if self.in_order:
            arrival = max(arrival, self._last_arrival)
            self._last_arrival = arrival
        self.seq += 1
        self.pending.append((arrival, Datagram(self.seq, int(round(t * 1e9)), published)))

    def deliver(self, now: float) -> None:
        """Receive everything that arrived by ``now`` (s); the newest sequence number wins."""
        keep: deque = deque()
        for arrival, dg in self.pending:
            if arrival <= now:
                if self.latest is None or dg.seq > self.latest.seq:
                    dg.rx_ns = int(round(arrival * 1e9))
                    self.latest = dg
                    self.filter.accepted += 1
                    self.latencies.append(arrival - dg.stamp_ns * 1e-9)
                else:
                    self.filter.rejected["stale_seq"] += 1
            else:
                keep.append((arrival, dg))
        self.pending = keep
