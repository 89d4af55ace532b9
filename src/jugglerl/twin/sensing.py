"""The twin's sensors, the deployment estimators they feed, and the state transport to the runtime.

Everything is batched over the trials (vehicle i = trial i): per physics sub-step (the IMU rate, 200 Hz)
:class:`SensorSuite`

* samples the mocap (``mocap_rate``, per-trial clock phase) at the sample times that fall inside the
  sub-step, interpolating the true state linearly between the sub-step's ends (quaternions by
  normalised lerp), adds noise, drops samples with the dropout probabilities, and feeds the drone pose
  and the ball marker, when received (sample time + ``mocap_latency_s``, in the sub-step of that time,
  before its IMU sample; stamped with it, the filters told ``estimator_mocap_delay_s``; with
  ``mocap_latency_jitter_s`` each sample's latency adds U[0, jitter] and samples are fed in arrival
  order, one older than a delivered sample of its kind dropped and counted in ``reordered``), to the
  deployment's filters (``estimation.drone_filter.DroneFilterBank`` and
  ``estimation.ball_tracker.BallTrackerBank``: per vehicle the code ``deploy.state_estimator`` runs for
  one vehicle);
* samples the IMU at the sub-step end (specific force R^T (dv/dt - g) of the sub-step, body rates,
  noise and constant biases) and feeds it;
* publishes the estimate stamped with the sub-step end (:class:`Published`: the drone filter's estimate and
  the ball tracker's last filtered state; the ball is flown to the stamp when the state is read, as
  ``StateEstimator.snapshot(t).msg()`` does).

With sensing off the published state is the true state (the ideal simulator).

Random draws come from per-trial streams (:class:`VehicleStreams`), so a trial's noise does not depend on
which other trials share the batch.

:class:`ChannelBank` delivers published states to each trial's runtime with a latency drawn per message
from the transport's quantile table: LCP delivers each datagram independently (the receiver keeps the
newest sequence number); the baseline TCP stream delivers in order, so a late message holds back the
ones behind it. ``deliver(vehicles, now)`` leaves in ``latest_*`` what a runtime draining its socket at
``now`` holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from jugglerl.deploy.lcp import STATE_DIM, STATE_SLICES, StateMsg
from jugglerl.estimation.ball_tracker import BallTrackerBank, BallTrackerConfig, fly_ball, with_noise
from jugglerl.estimation.drone_filter import DroneFilterBank, DroneFilterConfig, quat_exp, quat_matrix, quat_mul
from jugglerl.physics.state import SimState
from jugglerl.twin.config import SensingEffects, TransportEffects, sample_latencies

_POS, _QUAT, _VEL = STATE_SLICES["pos"], STATE_SLICES["quat"], STATE_SLICES["vel"]
_OMEGA, _BALL_POS, _BALL_VEL = STATE_SLICES["omega"], STATE_SLICES["ball_pos"], STATE_SLICES["ball_vel"]


def state_values(s: SimState) -> np.ndarray:
    """(N, 19) float64 true states in the ``lcp.STATE_SLICES`` layout."""
    return torch.cat([getattr(s, name) for name in STATE_SLICES], dim=-1).double().numpy()


class VehicleStreams:
    """Per-vehicle random streams (``numpy`` generators seeded ``[seed_i, salt]``), drawn in blocks of
    ``block`` draws of ``width`` values; ``take(vehicles)`` -> (k, width), the next draw of each vehicle."""

    def __init__(self, seeds: list[int], salt: int, width: int, normal: bool, block: int = 256) -> None:
        self.rngs = [np.random.default_rng([int(s), salt]) for s in seeds]
        self.width, self.normal, self.block = width, normal, block
        self.buf = np.stack([self._draw(r) for r in self.rngs]) if seeds else np.zeros((0, block, width))
        self.pos = np.zeros(len(seeds), dtype=np.int64)

    def _draw(self, rng: np.random.Generator) -> np.ndarray:
        shape = (self.block, self.width)
        return rng.standard_normal(shape) if self.normal else rng.random(shape)

    def take(self, vehicles: np.ndarray) -> np.ndarray:
        out = self.buf[vehicles, self.pos[vehicles]]
        self.pos[vehicles] += 1
        for i in vehicles[self.pos[vehicles] >= self.block]:
            self.buf[i], self.pos[i] = self._draw(self.rngs[i]), 0
        return out


@dataclass
class Published:
    """States published by the ``vehicles`` (k,) that have an estimate, stamped ``t`` (s)."""

    vehicles: np.ndarray
    """(k,) trial indices."""
    values: np.ndarray
    """(k, 19) drone estimate and the ball tracker's filtered state (at ``ball_t``)."""
    ball_t: np.ndarray
    """(k,) time of the ball state (the last marker; = ``t`` for true states), s."""
    t: float
    """The stamp, s."""
    suite: SensorSuite

    def msg(self, j: int) -> StateMsg:
        """Vehicle ``j`` (of the k) as the state message read at its stamp (the ball flown to ``t``)."""
        v = self.suite.read(self.values[j:j + 1], self.ball_t[j:j + 1], np.array([self.t]))[0]
        return StateMsg.from_values(tuple(float(x) for x in v))


class SensorSuite:
    """Sensors + estimators of N trials (see module docstring). ``seeds``: one per trial; ``t_start``: the
    first sub-step's start time, s."""

    def __init__(self, cfg: SensingEffects, n: int, seeds: list[int], dt: float, gravity: float = 9.81,
                 t_start: float = 0.0) -> None:
        self.cfg, self.n, self.dt = cfg, n, dt
        self.g = np.array([0.0, 0.0, -gravity])
        self.ba = np.asarray(cfg.accel_bias, float)
        self.bg = np.asarray(cfg.gyro_bias, float)
        self.ball_cfg = with_noise(BallTrackerConfig(measurement_delay_s=cfg.estimator_mocap_delay_s),
                                   max(cfg.ball_marker_sigma, 1e-5))
        self._last: tuple[SimState, np.ndarray] | None = None  # the last state and its values (the next prev)
        if not cfg.enabled:
            return
        dcfg = DroneFilterConfig(mocap_pos_sigma=max(cfg.mocap_pos_sigma, 1e-5),
                                 mocap_att_sigma=max(cfg.mocap_att_sigma, 1e-5),
                                 accel_sigma=max(cfg.accel_sigma, 1e-4), gyro_sigma=max(cfg.gyro_sigma, 1e-5),
                                 imu_rate=1.0 / dt, measurement_delay_s=cfg.estimator_mocap_delay_s)
        self.drone = DroneFilterBank(n, dcfg)
        self.ball = BallTrackerBank(n, self.ball_cfg)
        self.period = 1.0 / cfg.mocap_rate
        phase = [np.random.default_rng([int(s), 0x5E45]).uniform(0.0, self.period) for s in seeds]
        self.next_mocap = t_start + np.array(phase, dtype=float)
        self.imu_noise = VehicleStreams(seeds, 0x1A0, 6, normal=True)
        self.mocap_noise = VehicleStreams(seeds, 0x3C0, 9, normal=True)  # pose position, attitude, ball marker
        self.mocap_drop = VehicleStreams(seeds, 0xD20, 2, normal=False)  # pose, ball marker
        self.latency_jitter = (VehicleStreams(seeds, 0x717E, 2, normal=False)  # pose, ball marker
                               if cfg.mocap_latency_jitter_s > 0 else None)
        self.last_taken = np.full((n, 2), -np.inf)
        """(N, 2) sample time of the newest drone pose / ball marker fed (with latency jitter only)."""
        self.reordered = np.zeros(n, dtype=np.int64)
        """(N,) mocap samples dropped because a newer one of their kind had arrived first (jitter only)."""
        self.in_transit: list[tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]] = []
        """Mocap samples taken, not yet received (oldest first): (drone pose?, vehicles (k,), receive times
        (k,), positions (k, 3), attitudes (k, 4) or None for ball markers, sample times (k,))."""

    def _receive(self, t1: float) -> None:
        """Feed the filters, in the order taken, the mocap samples received by ``t1`` (before its IMU sample)."""
        if self.latency_jitter is not None:
            self._receive_in_arrival_order(t1)
            return
        left = []
        for is_pose, rows, t, pos, q, ts in self.in_transit:
            due = t <= t1
            if due.any():
                if is_pose:
                    self.drone.mocap(rows[due], t[due], pos[due], q[due])
                else:
                    self.ball.marker(rows[due], t[due], pos[due])
            if not due.all():
                left.append((is_pose, rows[~due], t[~due], pos[~due], None if q is None else q[~due], ts[~due]))
        self.in_transit = left

    def _receive_in_arrival_order(self, t1: float) -> None:
        """As ``_receive`` with jittered latencies: the samples received by ``t1`` are fed in arrival order,
        and one taken before the newest sample of its kind already fed is dropped (``reordered``)."""
        left, due_parts = [], {True: [], False: []}
        for is_pose, rows, t, pos, q, ts in self.in_transit:
            due = t <= t1
            if due.any():
                due_parts[is_pose].append((rows[due], t[due], pos[due], None if q is None else q[due], ts[due]))
            if not due.all():
                left.append((is_pose, rows[~due], t[~due], pos[~due], None if q is None else q[~due], ts[~due]))
        self.in_transit = left
        for is_pose, parts in due_parts.items():
            if not parts:
                continue
            rows, t, pos, ts = (np.concatenate([p[i] for p in parts]) for i in (0, 1, 2, 4))
            q = np.concatenate([p[3] for p in parts]) if is_pose else None
            order = np.lexsort((ts, t))  # by arrival, then by sample time
            rows, t, pos, ts = rows[order], t[order], pos[order], ts[order]
            q = None if q is None else q[order]
            rank = np.zeros(rows.size, dtype=np.int64)  # the filters take distinct rows per call
            seen: dict[int, int] = {}
            for k, r in enumerate(rows.tolist()):
                rank[k] = seen.get(r, 0)
                seen[r] = rank[k] + 1
            col = 0 if is_pose else 1
            for r in range(int(rank.max()) + 1):
                sel = np.flatnonzero(rank == r)
                fresh = ts[sel] > self.last_taken[rows[sel], col]
                self.reordered[rows[sel[~fresh]]] += 1
                sel = sel[fresh]
                if sel.size == 0:
                    continue
                self.last_taken[rows[sel], col] = ts[sel]
                if is_pose:
                    self.drone.mocap(rows[sel], t[sel], pos[sel], q[sel])
                else:
                    self.ball.marker(rows[sel], t[sel], pos[sel])

    def read(self, values: np.ndarray, ball_t: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(k, 19) published states read at times ``t`` (k,): the ball flown from ``ball_t`` to ``t``."""
        if not self.cfg.enabled:
            return values
        out = values.copy()
        out[:, _BALL_POS], out[:, _BALL_VEL] = fly_ball(self.ball_cfg.filter, ball_t, values[:, _BALL_POS],
                                                        values[:, _BALL_VEL], t)
        return out

    def step(self, t0: float, prev: SimState, state: SimState, active: np.ndarray) -> Published:
        """Sense the sub-step [t0, t0 + dt] of the ``active`` (k,) trials; returns what they publish."""
        active = np.asarray(active, dtype=np.int64)
        t1 = t0 + self.dt
        a = self._last[1] if self._last is not None and self._last[0] is prev else state_values(prev)
        b = a if state is prev else state_values(state)
        self._last = (state, b)
        if not self.cfg.enabled:
            return Published(active, b[active], np.full(active.size, t1), t1, self)
        c = self.cfg
        tm = self.next_mocap[active]
        due = tm <= t1
        while due.any():  # mocap samples inside this sub-step (at most one at 120 Hz / 200 Hz)
            sampled, ts = active[due], tm[due]
            w = ((ts - t0) / self.dt)[:, None]
            true = a[sampled] + w * (b[sampled] - a[sampled])
            z, u = self.mocap_noise.take(sampled), self.mocap_drop.take(sampled)
            lat = np.full((sampled.size, 2), c.mocap_latency_s)
            if self.latency_jitter is not None:
                lat = lat + c.mocap_latency_jitter_s * self.latency_jitter.take(sampled)
            pose = u[:, 0] >= c.mocap_dropout
            if pose.any():
                q = true[pose, _QUAT] / np.linalg.norm(true[pose, _QUAT], axis=-1, keepdims=True)
                q = quat_mul(q, quat_exp(c.mocap_att_sigma * z[pose, 3:6]))
                self.in_transit.append((True, sampled[pose], ts[pose] + lat[pose, 0],
                                        true[pose, _POS] + c.mocap_pos_sigma * z[pose, 0:3], q, ts[pose]))
            marker = u[:, 1] >= c.ball_dropout
            if marker.any():
                self.in_transit.append((False, sampled[marker], ts[marker] + lat[marker, 1],
                                        true[marker, _BALL_POS] + c.ball_marker_sigma * z[marker, 6:9], None,
                                        ts[marker]))
            self.next_mocap[sampled] = ts + self.period
            tm = self.next_mocap[active]
            due = tm <= t1
        self._receive(t1)
        ba_ = b[active]
        rot = quat_matrix(ba_[:, _QUAT])
        acc = (ba_[:, _VEL] - a[active, _VEL]) / self.dt
        z = self.imu_noise.take(active)
        f = (np.swapaxes(rot, -1, -2) @ (acc - self.g)[..., None])[..., 0] + self.ba + c.accel_sigma * z[:, 0:3]
        gyro = ba_[:, _OMEGA] + self.bg + c.gyro_sigma * z[:, 3:6]
        self.drone.imu(active, t1, f, gyro)
        ready = self.drone.initialised[active] & ~np.isnan(self.ball.t[active])
        pub = active[ready]
        p, v, q, omega = self.drone.estimate(pub)
        kf = self.ball.kf
        values = np.concatenate([p, q, v, omega, kf.pos.numpy()[pub], kf.vel.numpy()[pub]],
                                axis=-1)  # the STATE_SLICES order
        return Published(pub, values, self.ball.t[pub], t1, self)


class ChannelBank:
    """The state transports of N trials + their runtimes' receive side (see module docstring).

    ``latest_seq`` (N,) newest delivered sequence number (-1: none yet), ``latest_rx_ns`` /
    ``latest_stamp_ns`` (N,) its arrival and sender time (ns, simulated), ``latest_values`` (N, 19) and
    ``latest_ball_t`` (N,) its payload; ``accepted`` / ``rejected_stale`` (N,) receive counters.
    ``send`` is called once per ``dt`` at most; ``drain_s``: the longest time between two ``deliver`` calls
    of a trial, s.
    """

    def __init__(self, cfg: TransportEffects, n: int, seeds: list[int], dt: float, drain_s: float) -> None:
        self.cfg, self.n = cfg, n
        self.q = cfg.quantiles()
        self.in_order = cfg.kind == "baseline"
        self.latency = VehicleStreams(seeds, 0xC4A7, 1, normal=False)
        max_lat = max(lat for _, lat in self.q) if cfg.enabled else 0.0
        self.slots = int(math.ceil((max_lat + drain_s) / dt)) + 4
        """Ring of undelivered messages per trial (one is held at most the table's maximum latency plus the
        longest time between two ``deliver`` calls, ``drain_s``)."""
        k = self.slots
        self.arrival = np.full((n, k), np.inf)
        self.seq = np.zeros((n, k), dtype=np.int64)
        self.stamp = np.zeros((n, k))
        self.values = np.zeros((n, k, STATE_DIM))
        self.ball_t = np.zeros((n, k))
        self.in_flight = np.zeros((n, k), dtype=bool)
        self.sent = np.zeros(n, dtype=np.int64)
        self._last_arrival = np.full(n, -np.inf)
        self.latest_seq = np.full(n, -1, dtype=np.int64)
        self.latest_rx_ns = np.zeros(n, dtype=np.int64)
        self.latest_stamp_ns = np.zeros(n, dtype=np.int64)
        self.latest_values = np.zeros((n, STATE_DIM))
        self.latest_ball_t = np.zeros(n)
        self.accepted = np.zeros(n, dtype=np.int64)
        self.rejected_stale = np.zeros(n, dtype=np.int64)

    def send(self, pub: Published) -> None:
        """Publish ``pub``'s states (stamped ``pub.t``, s)."""
        vehicles = pub.vehicles
        if vehicles.size == 0:
            return
        if self.cfg.enabled:
            lat = sample_latencies(self.q, self.latency.take(vehicles)[:, 0])
        else:
            lat = np.zeros(vehicles.size)
        arrival = pub.t + lat
        if self.in_order:
            arrival = np.maximum(arrival, self._last_arrival[vehicles])
            self._last_arrival[vehicles] = arrival
        self.sent[vehicles] += 1
        seq = self.sent[vehicles]
        slot = seq % self.slots
        if self.in_flight[vehicles, slot].any():
            raise RuntimeError("ChannelBank: an undelivered message outlived its ring slot (deliver more often)")
        self.arrival[vehicles, slot], self.seq[vehicles, slot], self.stamp[vehicles, slot] = arrival, seq, pub.t
        self.values[vehicles, slot], self.ball_t[vehicles, slot] = pub.values, pub.ball_t
        self.in_flight[vehicles, slot] = True

    def deliver(self, vehicles: np.ndarray, now: np.ndarray) -> None:
        """Receive, for each of ``vehicles`` (k,), everything that arrived by its ``now`` (k,) s; the newest
        sequence number wins."""
        arrived = self.in_flight[vehicles] & (self.arrival[vehicles] <= now[:, None])
        if not arrived.any():
            return
        seq = self.seq[vehicles]
        newer = arrived & (seq > self.latest_seq[vehicles][:, None])
        self.accepted[vehicles] += newer.sum(axis=1)
        self.rejected_stale[vehicles] += (arrived & ~newer).sum(axis=1)
        self.in_flight[vehicles] &= ~arrived
        got = newer.any(axis=1)
        if got.any():
            r = vehicles[got]
            slot = np.where(newer[got], seq[got], -1).argmax(axis=1)
            self.latest_seq[r] = self.seq[r, slot]
            self.latest_rx_ns[r] = np.round(self.arrival[r, slot] * 1e9).astype(np.int64)
            self.latest_stamp_ns[r] = np.round(self.stamp[r, slot] * 1e9).astype(np.int64)
            self.latest_values[r], self.latest_ball_t[r] = self.values[r, slot], self.ball_t[r, slot]
