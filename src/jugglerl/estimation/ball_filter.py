"""Batched extended Kalman filter for a ball in flight, from noisy position measurements (mocap).

State per env: x = (p, v), p (3,) world position in m, v (3,) world velocity in m/s; covariance
P (6, 6). Motion model: gravity plus quadratic drag, a = (0, 0, -g) - k |v| v (the simulator's ball
model, ``jugglerl.physics.ball``). ``predict(dt)`` integrates the mean with the same update
p += v dt + a dt^2 / 2, v += a dt, split into sub-steps of at most ``max_substep`` s, and propagates
the covariance with the linearised transition F = I + A dt (A = d(p', v')/d(p, v)):

    d a / d v = -k (|v| I + v v^T / |v|)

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


def ball_flight(pos: torch.Tensor, vel: torch.Tensor, dt: float, drag_k: float, gravity: float,
                max_substep: float = 0.005) -> tuple[torch.Tensor, torch.Tensor]:
    """Integrate (..., 3) ball positions/velocities by ``dt`` s (gravity + quadratic drag).

    Same update as the simulator (p += v h + a h^2 / 2, v += a h), in sub-steps h <= max_substep.
    """
    n_sub = max(1, int(-(-abs(dt) // max_substep)))
    h = dt / n_sub
    g = torch.zeros(3, dtype=pos.dtype, device=pos.device)
    g[2] = -gravity
    for _ in range(n_sub):
        acc = g - drag_k * vel.norm(dim=-1, keepdim=True) * vel
        pos = pos + vel * h + acc * (0.5 * h * h)
        vel = vel + acc * h
    return pos, vel


class BallKalmanFilter:
    """Batched ball EKF (see module docstring).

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
        self._x = torch.zeros(num_envs, 6, device=self.device, dtype=dtype)
        self._p = torch.zeros(num_envs, 6, 6, device=self.device, dtype=dtype)
        self._eye6 = torch.eye(6, device=self.device, dtype=dtype)
        self._p0 = torch.diag(torch.tensor([cfg.meas_sigma**2] * 3 + [cfg.init_vel_sigma**2] * 3,
                                           device=self.device, dtype=dtype))
        self._x[:] = 0.0
        self._p[:] = self._p0

    # ----------------------------------------------------------------------------------------------
    @property
    def pos(self) -> torch.Tensor:
        """(N, 3) estimated ball position, world, m."""
        return self._x[:, :3]

    @property
    def vel(self) -> torch.Tensor:
        """(N, 3) estimated ball velocity, world, m/s."""
        return self._x[:, 3:]

    @property
    def cov(self) -> torch.Tensor:
        """(N, 6, 6) state covariance (p, v order), m^2, m^2/s, m^2/s^2."""
        return self._p

    def _mask(self, mask: torch.Tensor | None) -> torch.Tensor:
        if mask is None:
            return torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"mask must have shape ({self.num_envs},) (got {tuple(mask.shape)})")
        return mask.to(device=self.device, dtype=torch.bool)

    def _check_pos(self, pos: torch.Tensor, name: str) -> torch.Tensor:
        if pos.shape != (self.num_envs, 3):
            raise ValueError(f"{name} must have shape ({self.num_envs}, 3) (got {tuple(pos.shape)})")
        return pos.to(device=self.device, dtype=self.dtype)

    # ----------------------------------------------------------------------------------------------
    def reset(self, pos: torch.Tensor, mask: torch.Tensor | None = None,
              vel: torch.Tensor | None = None) -> None:
        """(Re)initialise the rows in ``mask`` (default all) at measured (N, 3) ``pos``.

        The velocity prior is ``vel`` ((N, 3), m/s; default 0) with std ``init_vel_sigma``.
        """
        m = self._mask(mask)
        pos = self._check_pos(pos, "pos")
        v0 = torch.zeros_like(pos) if vel is None else self._check_pos(vel, "vel")
        x0 = torch.cat((pos, v0), dim=-1)
        self._x = torch.where(m[:, None], x0, self._x)
        self._p = torch.where(m[:, None, None], self._p0, self._p)

    def predict(self, dt: float) -> None:
        """Propagate every row by ``dt`` s (mean: gravity + drag; covariance: linearised)."""
        if dt <= 0:
            raise ValueError(f"dt must be > 0 (got {dt})")
        cfg = self.cfg
        n_sub = max(1, int(-(-dt // cfg.max_substep)))
        h = dt / n_sub
        q = cfg.accel_sigma**2
        qb = torch.tensor([[h**3 / 3.0, h**2 / 2.0], [h**2 / 2.0, h]], device=self.device, dtype=self.dtype)
        eye3 = self._eye6[:3, :3]
        big_q = torch.kron(qb, eye3) * q  # (6, 6)
        x, p = self._x, self._p
        for _ in range(n_sub):
            vel = x[:, 3:]
            speed = vel.norm(dim=-1).clamp_min(1e-9)
            # d a / d v = -k (|v| I + v v^T / |v|)
            dadv = -cfg.drag_k * (speed[:, None, None] * eye3 + vel[:, :, None] * vel[:, None, :]
                                  / speed[:, None, None])
            f = self._eye6.expand(self.num_envs, 6, 6).clone()
            f[:, :3, 3:] += h * eye3 + 0.5 * h * h * dadv
            f[:, 3:, 3:] += h * dadv
            pos, vel = ball_flight(x[:, :3], vel, h, cfg.drag_k, cfg.gravity, max_substep=h)
            x = torch.cat((pos, vel), dim=-1)
            p = f @ p @ f.transpose(1, 2) + big_q
        self._x, self._p = x, 0.5 * (p + p.transpose(1, 2))

    def update(self, pos_meas: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Fuse (N, 3) position measurements into the rows in ``mask`` (default all)."""
        m = self._mask(mask)
        z = self._check_pos(pos_meas, "pos_meas")
        r = self.cfg.meas_sigma**2
        p = self._p
        s = p[:, :3, :3] + r * self._eye6[:3, :3]  # innovation covariance (N, 3, 3)
        gain = torch.linalg.solve(s, p[:, :3, :]).transpose(1, 2)  # K = P H^T S^-1, (N, 6, 3)
        innov = z - self._x[:, :3]
        x_new = self._x + (gain @ innov[:, :, None]).squeeze(-1)
        # Joseph form keeps P symmetric positive definite in float32
        ikh = self._eye6 - torch.cat((gain, torch.zeros_like(gain)), dim=-1)
        p_new = ikh @ p @ ikh.transpose(1, 2) + r * gain @ gain.transpose(1, 2)
        p_new = 0.5 * (p_new + p_new.transpose(1, 2))
        self._x = torch.where(m[:, None], x_new, self._x)
        self._p = torch.where(m[:, None, None], p_new, self._p)
