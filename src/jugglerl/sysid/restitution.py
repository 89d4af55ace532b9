"""Racket restitution from drop tests: bounces, e per bounce, sweet-spot radius and the two zones.

Input: a log with the ball marker track and the drone pose while balls are dropped on the hovering
racket (paper §IV-B, Fig. 4). The racket centre is the drone position plus ``racket.offset`` along
body z, its normal is body z.

1. **Bounces**: local minima of the ball's height above the racket plane that lie within a ball
   radius + 3 cm of it, over the racket, with the ball rising >= 1 cm on both sides.
2. **Per bounce**: the ball track before and after (up to ``window_s``, stopping at neighbouring
   bounces and gaps; the lowest sample is left out because the impact lies on either side of it) is
   fitted with the drag model (C_d from the parameter file). The impact time is where the two fitted
   flights meet along the normal; the velocities are evaluated there. The racket's contact-point
   velocity before impact comes from quadratic/linear fits of its pose. The drone recoils from the
   impact (a 47 g ball kicks a 1.09 kg drone by ~0.2 m/s), which 120 Hz mocap cannot resolve
   right after the impact, so the rebound uses momentum conservation with the measured masses and
   inertia: the ball's normal velocity change is dv = -(1 + e) u_n / (m_ball k) with the effective
   inverse mass k = 1/m_ball + 1/m + y^2/J_x + x^2/J_y at the contact point (x, y), hence
   e = -dv m_ball k / u_n - 1, with u_n the relative normal velocity before impact. That is the
   intrinsic coefficient; with the default ``restitution_meaning='drop_test'`` (the paper's meaning)
   the fit reports e = -dv / u_n - 1, the speed ratio a drop test on the hovering drone measures.
3. **Zones**: the step model e(r) = e_sweet for r <= R, e_outer beyond, fitted by least squares over
   every split of the bounces sorted by contact radius; R is the midpoint of the split.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jugglerl.params import SimParams
from jugglerl.sysid.fitting import fit_flight, flight_at, polyfit_at, quat_to_matrix, rotation_log
from jugglerl.sysid.limits import MAX_MIN_BOUNCES
from jugglerl.sysid.log_format import BALL_POS, QUAD_POS, QUAD_QUAT, Log

MAX_GAP_S = 0.1
"""A ball-track gap longer than this ends a bounce's flight window, s."""


@dataclass(frozen=True)
class RestitutionConfig:
    """Bounce detection windows and quality gates of :func:`fit_restitution`."""

    window_s: float = 0.25
    """Longest ball flight fitted on each side of a bounce, s."""
    min_bounces: int = 10
    """Fewest usable bounces to accept the log."""
    min_per_zone: int = 3
    """Fewest bounces in each restitution zone."""
    min_speed: float = 1.0
    """Slowest accepted approach speed along the racket normal, m/s."""
    racket_window_s: float = 0.3
    """Racket track fitted before the impact (its velocity and rotation rate), s."""
    settle_s: float = 0.8
    """Bounces this soon after the previous impact are rejected (the drone still recovers), s."""

    def __post_init__(self) -> None:
        for name in ("window_s", "min_speed", "racket_window_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RestitutionConfig.{name} must be > 0 (got {getattr(self, name)})")
        if self.settle_s < 0:
            raise ValueError(f"RestitutionConfig.settle_s must be >= 0 (got {self.settle_s})")
        if self.min_per_zone < 1 or not 2 * self.min_per_zone <= self.min_bounces <= MAX_MIN_BOUNCES:
            raise ValueError(f"RestitutionConfig.min_bounces must be in [2 * min_per_zone, {MAX_MIN_BOUNCES}] with "
                             f"min_per_zone >= 1 (got {self.min_bounces}, {self.min_per_zone})")


@dataclass(frozen=True)
class Bounce:
    """One detected impact."""

    t: float
    """Impact time, s."""
    x: float
    """Contact point on the racket, body x from the racket centre, m."""
    y: float
    """Contact point on the racket, body y from the racket centre, m."""
    e: float
    """Restitution of this bounce."""
    speed_in: float
    """Approach speed along the normal, m/s."""

    @property
    def radius(self) -> float:
        """Distance of the contact point from the racket centre, m."""
        return math.hypot(self.x, self.y)


@dataclass(frozen=True)
class RestitutionFit:
    """Result of :func:`fit_restitution`."""

    sweet_radius: float
    """Fitted sweet-spot radius, m."""
    e_sweet: float
    """Mean restitution inside the sweet spot."""
    e_outer: float
    """Mean restitution outside it."""
    e_sweet_std: float
    """Standard error of e_sweet."""
    e_outer_std: float
    """Standard error of e_outer."""
    n_sweet: int
    """Bounces inside the sweet spot."""
    n_outer: int
    """Bounces outside it."""
    bounces: tuple[Bounce, ...]
    """Every bounce used."""
    rejected: int
    """Candidate bounces rejected (short windows, bad fits, implausible e)."""
    outside: int
    """Bounce-like minima beyond racket.outer_radius + 2 cm, ignored (is the racket radius right?)."""


def _racket_track(log: Log, offset: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (R,), racket centres (R, 3) and rotations (R, 3, 3) at rows with a drone pose."""
    ok = log.valid(*QUAD_POS, *QUAD_QUAT)
    rot = quat_to_matrix(log.get(*QUAD_QUAT)[ok])
    centre = log.get(*QUAD_POS)[ok] + offset * rot[:, :, 2]
    return log.t[ok], centre, rot


def _interp_rows(t: np.ndarray, tr: np.ndarray, values: np.ndarray) -> np.ndarray:
    flat = values.reshape(len(tr), -1)
    out = np.stack([np.interp(t, tr, flat[:, j]) for j in range(flat.shape[1])], 1)
    return out.reshape((len(t), *values.shape[1:]))


def find_bounces(t: np.ndarray, height: np.ndarray, lateral: np.ndarray, ball_radius: float,
                 outer_radius: float) -> np.ndarray:
    """Indices of bounce candidates: local minima of ``height`` (T,) (ball centre above the racket
    plane) within ball_radius + 3 cm, ``lateral`` (T,) distance from the racket axis within
    ``outer_radius``, with the ball >= 1 cm higher within 0.1 s on both sides."""
    out: list[int] = []
    near = np.flatnonzero((height < ball_radius + 0.03) & (lateral < outer_radius))
    for i in near:
        lo, hi = max(i - 3, 0), min(i + 4, t.size)
        if height[i] > height[lo:hi].min() or (out and i - out[-1] <= 3):
            continue
        before = (t >= t[i] - 0.1) & (t < t[i])
        after = (t > t[i]) & (t <= t[i] + 0.1)
        if before.any() and after.any() and height[before].max() > height[i] + 0.01 \
                and height[after].max() > height[i] + 0.01:
            out.append(i)
    return np.array(out, dtype=int)


def _window(t: np.ndarray, i: int, lo_idx: int, hi_idx: int, window_s: float, side: int) -> np.ndarray:
    """Sample indices on one side (-1 before, +1 after) of bounce sample i, stopping at gaps."""
    idx = []
    j = i + side
    while lo_idx <= j < hi_idx and abs(t[j] - t[i]) <= window_s:
        prev = j - side
        if prev != i and abs(t[j] - t[prev]) > MAX_GAP_S:
            break
        idx.append(j)
        j += side
    return np.array(sorted(idx), dtype=int)


def fit_zones(radius: np.ndarray, e: np.ndarray, min_per_zone: int = 3) -> tuple[float, float, float, int]:
    """Least-squares step e(r): (sweet_radius, e_sweet, e_outer, bounces inside) over all splits."""
    order = np.argsort(radius)
    r, v = radius[order], e[order]
    n = r.size
    if n < 2 * min_per_zone:
        raise ValueError(f"need >= {2 * min_per_zone} bounces to fit the two restitution zones (got {n})")
    c1, c2 = np.cumsum(v), np.cumsum(v * v)
    best = None
    for s in range(min_per_zone, n - min_per_zone + 1):
        if r[s - 1] == r[s]:
            continue
        m_in, m_out = c1[s - 1] / s, (c1[-1] - c1[s - 1]) / (n - s)
        sse = (c2[s - 1] - s * m_in**2) + (c2[-1] - c2[s - 1] - (n - s) * m_out**2)
        if best is None or sse < best[0]:
            best = (sse, s, m_in, m_out)
    if best is None:
        raise ValueError("cannot split the bounces into two zones (all at the same radius)")
    _, s, m_in, m_out = best
    return 0.5 * (r[s - 1] + r[s]), float(m_in), float(m_out), int(s)


def fit_restitution(log: Log, params: SimParams, cfg: RestitutionConfig | None = None) -> RestitutionFit:
    """Bounces, per-bounce restitution and the two-zone fit from a drop-test log (see module docstring).

    ``params`` supplies the racket offset and outer radius, the ball radius/mass/drag, the drone mass
    and inertia and gravity (the measured values: pass the calibrated parameter file). ``cfg`` sets the
    windows and quality gates (see :class:`RestitutionConfig`).
    """
    cfg = cfg or RestitutionConfig()
    log.require("restitution")
    ball, racket = params.ball, params.racket
    k_drag = ball.drag_k if params.ball_drag else 0.0
    ok = log.valid(*BALL_POS)
    t, p = log.t[ok], log.get(*BALL_POS)[ok]
    tr, centre, rot = _racket_track(log, racket.offset)
    if tr.size < 2 or t.size < 2:
        raise ValueError(f"log {log.source}: too few ball or drone pose samples")
    inside = (t >= tr[0]) & (t <= tr[-1])
    t, p = t[inside], p[inside]
    c_b = _interp_rows(t, tr, centre)
    n_b = _interp_rows(t, tr, rot[:, :, 2])
    n_b /= np.linalg.norm(n_b, axis=1, keepdims=True)
    rel = p - c_b
    height = np.sum(rel * n_b, axis=1)
    lateral = np.linalg.norm(rel - height[:, None] * n_b, axis=1)
    cand = find_bounces(t, height, lateral, ball.radius, racket.outer_radius + 0.02)
    outside = len(find_bounces(t, height, lateral, ball.radius, np.inf)) - len(cand)
    bounces: list[Bounce] = []
    rejected = 0
    for j, i in enumerate(cand):
        lo_idx = cand[j - 1] + 2 if j > 0 else 0
        hi_idx = cand[j + 1] - 1 if j + 1 < len(cand) else t.size
        pre = _window(t, i, lo_idx, hi_idx, cfg.window_s, -1)
        post = _window(t, i, lo_idx, hi_idx, cfg.window_s, +1)
        t_prev = t[cand[j - 1]] if j > 0 else -math.inf
        b = None
        if min(pre.size, post.size) >= 6:
            b = _bounce(t, p, pre, post, i, tr, centre, rot, params, k_drag, t_prev + cfg.settle_s,
                        cfg.min_speed, cfg.racket_window_s)
        if b is None:
            rejected += 1
        else:
            bounces.append(b)
    if len(bounces) < cfg.min_bounces:
        hint = f"; {outside} more beyond the racket radius + 2 cm: check racket.outer_radius" if outside else ""
        raise ValueError(f"log {log.source}: found {len(bounces)} usable bounces ({rejected} rejected{hint}), "
                         f"need >= {cfg.min_bounces}: drop more balls on the hovering racket (see docs/sysid.md)")
    radius = np.array([b.radius for b in bounces])
    e = np.array([b.e for b in bounces])
    sweet, e_s, e_o, n_in = fit_zones(radius, e, cfg.min_per_zone)
    inner = radius <= sweet
    std = [float(np.std(e[m], ddof=1) / math.sqrt(m.sum())) for m in (inner, ~inner)]
    return RestitutionFit(sweet_radius=float(sweet), e_sweet=e_s, e_outer=e_o, e_sweet_std=std[0],
                          e_outer_std=std[1], n_sweet=n_in, n_outer=len(bounces) - n_in,
                          bounces=tuple(bounces), rejected=rejected, outside=outside)


def _bounce(t, p, pre, post, i, tr, centre, rot, params: SimParams, k_drag: float, t_settled: float,
            min_speed: float, racket_window_s: float) -> Bounce | None:
    """Restitution of one bounce (None if it fails a quality gate)."""
    quad, ball, g = params.quad, params.ball, params.quad.gravity
    if t[pre[-1]] - t[pre[0]] < 0.04 or t[post[-1]] - t[post[0]] < 0.04:
        return None
    f_pre = fit_flight(t[pre], p[pre], t[i], g, k_drag, iterations=2)
    f_post = fit_flight(t[post], p[post], t[i], g, k_drag, iterations=2)
    if max(f_pre.rms, f_post.rms) > 0.005:
        return None
    # impact where the two flights meet along the racket normal (the racket's own motion cancels)
    j = int(np.clip(np.searchsorted(tr, t[i]), 1, tr.size - 1))
    normal = rot[j - 1][:, 2]
    dv = float(normal @ (f_pre.vel - f_post.vel))
    if abs(dv) < 1e-6:
        return None
    t_c = float(np.clip(t[i] - normal @ (f_pre.pos - f_post.pos) / dv, t[pre[-1]], t[post[0]]))
    s_pre, s_post = flight_at(f_pre, np.array([t_c]), g)[0], flight_at(f_post, np.array([t_c]), g)[0]
    # racket before the impact: centre velocity (quadratic fit) and angular velocity (linear fit)
    if t_c < t_settled:
        return None
    rs = np.flatnonzero((tr >= t_c - racket_window_s) & (tr < t_c))
    if rs.size < 8 or t_c - tr[rs[0]] < 0.1:
        return None
    v_c = polyfit_at(tr[rs], centre[rs], t_c, 2)[1]
    c_c = polyfit_at(tr[rs], centre[rs], t_c, 2)[0]
    r_ref = rot[rs[-1]]
    omega = polyfit_at(tr[rs], rotation_log(rot[rs] @ r_ref.T), t_c, 1)[1]  # world frame
    normal = r_ref[:, 2]
    contact = s_pre[:3] - ball.radius * normal
    arm = contact - c_c
    v_point = v_c + np.cross(omega, arm)
    u_n = float(normal @ (s_pre[3:] - v_point))
    if u_n > -min_speed:
        return None
    x, y = float(r_ref[:, 0] @ arm), float(r_ref[:, 1] @ arm)
    mk = 1.0  # drop-test meaning (the default): e = rebound / approach speed ratio, recoil included
    if params.ball_reaction and params.racket.restitution_meaning == "intrinsic":
        ix, iy = quad.inertia[0], quad.inertia[1]
        mk += ball.mass * (1.0 / quad.mass + y * y / ix + x * x / iy)
    dv_n = float(normal @ (s_post[3:] - s_pre[3:]))
    e = -dv_n * mk / u_n - 1.0
    if not -0.2 < e < 1.3:
        return None
    return Bounce(t=t_c, x=x, y=y, e=e, speed_in=-u_n)
