"""The runtime's fail-safe: stop the policy when the ball is lost or the state degrades, hold, then land.

Triggers (``SAFETY_TRIGGERS``), checked every control cycle on a valid state (one that passed the
runtime's freshness and plausibility checks) while the policy flies:

* ``box``: the drone outside the soft box (``box_xy``, ``box_z``), which lies strictly inside the
  task's ``drone_out`` bounds (``task.quad_xy_bound``, ``task.quad_z_bounds``);
* ``tilt``: the drone tilted more than ``max_tilt_deg`` (angle between body z and world z);
* ``speed``: the drone faster than ``max_speed``;
* ``ball_below``: the ball centre more than ``ball_below_m`` below the racket centre (CoG + ``offset``
  along body z);
* ``ball_timeout``: no ball sample for more than ``ball_timeout_s`` (needs the time of the ball
  state's last sample; the lockstep twin knows it, an LCP STATE does not carry it, so ``deploy run``
  relies on ``ball_below``: a lost ball's extrapolation falls below the racket);
* ``box_ahead``: the drone moving out so fast that it could not stop short of the arena's edge: per
  horizontal axis its stopping point p + v d + a d^2 / 2 + v'|v'| / (2 ``brake_acc``), v' = v + a d,
  d = ``brake_delay_s``, a = the horizontal acceleration its tilt gives it (g tan of the tilt, toward
  it; ``ahead_tilt``), lies beyond ``ahead_xy`` (or ``box_xy`` if larger; below ``task.quad_xy_bound``):
  a fast drift latches early enough for the hold to stop it inside the arena, a slow one only at the
  box. Horizontal only (a fast fall latches at ``box_z``'s low edge); level, in effect a speed limit
  that falls with the distance from the centre (about 3 m/s per axis at the centre, 2 m/s at 1 m out)
  on one cycle's state estimate. It is checked last: a state that breaks a measured limit is named by that limit.

When one fires the vehicle latches (until :meth:`SafetyBank.clear`, a new trial or a restart): the
policy no longer flies; a PD position hold (:func:`hold_command`) flies the drone to the hold point
(the xy where it fired, clamped into the box, at ``hold_z``) for ``hold_s``, then descends at
``land_speed`` to ``land_z`` and idles the motors (zero thrust) once below ``land_z + idle_below_m``.
The hold is CTBR: collective thrust along the current body z and body rates from the attitude
error to the thrust direction the PD loop asks for (yaw rate 0: the heading is kept).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jugglerl.deploy.lcp import STATE_SLICES
from jugglerl.task.config import TaskConfig

SAFETY_TRIGGERS = ("box", "tilt", "speed", "ball_below", "ball_timeout", "box_ahead")
"""Why the fail-safe latched, in the order checked (the first that holds names it)."""
PHASES = ("hold", "land", "landed")
"""What a latched vehicle flies: the position hold, the descent, motors idle."""


@dataclass(frozen=True)
class SafetyConfig:
    """The fail-safe's triggers and its hold-and-land controller (module docstring)."""

    enabled: bool = True
    """Check the triggers (False: the policy flies until the runtime stops, as before)."""
    box_xy: float = 1.5
    """Soft box: |x| or |y| of the drone above this fires ``box``, m (< the task's ``quad_xy_bound``, 2 m)."""
    box_z: tuple[float, float] = (0.5, 2.6)
    """Soft box: drone height outside this range fires ``box``, m (inside the task's ``quad_z_bounds``)."""
    ahead_xy: float = 1.8
    """``box_ahead``: a horizontal stopping point beyond this (or ``box_xy`` if larger) fires, m (< the
    task's ``quad_xy_bound``, 2 m: the margin covers the stopping model's error)."""
    brake_acc: float = 3.0
    """Horizontal deceleration ``box_ahead`` counts on, m/s^2; with ``brake_delay_s`` the stopping model
    approximates the hold's overshoot on the simulator latched 20 deg tilted outward (0.43 m from 1 m/s, 0.88 m
    from 2 m/s; docs/deploy.md); inf: the stopping point is the position (the box checks it only)."""
    brake_delay_s: float = 0.1
    """Time ``box_ahead`` lets the drone go on at its velocity and acceleration before braking, s (the
    attitude change the hold needs; 0: none)."""
    ahead_tilt: bool = True
    """``box_ahead`` counts the horizontal acceleration of the drone's tilt, g tan(tilt) toward it, over
    ``brake_delay_s`` (a drone tilted outward is still speeding up when the hold takes over); False: the
    velocity alone."""
    max_tilt_deg: float = 60.0
    """Tilt of body z from world z above this fires ``tilt``, deg."""
    max_speed: float = 4.0
    """Drone speed above this fires ``speed``, m/s."""
    ball_below_m: float = 0.3
    """Ball centre more than this below the racket centre fires ``ball_below``, m."""
    ball_timeout_s: float = 0.5
    """No ball sample for longer than this fires ``ball_timeout``, s (where the sample time is known)."""
    hold_z: float = 1.0
    """Height of the hold point, m (inside ``box_z``)."""
    hold_s: float = 2.0
    """Time at the hold point before the descent starts, s."""
    land_speed: float = 0.3
    """Descent rate, m/s."""
    land_z: float = 0.0
    """Height the descent's set-point stops at (the floor), m."""
    idle_below_m: float = 0.1
    """Once the set-point reached ``land_z`` and the drone is below ``land_z`` + this (m), zero thrust."""
    kp_xy: float = 4.0
    """Horizontal position gain, 1/s^2 (natural frequency 2 rad/s)."""
    kd_xy: float = 3.6
    """Horizontal velocity gain, 1/s (damping ratio 0.9)."""
    kp_z: float = 6.0
    """Vertical position gain, 1/s^2."""
    kd_z: float = 4.4
    """Vertical velocity gain, 1/s (damping ratio 0.9)."""
    attitude_gain: float = 8.0
    """Body rate per rad of thrust-direction error, 1/s."""
    max_hold_tilt_deg: float = 35.0
    """Largest tilt the hold asks for, deg (limits the horizontal acceleration to g tan of it)."""
    max_vertical_acc: float = 4.0
    """Largest vertical acceleration the hold asks for, m/s^2."""

    def __post_init__(self) -> None:
        lo, hi = self.box_z
        checks = [(0 < self.box_xy < math.inf, "box_xy", "a finite number > 0 m", self.box_xy),
                  (0 <= lo < hi < math.inf, "box_z", "(low, high) with 0 <= low < high", self.box_z),
                  (0 < self.max_tilt_deg <= 180, "max_tilt_deg", "in (0, 180]", self.max_tilt_deg),
                  (lo <= self.hold_z <= hi, "hold_z", f"inside box_z {self.box_z}", self.hold_z),
                  (0 < self.max_hold_tilt_deg < 80, "max_hold_tilt_deg", "in (0, 80)", self.max_hold_tilt_deg),
                  (0 <= self.land_z < lo, "land_z", f"in [0, box_z low {lo})", self.land_z),
                  (0 <= self.hold_s < math.inf, "hold_s", "a finite number >= 0 s", self.hold_s),
                  (0 < self.brake_acc <= math.inf, "brake_acc", "a number > 0 m/s^2 (inf: off)", self.brake_acc),
                  (0 <= self.brake_delay_s <= 1, "brake_delay_s", "in [0, 1] s", self.brake_delay_s)]
        for name in ("ahead_xy", "max_speed", "ball_below_m", "ball_timeout_s", "land_speed", "idle_below_m",
                     "kp_xy", "kd_xy", "kp_z", "kd_z", "attitude_gain", "max_vertical_acc"):
            v = getattr(self, name)
            checks.append((0 < v < math.inf, name, "a finite number > 0", v))
        for ok, name, what, v in checks:
            if not ok:
                raise ValueError(f"SafetyConfig.{name} must be {what} (got {v!r})")

    def check_task(self, task: TaskConfig) -> None:
        """ValueError unless the soft box lies strictly inside ``task``'s drone_out bounds."""
        qlo, qhi = task.quad_z_bounds
        if not self.ahead_xy < task.quad_xy_bound:
            raise ValueError(f"SafetyConfig.ahead_xy must lie below the drone_out bound |x|, |y| <= "
                             f"{task.quad_xy_bound} m of task {task.name!r} (got {self.ahead_xy})")
        if not (self.box_xy < task.quad_xy_bound and qlo < self.box_z[0] and self.box_z[1] < qhi):
            raise ValueError(f"SafetyConfig: the soft box (|x|, |y| <= {self.box_xy}, z in {list(self.box_z)}) must "
                             f"lie strictly inside task {task.name!r}'s drone_out bounds (|x|, |y| <= "
                             f"{task.quad_xy_bound}, z in {list(task.quad_z_bounds)})")


def _body_z(quat: np.ndarray) -> np.ndarray:
    """(k, 4) attitudes (w, x, y, z; body->world) -> (k, 3) body z axes in world."""
    w, x, y, z = (quat[:, i] for i in range(4))
    return np.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), -1)


def triggers(values: np.ndarray, ball_age_s: np.ndarray | None, task: TaskConfig,
             cfg: SafetyConfig) -> list[str | None]:
    """The trigger (``SAFETY_TRIGGERS``) each of (k, 19) states (``lcp.STATE_SLICES`` layout) fires, or None;
    ``ball_age_s`` (k,): time since each state's last ball sample, s (None or NaN: unknown, not checked)."""
    v = np.asarray(values, np.float64)
    s = STATE_SLICES
    pos, quat, vel = v[:, s["pos"]], v[:, s["quat"]], v[:, s["vel"]]
    bz = _body_z(quat)
    acc = tilt_acceleration(bz, task.sim.quad.gravity) if cfg.ahead_tilt else None
    ahead = stopping_point(pos[:, :2], vel[:, :2], cfg, acc)
    racket_z = pos[:, 2] + task.sim.racket.offset * bz[:, 2]
    lo, hi = cfg.box_z
    cos_tilt = bz[:, 2] / np.maximum(np.linalg.norm(bz, axis=1), 1e-12)
    age = np.full(v.shape[0], np.nan) if ball_age_s is None else np.asarray(ball_age_s, np.float64)
    checks = (("box", (np.abs(pos[:, :2]) > cfg.box_xy).any(1) | (pos[:, 2] < lo) | (pos[:, 2] > hi)),
              ("tilt", cos_tilt < math.cos(math.radians(cfg.max_tilt_deg))),
              ("speed", np.linalg.norm(vel, axis=1) > cfg.max_speed),
              ("ball_below", v[:, s["ball_pos"]][:, 2] < racket_z - cfg.ball_below_m),
              ("ball_timeout", np.nan_to_num(age, nan=-math.inf) > cfg.ball_timeout_s),
              ("box_ahead", (np.abs(ahead) > max(cfg.ahead_xy, cfg.box_xy)).any(1)))
    out: list[str | None] = [None] * v.shape[0]
    for name, bad in reversed(checks):  # the first that holds names it
        for i in np.flatnonzero(bad):
            out[i] = name
    return out


def tilt_acceleration(body_z: np.ndarray, gravity: float) -> np.ndarray:
    """(k, 3) body z axes in world -> (k, 2) horizontal acceleration of a drone whose thrust carries its
    weight: g b_xy / b_z (g tan(tilt) toward the tilt), b_z floored at cos 80 deg."""
    bz = np.asarray(body_z, np.float64)
    return gravity * bz[:, :2] / np.maximum(bz[:, 2:3], math.cos(math.radians(80.0)))


def stopping_point(xy: np.ndarray, vxy: np.ndarray, cfg: SafetyConfig, axy: np.ndarray | None = None) -> np.ndarray:
    """(k, 2) horizontal positions, velocities and accelerations (default 0) -> (k, 2) where each axis stops:
    ``brake_delay_s`` d at the velocity and acceleration, then braking at ``brake_acc`` from v' = v + a d
    (the position itself where ``brake_acc`` is inf)."""
    if math.isinf(cfg.brake_acc):
        return np.asarray(xy, np.float64)
    vxy = np.asarray(vxy, np.float64)
    a = np.zeros_like(vxy) if axy is None else np.asarray(axy, np.float64)
    d = cfg.brake_delay_s
    v1 = vxy + a * d
    return np.asarray(xy, np.float64) + vxy * d + 0.5 * a * d * d + v1 * np.abs(v1) / (2.0 * cfg.brake_acc)


def setpoint(cfg: SafetyConfig, hold_xy: np.ndarray, since_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Set-points ``since_s`` (k,) s after the latch for hold points ``hold_xy`` (k, 2): position (k, 3),
    velocity (k, 3) and whether the descent reached ``land_z`` (k,) bool."""
    t_land = np.maximum(np.asarray(since_s, np.float64) - cfg.hold_s, 0.0)
    z = np.maximum(cfg.hold_z - cfg.land_speed * t_land, cfg.land_z)
    descending = (t_land > 0) & (z > cfg.land_z)
    pos = np.concatenate((np.asarray(hold_xy, np.float64), z[:, None]), 1)
    vel = np.zeros_like(pos)
    vel[:, 2] = np.where(descending, -cfg.land_speed, 0.0)
    return pos, vel, z <= cfg.land_z


def hold_command(values: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray, task: TaskConfig,
                 cfg: SafetyConfig) -> tuple[np.ndarray, np.ndarray]:
    """The PD position hold as CTBR: (k, 19) states, (k, 3) reference positions and velocities ->
    (k,) collective thrust N and (k, 3) body rates rad/s.

    a = kp (p_ref - p) + kd (v_ref - v) (vertical part clipped to ``max_vertical_acc``, horizontal norm to
    (g + a_z) tan ``max_hold_tilt_deg``) + g z; thrust = m a . b3 (b3 the body z axis, m the nominal mass);
    rates = ``attitude_gain`` * the rotation vector from b3 to a / |a|, in body axes, clipped to the task's
    ``rate_max``.
    """
    v = np.asarray(values, np.float64)
    s = STATE_SLICES
    pos, quat, vel = v[:, s["pos"]], v[:, s["quat"]], v[:, s["vel"]]
    g = task.sim.quad.gravity
    kp = np.array([cfg.kp_xy, cfg.kp_xy, cfg.kp_z])
    kd = np.array([cfg.kd_xy, cfg.kd_xy, cfg.kd_z])
    a = kp * (ref_pos - pos) + kd * (ref_vel - vel)
    a[:, 2] = np.clip(a[:, 2], -cfg.max_vertical_acc, cfg.max_vertical_acc) + g
    h = np.linalg.norm(a[:, :2], axis=1)
    h_max = a[:, 2] * math.tan(math.radians(cfg.max_hold_tilt_deg))
    a[:, :2] *= (np.minimum(h, h_max) / np.maximum(h, 1e-12))[:, None]
    b3 = _body_z(quat)
    thrust = np.clip(task.sim.quad.mass * (a * b3).sum(1), 0.0, task.thrust_max_acc * task.sim.quad.mass)
    want = a / np.linalg.norm(a, axis=1, keepdims=True)
    axis = np.cross(b3, want)
    sin, cos = np.linalg.norm(axis, axis=1), (b3 * want).sum(1)
    rot_world = axis * (np.arctan2(sin, cos) / np.maximum(sin, 1e-12))[:, None]
    w, x, y, z = (quat[:, i] for i in range(4))
    r = np.stack((np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)), -1),
                  np.stack((2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)), -1),
                  np.stack((2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)), -1)), -2)
    rot_body = np.einsum("kji,kj->ki", r, rot_world)  # R^T e: world -> body
    rates = np.clip(cfg.attitude_gain * rot_body, -task.rate_max, task.rate_max)
    return thrust, rates


class SafetyBank:
    """The fail-safe latch of N vehicles (module docstring); ``deploy.runtime.ControlBank`` owns one."""

    def __init__(self, cfg: SafetyConfig, task: TaskConfig, n: int) -> None:
        if cfg.enabled:
            cfg.check_task(task)
        self.cfg, self.task, self.n = cfg, task, n
        self.trigger: list[str | None] = [None] * n
        """Per vehicle the trigger that latched it, None while the policy flies."""
        self.latch_ns = np.zeros(n, dtype=np.int64)
        """(N,) receiver time of the latch, ns."""
        self.hold_xy = np.zeros((n, 2))
        """(N, 2) hold points' x, y, m."""
        self.cycles = np.zeros(n, dtype=np.int64)
        """(N,) cycles flown by the fail-safe controller."""

    @property
    def latched(self) -> np.ndarray:
        """(N,) bool: the vehicles the fail-safe flies."""
        return np.array([t is not None for t in self.trigger], dtype=bool)

    def clear(self, vehicles=None) -> None:
        """Release the latch of ``vehicles`` (default all): a new trial."""
        for i in range(self.n) if vehicles is None else np.asarray(vehicles, np.int64).tolist():
            self.trigger[i] = None
            self.cycles[i] = 0

    def check(self, vehicles: np.ndarray, now_ns: np.ndarray, values: np.ndarray,
              ball_age_s: np.ndarray | None) -> list[str | None]:
        """Latch the ``vehicles`` (k,) (not latched, on valid (k, 19) states) whose state fires a trigger;
        returns the new triggers (k,) (None where none fired)."""
        if not self.cfg.enabled or len(vehicles) == 0:
            return [None] * len(vehicles)
        fired = triggers(values, ball_age_s, self.task, self.cfg)
        xy = np.clip(np.asarray(values, np.float64)[:, STATE_SLICES["pos"]][:, :2], -self.cfg.box_xy, self.cfg.box_xy)
        for j, why in enumerate(fired):
            if why is not None:
                i = int(vehicles[j])
                self.trigger[i], self.latch_ns[i], self.hold_xy[i] = why, int(now_ns[j]), xy[j]
        return fired

    def phase(self, vehicle: int, now_ns: int, z: float) -> str:
        """What latched ``vehicle`` flies at ``now_ns`` with its drone at height ``z`` (``PHASES``)."""
        since = (now_ns - int(self.latch_ns[vehicle])) * 1e-9
        if since < self.cfg.hold_s:
            return "hold"
        _, _, down = setpoint(self.cfg, self.hold_xy[vehicle:vehicle + 1], np.array([since]))
        return "landed" if down[0] and z < self.cfg.land_z + self.cfg.idle_below_m else "land"

    def command(self, vehicles: np.ndarray, now_ns: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latched ``vehicles`` (k,) on valid (k, 19) states at ``now_ns`` (k,) -> (k,) thrust N, (k, 3) rates."""
        vehicles = np.asarray(vehicles, np.int64)
        since = (np.asarray(now_ns, np.int64) - self.latch_ns[vehicles]) * 1e-9
        ref_p, ref_v, down = setpoint(self.cfg, self.hold_xy[vehicles], since)
        v = np.asarray(values, np.float64)
        thrust, rates = hold_command(v, ref_p, ref_v, self.task, self.cfg)
        idle = down & (v[:, STATE_SLICES["pos"]][:, 2] < self.cfg.land_z + self.cfg.idle_below_m)
        thrust[idle], rates[idle] = 0.0, 0.0
        self.cycles[vehicles] += 1
        return thrust, rates
