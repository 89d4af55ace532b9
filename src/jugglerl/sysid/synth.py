"""Synthetic SysID logs from the project's simulator with known parameters and mocap artefacts.

Each log is a set of independent segments simulated as a batch (one env per segment) and laid out one
after another in time (``segment_s + gap_s`` apart). The simulator runs with control period
1 / rate_hz and ``substeps`` (10) physics sub-steps per sample (0.83 ms at 120 Hz, closer to continuous
time than the training default of 5 ms), so every control step gives one mocap sample. A position-hold
controller (PD on position, P on attitude, in CTBR commands) flies the drone from the true state.

Kinds (what a lab would record):

* ``hover``: the drone holds a set-point that moves +-5 cm every 1.5 s (k_f from the hover throttle).
* ``step``: level attitude, open-loop throttle steps +-delta around hover (motor time constant).
* ``drop``: the drone hovers, balls are released at rest above random racket points and caught
  (hidden) at the apex after the first bounce (restitution).
* ``throw``: balls thrown upward beside the hovering drone (drag coefficient).

Mocap artefacts: Gaussian position noise (``noise_m``, default 1 mm), attitude noise
(``quat_noise_rad``), and dropouts in bursts (``dropout`` fraction of samples, mean burst
``burst_len`` samples), per rigid body. The ball is hidden below ``hide_below_m`` (caught / out of view).
The throttle column is the exact command, thrust / (4 f_max), as a flight log records it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace

import numpy as np
import torch

from jugglerl.params import SimParams
from jugglerl.physics import sim as physics
from jugglerl.sysid.limits import (
    MAX_BURST_LEN,
    MAX_GAP_S,
    MAX_NOISE_M,
    MAX_QUAT_NOISE_RAD,
    MAX_SAMPLES,
    MAX_SEGMENT_S,
    MAX_SEGMENTS,
    MAX_SUBSTEPS,
    RATE_RANGE_HZ,
    in_range,
)
from jugglerl.sysid.log_format import BALL_POS, QUAD_POS, QUAD_QUAT, THROTTLE, Log, make_log

KINDS = ("hover", "step", "drop", "throw")
"""Log kinds :func:`synth_log` generates."""
DURATION_S = {"hover": 6.0, "step": 3.5, "drop": 1.0, "throw": 1.8}
"""Default length of one segment per kind, s."""


def segment_samples(kind: str, rate_hz: float, segment_s: float | None = None) -> int:
    """Samples in one segment of ``kind`` at ``rate_hz`` (``segment_s`` None: the kind's default length)."""
    duration = DURATION_S[kind] if segment_s is None else segment_s
    return int(round(duration * rate_hz))


@dataclass(frozen=True)
class SynthConfig:
    """What a synthetic log contains and how the mocap degrades it."""

    kind: str = "hover"
    """One of :data:`KINDS`."""
    segments: int = 8
    """Independent segments (drops, throws, step sequences or hover runs)."""
    seed: int = 0
    """Seed of the segment randomisation and the noise."""
    rate_hz: float = 120.0
    """Mocap (and log) sample rate, Hz."""
    noise_m: float = 0.001
    """Standard deviation of the mocap position noise per axis, m."""
    quat_noise_rad: float = 0.003
    """Standard deviation of the mocap attitude noise per axis, rad."""
    dropout: float = 0.02
    """Fraction of mocap samples lost (per body), in bursts."""
    burst_len: float = 3.0
    """Mean length of a dropout burst, samples."""
    segment_s: float | None = None
    """Length of a segment, s (None: per kind, hover 6, step 3.5, drop 1.0, throw 1.8)."""
    gap_s: float = 1.0
    """Time between the end of a segment and the start of the next, s."""
    hide_below_m: float = 0.3
    """Ball samples below this height are missing (caught, out of view), m."""
    step_delta: tuple[float, float] = (0.15, 0.3)
    """Range of the relative throttle step size for ``step`` logs."""
    drop_height: tuple[float, float] = (0.4, 0.8)
    """Release height range of ``drop`` balls above the racket, m."""
    substeps: int = 10
    """Physics sub-steps per sample (10 at 120 Hz: dt = 0.83 ms)."""
    catch: bool = True
    """``drop``: hide the ball from the apex after its first bounce (False: it keeps bouncing)."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"SynthConfig.kind must be one of {', '.join(KINDS)} (got {self.kind!r})")
        for name, hi in (("segments", MAX_SEGMENTS), ("substeps", MAX_SUBSTEPS)):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Integral) and 1 <= value <= hi):
                raise ValueError(f"SynthConfig.{name} must be an integer in [1, {hi}] (got {value!r})")
        if not (isinstance(self.seed, numbers.Integral) and self.seed >= 0):
            raise ValueError(f"SynthConfig.seed must be an integer >= 0 (got {self.seed!r})")
        in_range("SynthConfig.rate_hz", self.rate_hz, *RATE_RANGE_HZ, "Hz")
        in_range("SynthConfig.noise_m", self.noise_m, 0.0, MAX_NOISE_M, "m")
        in_range("SynthConfig.quat_noise_rad", self.quat_noise_rad, 0.0, MAX_QUAT_NOISE_RAD, "rad")
        in_range("SynthConfig.burst_len", self.burst_len, 1.0, MAX_BURST_LEN, "samples")
        in_range("SynthConfig.gap_s", self.gap_s, 0.0, MAX_GAP_S, "s")
        in_range("SynthConfig.hide_below_m", self.hide_below_m, -100.0, 100.0, "m")
        if not 0 <= self.dropout < 0.5:
            raise ValueError(f"SynthConfig.dropout must be in [0, 0.5) (got {self.dropout})")
        if self.segment_s is not None:
            in_range("SynthConfig.segment_s", self.segment_s, 0.0, MAX_SEGMENT_S, "s")
            if self.segment_s <= 0:
                raise ValueError(f"SynthConfig.segment_s must be > 0 (got {self.segment_s})")
        for name, hi in (("step_delta", 1.0), ("drop_height", 10.0)):
            lo_v, hi_v = getattr(self, name)
            if not (math.isfinite(lo_v) and math.isfinite(hi_v) and 0 < lo_v <= hi_v <= hi):
                raise ValueError(f"SynthConfig.{name} must be (lo, hi) with 0 < lo <= hi <= {hi:g} "
                                 f"(got {getattr(self, name)})")
        if self.steps < 1:
            raise ValueError(f"SynthConfig: a segment of {self.duration:g} s at {self.rate_hz:g} Hz holds no sample")
        if self.samples > MAX_SAMPLES:
            raise ValueError(f"SynthConfig: {self.segments} segments x {self.steps} samples = {self.samples} "
                             f"samples; a log holds at most {MAX_SAMPLES}")

    @property
    def duration(self) -> float:
        """Length of one segment, s."""
        return self.segment_s if self.segment_s is not None else DURATION_S[self.kind]

    @property
    def steps(self) -> int:
        """Samples (control steps) per segment."""
        return segment_samples(self.kind, self.rate_hz, self.segment_s)

    @property
    def samples(self) -> int:
        """Rows of the log: segments x samples per segment."""
        return self.segments * self.steps


def sample_params(params: SimParams, rate_hz: float, substeps: int = 10) -> SimParams:
    """``params`` with one control step per sample and ``substeps`` physics sub-steps per sample."""
    return replace(params, control_dt=1.0 / rate_hz, dt=1.0 / (substeps * rate_hz))


def hold_command(state, target: torch.Tensor, params: SimParams, thrust: torch.Tensor | None = None) -> torch.Tensor:
    """(N, 4) CTBR command holding ``target`` (N, 3) level with zero yaw; ``thrust`` (N,) overrides
    the collective thrust (N) and then only the attitude is held."""
    m, g = params.quad.mass, params.quad.gravity
    acc = 6.0 * (target - state.pos) - 4.0 * state.vel
    acc[:, :2] = acc[:, :2].clamp(-3.0, 3.0)
    f = m * (acc + torch.tensor([0.0, 0.0, g], dtype=acc.dtype))
    if thrust is not None:  # attitude hold only: keep the thrust axis vertical
        f = torch.zeros_like(f)
        f[:, 2] = 1.0
    w, x, y, z = state.quat.unbind(1)
    rot_z = torch.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), 1)  # body z, world
    z_des = f / f.norm(dim=1, keepdim=True)
    err_w = torch.cross(rot_z, z_des, dim=1)  # rotation axis * sin(angle), world
    # to body frame: R^T v
    r0 = torch.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), 1)
    r1 = torch.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), 1)
    err_b = torch.stack(((r0 * err_w).sum(1), (r1 * err_w).sum(1), (rot_z * err_w).sum(1)), 1)
    yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    rates = 10.0 * err_b
    rates[:, 2] = -3.0 * yaw
    collective = (f * rot_z).sum(1) if thrust is None else thrust
    return torch.cat((collective.unsqueeze(1), rates), 1)


def _dropout_mask(rng: np.random.Generator, n: int, fraction: float, burst: float) -> np.ndarray:
    """(n,) bool, True where a sample is lost; bursts of mean length ``burst``."""
    if fraction <= 0:
        return np.zeros(n, dtype=bool)
    lost = np.zeros(n, dtype=bool)
    starts = np.flatnonzero(rng.random(n) < fraction / burst)
    lengths = rng.geometric(1.0 / burst, size=starts.size)
    for s, k in zip(starts, lengths, strict=True):
        lost[s:s + k] = True
    return lost


def _noisy_quat(rng: np.random.Generator, q: np.ndarray, sigma: float) -> np.ndarray:
    """(T, 4) quaternions rotated by small random body rotations of std ``sigma`` rad per axis."""
    if sigma <= 0:
        return q
    half = 0.5 * rng.normal(0.0, sigma, size=(len(q), 3))
    dq = np.concatenate((np.ones((len(q), 1)), half), axis=1)
    dq /= np.linalg.norm(dq, axis=1, keepdims=True)
    w1, x1, y1, z1 = q.T
    w2, x2, y2, z2 = dq.T
    out = np.stack((w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                    w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2), axis=1)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _initial(cfg: SynthConfig, params: SimParams, rng: np.random.Generator) -> tuple:
    """Per-segment initial drone/ball positions and ball velocities, (N, 3) each."""
    n = cfg.segments
    pos = np.zeros((n, 3))
    pos[:, 2] = 1.0
    ball = pos.copy()
    ball_vel = np.zeros((n, 3))
    if cfg.kind == "drop":
        r = rng.uniform(0.0, 0.95 * params.racket.outer_radius, n)
        th = rng.uniform(0.0, 2 * math.pi, n)
        h = rng.uniform(*cfg.drop_height, n)
        ball = pos + np.stack((r * np.cos(th), r * np.sin(th), params.racket.offset + params.ball.radius + h), 1)
    elif cfg.kind == "throw":
        ball = np.stack((rng.uniform(0.8, 1.2, n), rng.uniform(-0.2, 0.2, n), np.full(n, 1.0)), 1)
        ball_vel = np.stack((rng.uniform(0.0, 1.0, n), rng.uniform(-1.0, 1.0, n), rng.uniform(4.0, 7.0, n)), 1)
    else:  # the ball rests far away, out of the way
        ball = pos + np.array([3.0, 0.0, 0.0])
    return pos, ball, ball_vel


def _throttle_schedule(cfg: SynthConfig, params: SimParams, rng: np.random.Generator, steps: int) -> np.ndarray:
    """(steps, N) open-loop throttle of ``step`` logs: hover, then +d, -d, +d pulses (zero net velocity)."""
    quad = params.quad
    hover = quad.mass * quad.gravity / (4.0 * quad.k_f * quad.omega_max**2)
    u = np.full((steps, cfg.segments), hover)
    dt = 1.0 / cfg.rate_hz
    t = np.arange(steps) * dt
    for i in range(cfg.segments):
        start = 0.5 + rng.uniform(0.0, 0.1)
        while start + 1.5 < cfg.duration:
            d = rng.uniform(*cfg.step_delta) * hover * rng.choice((-1.0, 1.0))
            tau = rng.uniform(0.2, 0.3)
            for a, b, s in ((0.0, tau, 1.0), (tau, 3 * tau, -1.0), (3 * tau, 4 * tau, 1.0)):
                u[(t >= start + a) & (t < start + b), i] = hover + s * d
            start += 4 * tau + rng.uniform(0.4, 0.6)
    return u


def synth_log(params: SimParams, cfg: SynthConfig) -> Log:
    """Simulate ``cfg.segments`` segments of ``cfg.kind`` with ``params`` and return the noisy log."""
    rng = np.random.default_rng(cfg.seed)
    sp = sample_params(params, cfg.rate_hz, cfg.substeps)
    steps = cfg.steps
    pos0, ball0, vel0 = _initial(cfg, params, rng)
    f64 = torch.float64
    state = physics.reset(sp, torch.tensor(pos0, dtype=f64), torch.tensor(ball0, dtype=f64),
                          torch.tensor(vel0, dtype=f64))
    target = torch.tensor(pos0, dtype=f64)
    u_open = _throttle_schedule(cfg, params, rng, steps) if cfg.kind == "step" else None
    f_max4 = 4.0 * params.quad.k_f * params.quad.omega_max**2
    n = cfg.segments
    quad_p = np.empty((steps, n, 3))
    quad_q = np.empty((steps, n, 4))
    ball_p = np.empty((steps, n, 3))
    throttle = np.empty((steps, n))
    caught = np.zeros((steps, n), dtype=bool)
    bounced = torch.zeros(n, dtype=torch.bool)
    held = torch.zeros(n, dtype=torch.bool)
    for k in range(steps):
        time_k = k / cfg.rate_hz
        if cfg.kind == "hover":
            offset = 0.05 * (1.0 if int(time_k / 1.5) % 2 else -1.0)
            target = torch.tensor(pos0, dtype=f64) + torch.tensor([0.0, 0.0, offset], dtype=f64)
        thrust = None if u_open is None else torch.tensor(u_open[k] * f_max4, dtype=f64)
        cmd = hold_command(state, target, sp, thrust)
        cmd[:, 0] = cmd[:, 0].clamp(0.0, f_max4)
        quad_p[k], quad_q[k], ball_p[k] = state.pos.numpy(), state.quat.numpy(), state.ball_pos.numpy()
        throttle[k] = (cmd[:, 0] / f_max4).numpy()
        held |= bounced & (state.ball_vel[:, 2] <= 0)  # drop tests: caught at the apex after a bounce
        caught[k] = held.numpy()
        state, events = physics.step(state, cmd, sp)
        bounced |= events.contact.any(1)

    period = cfg.duration + cfg.gap_s
    t = (np.arange(steps)[:, None] / cfg.rate_hz + period * np.arange(n)[None, :]).T.reshape(-1)
    flat = {name: arr.transpose(1, 0, *range(2, arr.ndim)).reshape(n * steps, -1)
            for name, arr in (("qp", quad_p), ("qq", quad_q), ("bp", ball_p), ("u", throttle[..., None]),
                              ("c", caught[..., None]))}
    total = n * steps
    qp = flat["qp"] + rng.normal(0.0, cfg.noise_m, (total, 3))
    qq = _noisy_quat(rng, flat["qq"], cfg.quat_noise_rad)
    bp = flat["bp"] + rng.normal(0.0, cfg.noise_m, (total, 3))
    quad_lost = _dropout_mask(rng, total, cfg.dropout, cfg.burst_len)
    ball_lost = _dropout_mask(rng, total, cfg.dropout, cfg.burst_len) | (flat["bp"][:, 2] < cfg.hide_below_m)
    if cfg.kind == "drop" and cfg.catch:
        ball_lost |= flat["c"][:, 0]
    qp[quad_lost] = np.nan
    qq[quad_lost] = np.nan
    bp[ball_lost] = np.nan
    cols = {name: qp[:, i] for i, name in enumerate(QUAD_POS)}
    cols.update({name: qq[:, i] for i, name in enumerate(QUAD_QUAT)})
    if cfg.kind in ("drop", "throw"):
        cols.update({name: bp[:, i] for i, name in enumerate(BALL_POS)})
    cols[THROTTLE] = flat["u"][:, 0]
    q, b, r = params.quad, params.ball, params.racket
    comments = (f"jugglerl sysid synth: kind={cfg.kind} segments={n} seed={cfg.seed} rate={cfg.rate_hz:g} Hz "
                f"noise={cfg.noise_m:g} m dropout={cfg.dropout:g}",
                f"true parameters: mass={q.mass:g} k_f={q.k_f:g} omega_max={q.omega_max:g} "
                f"T_m={q.motor_time_constant:g} C_d={b.drag_coefficient:g} e_sweet={r.e_sweet:g} "
                f"e_outer={r.e_outer:g} sweet_radius={r.sweet_radius:g} outer_radius={r.outer_radius:g}")
    return make_log(t, cols, f"synth:{cfg.kind}", comments)
