"""Thrust coefficient k_f from hover throttle (the paper's method) and motor time constant T_m from steps.

**k_f** (paper §IV-B): the throttle u is the collective command as a fraction of the maximum thrust
4 f_max, so in flight m (g + a_z) = 4 f_max u R_33 (R_33: cosine of the tilt). Averaged over a hover
segment of length T the vertical acceleration is a_z = (v_end - v_start) / T (velocities from local
quadratic fits at the segment ends), which is ~0 in a steady hover, so

    f_max = m sum_s T_s (g + a_s) / (4 sum_s T_s mean_s(u R_33)),   k_f = f_max / omega_max^2.

**T_m**: rotor speeds follow Omega' = (Omega_cmd - Omega) / T_m with Omega_cmd = omega_max sqrt(u)
(thrust proportional to u in steady state). Around every throttle step the height is modelled as
z = z0 + v0 tau + c Phi(tau; T_m) + b tau^2, where Phi is the double time integral of
(Omega / omega_max)^2 R_33; z0, v0 (per window), c (thrust per mass, 4 f_max / m) and b (-g/2, shared)
are linear and solved by least squares, and T_m minimises the total residual (log grid, then golden-section search).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jugglerl.sysid.fitting import polyfit_at, quat_to_matrix, segments
from jugglerl.sysid.limits import MASS_RANGE_KG, OMEGA_MAX_RANGE_RAD_S, in_range
from jugglerl.sysid.log_format import QUAD_QUAT, THROTTLE, Log

MAX_GAP_S = 0.2
"""A gap longer than this in the log starts a new segment, s."""


@dataclass(frozen=True)
class MotorConfig:
    """Step detection and search range of :func:`fit_motor_time_constant`."""

    min_rel_step: float = 0.05
    """Smallest throttle change counted as a step, relative to the throttle before it."""
    pre_s: float = 0.2
    """Height track fitted before each step (at most; stops at the previous step), s."""
    post_s: float = 0.3
    """Height track fitted after each step (at most; stops at the next step), s."""
    bounds: tuple[float, float] = (0.002, 0.2)
    """Search range of T_m, s."""

    def __post_init__(self) -> None:
        for name in ("min_rel_step", "pre_s", "post_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MotorConfig.{name} must be > 0 (got {getattr(self, name)})")
        if not 0 < self.bounds[0] < self.bounds[1]:
            raise ValueError(f"MotorConfig.bounds must be (lo, hi) with 0 < lo < hi (got {self.bounds})")


@dataclass(frozen=True)
class ThrustFit:
    """Result of :func:`fit_thrust`."""

    k_f: float
    """Thrust coefficient, N/(rad/s)^2."""
    f_max: float
    """Maximum thrust of one rotor, N."""
    hover_throttle: float
    """Throttle that carries the weight level (m g / (4 f_max))."""
    duration_s: float
    """Hover data used, s."""
    segments: int
    """Hover segments used."""


@dataclass(frozen=True)
class MotorFit:
    """Result of :func:`fit_motor_time_constant`."""

    time_constant: float
    """Motor (rotor-speed) time constant T_m, s."""
    steps: int
    """Throttle steps used."""
    rms_m: float
    """RMS height residual of the fit, m."""


def _forward_fill(x: np.ndarray) -> np.ndarray:
    """Hold the last sample over NaN cells (leading NaNs take the first sample)."""
    ok = np.isfinite(x)
    if not ok.any():
        return x
    idx = np.where(ok, np.arange(x.size), 0)
    np.maximum.accumulate(idx, out=idx)
    out = x[idx]
    out[: int(ok.argmax())] = x[int(ok.argmax())]
    return out


def _tilt_cos(log: Log) -> np.ndarray:
    """(T,) R_33 of the drone attitude, interpolated over attitude dropouts."""
    ok = log.valid(*QUAD_QUAT)
    r33 = quat_to_matrix(log.get(*QUAD_QUAT)[ok])[:, 2, 2]
    return np.interp(log.t, log.t[ok], r33)


def _check_mass(mass: float, omega_max: float, gravity: float) -> None:
    in_range("sysid thrust: mass", mass, *MASS_RANGE_KG, "kg")
    in_range("sysid thrust: omega_max", omega_max, *OMEGA_MAX_RANGE_RAD_S, "rad/s")
    if not (math.isfinite(gravity) and gravity > 0):
        raise ValueError(f"sysid thrust: gravity must be > 0 (got {gravity!r})")


def fit_thrust(log: Log, mass: float, omega_max: float, gravity: float = 9.81,
               min_duration_s: float = 2.0, end_window_s: float = 0.3) -> ThrustFit:
    """k_f from a hover log (columns t, throttle, quad_z, quad quaternion) and the measured mass (kg)."""
    log.require("thrust")
    _check_mass(mass, omega_max, gravity)
    u = _forward_fill(log.columns[THROTTLE])
    r33 = _tilt_cos(log)
    z = log.columns["quad_z"]
    ok = np.isfinite(z)
    num = den = total = 0.0
    used = 0
    for a, b in segments(log.t[ok], MAX_GAP_S):
        ts, zs = log.t[ok][a:b], z[ok][a:b]
        t0, t1 = ts[0], ts[-1]
        span = t1 - t0
        if span < 4 * end_window_s:
            continue
        head, tail = ts <= t0 + end_window_s, ts >= t1 - end_window_s
        v0 = polyfit_at(ts[head], zs[head], t0, 2)[1]
        v1 = polyfit_at(ts[tail], zs[tail], t1, 2)[1]
        rows = (log.t >= t0) & (log.t <= t1)
        num += span * (gravity + (v1 - v0) / span)
        den += span * float(np.mean(u[rows] * r33[rows]))
        total += span
        used += 1
    if total < min_duration_s:
        raise ValueError(f"log {log.source}: only {total:.2f} s of continuous hover data (need >= "
                         f"{min_duration_s:g} s in segments of >= {4 * end_window_s:g} s without gaps > "
                         f"{MAX_GAP_S:g} s)")
    f_max = mass * num / (4.0 * den)
    return ThrustFit(k_f=f_max / omega_max**2, f_max=f_max, hover_throttle=mass * gravity / (4.0 * f_max),
                     duration_s=total, segments=used)


def _step_windows(log: Log, u: np.ndarray, min_rel_step: float, pre_s: float, post_s: float) -> list:
    """(t_lo, t_step, t_hi) of every throttle step with a quiet window around it."""
    du = np.abs(np.diff(u))
    steps = np.flatnonzero(du > min_rel_step * np.maximum(np.abs(u[:-1]), 1e-6)) + 1
    t = log.t
    out = []
    gaps = np.flatnonzero(np.diff(t) > MAX_GAP_S)
    for j, i in enumerate(steps):
        ts = t[i]
        lo = max(ts - pre_s, t[steps[j - 1]] if j > 0 else -np.inf)
        hi = min(ts + post_s, t[steps[j + 1]] - 1e-9 if j + 1 < len(steps) else np.inf)
        # stay inside one segment
        before = gaps[gaps < i]
        after = gaps[gaps >= i]
        if before.size:
            lo = max(lo, t[before[-1] + 1])
        if after.size:
            hi = min(hi, t[after[0]])
        if ts - lo >= 0.04 and hi - ts >= 0.08:
            out.append((lo, ts, hi))
    return out


def _thrust_profile(t: np.ndarray, u: np.ndarray, r33: np.ndarray, tm: float, sub: int = 8):
    """Fine grid (F,) and normalised vertical thrust (Omega/omega_max)^2 R_33 on it, per segment,
    with the rotor lag integrated exactly under a zero-order hold of the throttle."""
    grids, phis = [], []
    for a, b in segments(t, MAX_GAP_S):
        ts, us = t[a:b], np.clip(u[a:b], 0.0, None)
        frac = np.arange(sub) / sub
        grid = (ts[:-1, None] + np.diff(ts)[:, None] * frac[None, :]).reshape(-1)
        grid = np.append(grid, ts[-1])
        seg = np.searchsorted(ts, grid, side="right") - 1
        cmd = np.sqrt(us[np.clip(seg, 0, len(ts) - 1)])
        w = np.empty_like(grid)
        w[0] = cmd[0]
        decay = np.exp(-np.diff(grid) / tm)
        for k in range(1, grid.size):
            w[k] = cmd[k - 1] + (w[k - 1] - cmd[k - 1]) * decay[k - 1]
        grids.append(grid)
        phis.append(w * w * np.interp(grid, ts, r33[a:b]))
    return np.concatenate(grids), np.concatenate(phis)


def _residual(grid: np.ndarray, phi: np.ndarray, t: np.ndarray, z: np.ndarray, windows: list) -> tuple[float, int]:
    """Sum of squared height residuals over all step windows: z0, v0 per window; thrust per mass c and
    the constant acceleration b (gravity) shared, all solved by linear least squares."""
    blocks, rhs = [], []
    nw = len(windows)
    for j, (lo, _, hi) in enumerate(windows):
        g = (grid >= lo) & (grid <= hi)
        gt, gp = grid[g], phi[g]
        vel = np.concatenate(([0.0], np.cumsum(0.5 * (gp[1:] + gp[:-1]) * np.diff(gt))))
        dbl = np.concatenate(([0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(gt))))
        s = (t >= lo) & (t <= hi)
        tau = t[s] - lo
        a = np.zeros((tau.size, 2 * nw + 2))
        a[:, 2 * j] = 1.0
        a[:, 2 * j + 1] = tau
        a[:, -2] = np.interp(t[s], gt, dbl)
        a[:, -1] = tau * tau
        blocks.append(a)
        rhs.append(z[s])
    a, y = np.concatenate(blocks), np.concatenate(rhs)
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    r = y - a @ coef
    return float(r @ r), int(y.size)


def fit_motor_time_constant(log: Log, cfg: MotorConfig | None = None) -> MotorFit:
    """T_m from a throttle-step log (columns t, throttle, quad_z, quad quaternion)."""
    cfg = cfg or MotorConfig()
    min_rel_step, bounds = cfg.min_rel_step, cfg.bounds
    log.require("thrust")
    u = _forward_fill(log.columns[THROTTLE])
    r33 = _tilt_cos(log)
    z = log.columns["quad_z"]
    ok = np.isfinite(z)
    windows = _step_windows(log, u, min_rel_step, cfg.pre_s, cfg.post_s)
    if not windows:
        raise ValueError(f"log {log.source}: no throttle steps found (need throttle changes of > "
                         f"{100 * min_rel_step:g} % with >= 0.04 s before and 0.08 s after them)")

    def cost(tm: float) -> tuple[float, int]:
        grid, phi = _thrust_profile(log.t, u, r33, tm)
        return _residual(grid, phi, log.t[ok], z[ok], windows)

    lo, hi = math.log(bounds[0]), math.log(bounds[1])
    grid = np.linspace(lo, hi, 25)
    costs = [cost(math.exp(x))[0] for x in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - phi * (b - a), a + phi * (b - a)
    fc, fd = cost(math.exp(c))[0], cost(math.exp(d))[0]
    for _ in range(30):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - phi * (b - a)
            fc = cost(math.exp(c))[0]
        else:
            a, c, fc = c, d, fd
            d = a + phi * (b - a)
            fd = cost(math.exp(d))[0]
    tm = math.exp(0.5 * (a + b))
    sse, n = cost(tm)
    return MotorFit(time_constant=tm, steps=len(windows), rms_m=math.sqrt(sse / max(n, 1)))
