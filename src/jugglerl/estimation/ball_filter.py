"""Batched extended Kalman filter for a ball in flight, from noisy position measurements (mocap).

State per env: x = (p, v), p (3,) world position in m, v (3,) world velocity in m/s; covariance
P (6, 6). Motion model: gravity plus quadratic drag, a = (0, 0, -g) - k |v| v (the simulator's ball
model, ``jugglerl.physics.ball``). ``predict(dt)`` integrates the mean with the same update
p += v dt + a dt^2 / 2, v += a dt, split into sub-steps of at most ``max_substep`` s, and propagates
the covariance with the transition linearised at the start of the interval, using

    d a / d v = -k (|v| I + v v^T / |v|)   (its diagonal; see BallKalmanFilter)

Process noise: white acceleration noise of spectral density ``accel_sigma^2`` per axis
(discrete Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per axis), which also absorbs the drag and
restitution model errors. Measurement: z = p + w, w ~ N(0, meas_sigma^2 I).

``reset(pos)`` starts rows at a measured position with a zero-velocity prior (std
``init_vel_sigma``): the ball is released at rest, and after a bounce the filter is reset by its user
(a racket contact is a discontinuity the smooth model cannot follow). Rows are independent; every
method takes an optional (N,) bool mask. Everything is batched torch on any device and dtype.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from jugglerl.params import BallParams


@dataclass(frozen=True)
class BallFilterConfig:
    """Noise and model parameters of :class:`BallKalmanFilter`."""

    meas_sigma: float = 1e-3
    """Position measurement noise std per axis, m (mocap-like: 1 mm)."""
    accel_sigma: float = 0.5
    """Process noise: white acceleration noise std density per axis, m/s^2 / sqrt(Hz)."""
    drag_k: float = BallParams().drag_k
    """Quadratic drag constant k of the motion model, 1/m (a_drag = -k |v| v; 47 g, 2 cm ball)."""
    gravity: float = 9.81
    """Gravity magnitude, m/s^2 (world z up)."""
    init_vel_sigma: float = 0.5
    """Std of the zero-velocity prior at reset, m/s per axis."""
    max_substep: float = 0.005
    """Longest integration sub-step of ``predict``, s."""

    def __post_init__(self) -> None:
        for name in ("meas_sigma", "init_vel_sigma", "max_substep"):
            if not getattr(self, name) > 0:
                raise ValueError(f"BallFilterConfig.{name} must be > 0 (got {getattr(self, name)})")
        for name in ("accel_sigma", "drag_k", "gravity"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"BallFilterConfig.{name} must be >= 0 (got {getattr(self, name)})")


def ball_flight(pos: torch.Tensor, vel: torch.Tensor, dt: float | torch.Tensor, drag_k: float, gravity: float,
                max_substep: float = 0.005) -> tuple[torch.Tensor, torch.Tensor]:
    """Integrate (..., 3) ball positions/velocities by ``dt`` s (gravity + quadratic drag).

    Same update as the simulator (p += v h + a h^2 / 2, v += a h), in sub-steps h <= max_substep.
    ``dt`` may be a tensor of per-row times (..., 1): each row takes its own ceil(|dt| / max_substep)
    equal sub-steps, as it would alone.
    """
    g = torch.zeros(3, dtype=pos.dtype, device=pos.device)
    g[2] = -gravity
    if isinstance(dt, torch.Tensor):
        dt = dt.to(pos.dtype)
        n_sub = torch.ceil(dt.abs() / max_substep).clamp_min(1.0)
        h = dt / n_sub
        for k in range(int(n_sub.max())):
            acc = g - drag_k * vel.norm(dim=-1, keepdim=True) * vel
            new_pos, new_vel = pos + vel * h + acc * (0.5 * h * h), vel + acc * h
            if k == 0 or bool((n_sub > k).all()):
                pos, vel = new_pos, new_vel
            else:
                step = n_sub > k
                pos, vel = torch.where(step, new_pos, pos), torch.where(step, new_vel, vel)
        return pos, vel
    n_sub = max(1, int(-(-abs(dt) // max_substep)))
    h = dt / n_sub
    for _ in range(n_sub):
        acc = g - drag_k * vel.norm(dim=-1, keepdim=True) * vel
        pos = pos + vel * h + acc * (0.5 * h * h)
        vel = vel + acc * h
    return pos, vel


class BallKalmanFilter:
    """Batched ball EKF (see module docstring).

    The covariance is kept per axis as 2x2 blocks (position, velocity of x, y and z): the only
    cross-axis coupling of the model is the drag Jacobian's v v^T / |v| term, of size k |v| ~ 0.05 /s
    here, which the filter drops (it linearises each axis with the diagonal of d a / d v). That makes
    every operation element-wise on (N, 3) tensors, fast enough for 4096 envs in a 50 Hz loop; ``cov``
    assembles the (N, 6, 6) matrix on demand.

    Args:
        cfg: noise and model parameters.
        num_envs: batch size N.
        device, dtype: where the state lives.
    """

    def __init__(self, cfg: BallFilterConfig, num_envs: int, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float32) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1 (got {num_envs})")
        self.cfg = cfg
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.dtype = dtype
        kw = {"device": self.device, "dtype": dtype}
        self._pos = torch.zeros(num_envs, 3, **kw)
        self._vel = torch.zeros(num_envs, 3, **kw)
        self._ppp = torch.full((num_envs, 3), cfg.meas_sigma**2, **kw)  # var(p) per axis
        self._ppv = torch.zeros(num_envs, 3, **kw)  # cov(p, v) per axis
        self._pvv = torch.full((num_envs, 3), cfg.init_vel_sigma**2, **kw)  # var(v) per axis

    # ----------------------------------------------------------------------------------------------
    @property
    def pos(self) -> torch.Tensor:
        """(N, 3) estimated ball position, world, m."""
        return self._pos

    @property
    def vel(self) -> torch.Tensor:
        """(N, 3) estimated ball velocity, world, m/s."""
        return self._vel

    @property
    def cov(self) -> torch.Tensor:
        """(N, 6, 6) state covariance (p, v order), m^2, m^2/s, m^2/s^2 (block-diagonal per axis)."""
        out = torch.zeros(self.num_envs, 6, 6, device=self.device, dtype=self.dtype)
        i = torch.arange(3, device=self.device)
        out[:, i, i] = self._ppp
        out[:, i, i + 3] = self._ppv
        out[:, i + 3, i] = self._ppv
        out[:, i + 3, i + 3] = self._pvv
        return out

    def _mask(self, mask: torch.Tensor | None) -> torch.Tensor | None:
        if mask is None:
            return None
        if mask.shape != (self.num_envs,):
            raise ValueError(f"mask must have shape ({self.num_envs},) (got {tuple(mask.shape)})")
        return mask.to(device=self.device, dtype=torch.bool).unsqueeze(-1)

    def _check_pos(self, pos: torch.Tensor, name: str) -> torch.Tensor:
        if pos.shape != (self.num_envs, 3):
            raise ValueError(f"{name} must have shape ({self.num_envs}, 3) (got {tuple(pos.shape)})")
        return pos.to(device=self.device, dtype=self.dtype)

    def _assign(self, new: tuple[torch.Tensor, ...], m: torch.Tensor | None) -> None:
        """Store (pos, vel, var p, cov pv, var v), in the (N, 1) mask's rows only (all if None)."""
        if m is not None:
            old = (self._pos, self._vel, self._ppp, self._ppv, self._pvv)
            new = tuple(torch.where(m, a, b) for a, b in zip(new, old, strict=True))
        self._pos, self._vel, self._ppp, self._ppv, self._pvv = new

    # ----------------------------------------------------------------------------------------------
    def reset(self, pos: torch.Tensor, mask: torch.Tensor | None = None,
              vel: torch.Tensor | None = None) -> None:
        """(Re)initialise the rows in ``mask`` (default all) at measured (N, 3) ``pos``.

        The velocity prior is ``vel`` ((N, 3), m/s; default 0) with std ``init_vel_sigma``.
        """
        m = self._mask(mask)
        pos = self._check_pos(pos, "pos")
        v0 = torch.zeros_like(pos) if vel is None else self._check_pos(vel, "vel")
        cfg = self.cfg
        new = (pos, v0, torch.full_like(pos, cfg.meas_sigma**2), torch.zeros_like(pos),
               torch.full_like(pos, cfg.init_vel_sigma**2))
        self._assign(new, m)

    def predict(self, dt: float | torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Propagate the rows in ``mask`` (default all) by ``dt`` s: one time, or (N,) per-row times (> 0 on
        those rows). Mean: gravity + drag in sub-steps; covariance: linearised per axis at the start of the
        interval, F = [[1, dt + dt^2 d/2], [0, 1 + dt d]] with d = -k (|v| + v_i^2 / |v|)."""
        m = self._mask(mask)
        if isinstance(dt, torch.Tensor):
            if dt.shape != (self.num_envs,):
                raise ValueError(f"dt must be a number or have shape ({self.num_envs},) (got {tuple(dt.shape)})")
            dt = dt.to(device=self.device, dtype=self.dtype).unsqueeze(-1)
            if m is not None:
                dt = torch.where(m, dt, torch.full_like(dt, self.cfg.max_substep))  # one cheap step, discarded
            if not bool((dt > 0).all()):
                raise ValueError("dt must be > 0 on the predicted rows")
        elif dt <= 0:
            raise ValueError(f"dt must be > 0 (got {dt})")
        cfg = self.cfg
        vel = self._vel
        speed = vel.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        d = -cfg.drag_k * (speed + vel * vel / speed)
        f_pv = dt + 0.5 * dt * dt * d
        f_vv = 1.0 + dt * d
        q = cfg.accel_sigma**2
        ppp, ppv, pvv = self._ppp, self._ppv, self._pvv
        # P' = F P F^T + Q, per axis
        new_ppp = ppp + 2.0 * f_pv * ppv + f_pv * f_pv * pvv + q * dt**3 / 3.0
        new_ppv = f_vv * ppv + f_pv * f_vv * pvv + q * dt * dt / 2.0
        new_pvv = f_vv * f_vv * pvv + q * dt
        pos, vel = ball_flight(self._pos, vel, dt, cfg.drag_k, cfg.gravity, cfg.max_substep)
        self._assign((pos, vel, new_ppp, new_ppv, new_pvv), m)

    def update(self, pos_meas: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Fuse (N, 3) position measurements into the rows in ``mask`` (default all)."""
        m = self._mask(mask)
        z = self._check_pos(pos_meas, "pos_meas")
        r = self.cfg.meas_sigma**2
        ppp, ppv, pvv = self._ppp, self._ppv, self._pvv
        s = ppp + r
        k_p, k_v = ppp / s, ppv / s
        innov = z - self._pos
        new = (self._pos + k_p * innov, self._vel + k_v * innov,
               (1.0 - k_p) * ppp, (1.0 - k_p) * ppv, pvv - k_v * ppv)
        self._assign(new, m)
