"""Numerical helpers shared by the SysID tools (NumPy, float64): rotations, local polynomial fits,
ball flight with quadratic drag (RK4) and its Gauss-Newton fit to a marker track."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_RK4_STEP = 0.005
"""Largest RK4 step of the ball-flight integrator, s."""


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(T, 4) unit quaternions (w, x, y, z), body -> world -> (T, 3, 3) rotation matrices."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack((
        np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)), 1),
        np.stack((2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)), 1),
        np.stack((2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)), 1),
    ), 1)


def rotation_log(r: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices -> (T, 3) rotation vectors (axis * angle, angle < pi)."""
    cos = np.clip((np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    ang = np.arccos(cos)
    vee = np.stack((r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]), 1)
    scale = np.where(ang > 1e-8, ang / (2.0 * np.sin(np.maximum(ang, 1e-8))), 0.5)
    return vee * scale[:, None]


def polyfit_at(t: np.ndarray, y: np.ndarray, t0: float, deg: int) -> np.ndarray:
    """Least-squares polynomial of degree ``deg`` in (t - t0) to y (T,) or (T, K).

    Returns (deg + 1, ...) coefficients, constant term first: value and derivatives at t0 are
    c[0], c[1], 2 c[2], ...
    """
    tau = t - t0
    a = np.stack([tau**i for i in range(deg + 1)], 1)
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return coef


def segments(t: np.ndarray, max_gap: float) -> list[tuple[int, int]]:
    """Index ranges [start, stop) of ``t`` (sorted) with no step longer than ``max_gap``."""
    if t.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(t) > max_gap) + 1
    edges = [0, *cuts.tolist(), t.size]
    return list(zip(edges[:-1], edges[1:], strict=True))


def local_acceleration(t: np.ndarray, p: np.ndarray, half: int = 7, max_span: float = 2.0) -> np.ndarray:
    """(T, 3) acceleration of a local quadratic fit over samples i-half..i+half ((T,) t, (T, 3) p).

    NaN near the ends and where the window spans more than ``max_span`` x its nominal duration (dropouts).
    """
    n = t.size
    out = np.full((n, 3), np.nan)
    if n < 2 * half + 1:
        return out
    idx = np.arange(half, n - half)
    offs = np.arange(-half, half + 1)
    win = idx[:, None] + offs[None, :]
    tau = t[win] - t[idx][:, None]
    a = np.stack((np.ones_like(tau), tau, tau * tau), 2)  # (M, W, 3)
    ata = np.einsum("mwi,mwj->mij", a, a)
    aty = np.einsum("mwi,mwk->mik", a, p[win])
    coef = np.linalg.solve(ata, aty)  # (M, 3 coefficients, 3 axes)
    nominal = 2 * half * np.median(np.diff(t))
    ok = (tau[:, -1] - tau[:, 0]) <= max_span * nominal
    out[idx[ok]] = 2.0 * coef[ok, 2, :]
    return out


def _ball_rhs(x: np.ndarray, k: np.ndarray, g: float) -> np.ndarray:
    v = x[:, 3:]
    speed = np.linalg.norm(v, axis=1, keepdims=True)
    acc = -k[:, None] * speed * v
    acc[:, 2] -= g
    return np.concatenate((v, acc), 1)


def _rk4(x: np.ndarray, h: float, k: np.ndarray, g: float) -> np.ndarray:
    k1 = _ball_rhs(x, k, g)
    k2 = _ball_rhs(x + 0.5 * h * k1, k, g)
    k3 = _ball_rhs(x + 0.5 * h * k2, k, g)
    k4 = _ball_rhs(x + h * k3, k, g)
    return x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def integrate_ball(x0: np.ndarray, t0: float, times: np.ndarray, k: np.ndarray, g: float) -> np.ndarray:
    """Ball states at ``times`` (T,) from states ``x0`` (M, 6) = (p, v) at ``t0``: (M, T, 6).

    Flight under gravity ``g`` (m/s^2, along -z) and drag a = -k |v| v with per-row ``k`` (M,) in 1/m;
    RK4 with steps of at most :data:`MAX_RK4_STEP`, forwards and backwards from t0.
    """
    out = np.empty((x0.shape[0], times.size, 6))
    order = np.argsort(times)
    for direction in (1, -1):
        sel = order[times[order] >= t0] if direction > 0 else order[times[order] < t0][::-1]
        x, t_cur = x0.copy(), t0
        for i in sel:
            span = times[i] - t_cur
            n = max(1, int(np.ceil(abs(span) / MAX_RK4_STEP)))
            for _ in range(n):
                x = _rk4(x, span / n, k, g)
            t_cur = times[i]
            out[:, i] = x
    return out


@dataclass(frozen=True)
class FlightFit:
    """Ball state at a reference time fitted to a marker track."""

    pos: np.ndarray
    """(3,) position at ``t_ref``, m."""
    vel: np.ndarray
    """(3,) velocity at ``t_ref``, m/s."""
    k: float
    """Drag constant k (a = -k |v| v), 1/m (fixed or fitted)."""
    k_std: float
    """Standard error of k when it was fitted (nan otherwise), 1/m."""
    rms: float
    """RMS position residual, m."""
    t_ref: float
    """Reference time, s."""


def fit_flight(t: np.ndarray, p: np.ndarray, t_ref: float, g: float, k: float, fit_k: bool = False,
               iterations: int = 4) -> FlightFit:
    """Gauss-Newton fit of (position, velocity at ``t_ref``[, k]) to a free-flight track t (T,), p (T, 3).

    Drag-free parabola first (closed form), then Gauss-Newton on the RK4 flight model with
    finite-difference Jacobians. ``k`` is the drag constant (initial guess if ``fit_k``).
    """
    tau = t - t_ref
    lin = p.copy()
    lin[:, 2] += 0.5 * g * tau**2  # p = p0 + v0 tau - g/2 tau^2 e_z: linear in tau after this
    coef = polyfit_at(t, lin, t_ref, 1)
    theta = np.concatenate((coef[0], coef[1], [k]))
    n_par = 7 if fit_k else 6
    steps = np.array([1e-4] * 3 + [1e-4] * 3 + [max(1e-5, 1e-3 * abs(k))])[:n_par]
    w_res = None
    for _ in range(iterations):
        x0 = np.tile(theta[:6], (n_par + 1, 1))
        ks = np.full(n_par + 1, theta[6])
        for j in range(n_par):
            if j < 6:
                x0[j + 1, j] += steps[j]
            else:
                ks[j + 1] += steps[j]
        traj = integrate_ball(x0, t_ref, t, ks, g)[:, :, :3]  # (P+1, T, 3)
        res = (p - traj[0]).reshape(-1)
        jac = ((traj[1:] - traj[0]) / steps[:, None, None]).reshape(n_par, -1).T  # (3T, P)
        delta, *_ = np.linalg.lstsq(jac, res, rcond=None)
        theta[:n_par] += delta
        w_res = (jac, res)
    final = integrate_ball(theta[None, :6], t_ref, t, theta[6:7], g)[0, :, :3]
    resid = p - final
    rms = float(np.sqrt(np.mean(resid**2)))
    k_std = float("nan")
    if fit_k and w_res is not None:
        jac = w_res[0]
        dof = max(1, resid.size - n_par)
        cov = np.linalg.pinv(jac.T @ jac) * (np.sum(resid**2) / dof)
        k_std = float(np.sqrt(max(cov[6, 6], 0.0)))
    return FlightFit(theta[:3].copy(), theta[3:6].copy(), float(theta[6]), k_std, rms, t_ref)


def flight_at(fit: FlightFit, times: np.ndarray, g: float) -> np.ndarray:
    """(T, 6) fitted ball state (p, v) at ``times``."""
    x0 = np.concatenate((fit.pos, fit.vel))[None]
    return integrate_ball(x0, fit.t_ref, np.asarray(times, dtype=np.float64), np.array([fit.k]), g)[0]
