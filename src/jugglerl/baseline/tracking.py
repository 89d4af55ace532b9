"""Trajectory tracking: a geometric (thrust-vector) controller that outputs CTBR actions.

From a planned :class:`~jugglerl.baseline.min_jerk.MinJerkTrajectory` at time t since its start:

* wanted acceleration a = a_ref(t + lead_thrust) + kp (p_ref(t) - p) + kv (v_ref(t) - v)
  (the feedback matters when a plan is followed without replanning; a freshly replanned primitive
  starts at the measured state, so its errors are zero); past the primitive's end (the hold before
  an impact, see mbpp.py) only the vertical feedback is kept, so the attitude stays at the planned
  racket normal;
* thrust vector F = a + g e_z; collective thrust = m F . b_z (b_z the measured body z axis);
* wanted thrust axis z_d = F' / ||F'|| with F' built from the reference ``lead_att`` seconds ahead
  (compensates the rate loop and rotor lag), feed-forward rate z_d x dz_d/dt with
  dz_d/dt = (j - (j . z_d) z_d) / ||F'|| from the primitive's jerk j, plus attitude feedback
  k_att (b_z x z_d); yaw rate -k_yaw psi holds yaw at 0;
* the world rate is rotated into the body frame; the caller maps the CTBR command to actions in
  [-1, 1] with :func:`jugglerl.task.interface.ctbr_to_action`, the inverse of the task's action mapping.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from jugglerl.baseline.min_jerk import MinJerkTrajectory


@dataclass(frozen=True)
class TrackingConfig:
    """Gains and lead times of the trajectory tracker."""

    kp: float = 6.0
    """Position feedback gain, 1/s^2."""
    kv: float = 4.0
    """Velocity feedback gain, 1/s."""
    k_att: float = 10.0
    """Attitude (thrust-axis) feedback gain, 1/s."""
    k_yaw: float = 2.0
    """Yaw feedback gain, 1/s."""
    lead_thrust: float = 0.02
    """Look-ahead of the thrust reference, s (rotor lag + half a control step)."""
    lead_att: float = 0.02
    """Look-ahead of the feed-forward attitude and rate, s (the rate loop's effective lag)."""
    lead_now: float = 0.01
    """Look-ahead of the attitude the feedback compares with, s (half a control step)."""
    max_tilt_cos: float = 0.5
    """Lowest allowed cosine of the wanted tilt (0.5: 60 deg)."""

    def __post_init__(self) -> None:
        for name in ("kp", "kv", "k_att", "k_yaw", "lead_thrust", "lead_att", "lead_now"):
            if getattr(self, name) < 0:
                raise ValueError(f"TrackingConfig.{name} must be >= 0 (got {getattr(self, name)})")


def _tilt_limited(force: torch.Tensor, max_tilt_cos: float) -> torch.Tensor:
    """Unit thrust axis along (N, 3) ``force``, tilted at most to cos = ``max_tilt_cos`` from vertical."""
    f = torch.cat((force[:, :2], force[:, 2:].clamp_min(1.0)), -1)
    z = f / f.norm(dim=-1, keepdim=True)
    sin_max = (1.0 - max_tilt_cos**2) ** 0.5
    h = z[:, :2].norm(dim=-1, keepdim=True)
    scale = torch.where(h > sin_max, sin_max / h.clamp_min(1e-9), torch.ones_like(h))
    z = torch.cat((z[:, :2] * scale, z[:, 2:]), -1)
    return z / z.norm(dim=-1, keepdim=True)


def track(traj: MinJerkTrajectory, t: torch.Tensor, pos: torch.Tensor, vel: torch.Tensor, rot: torch.Tensor,
          cfg: TrackingConfig, gravity: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Thrust acceleration (N,) in m/s^2 and body rates (N, 3) in rad/s that follow ``traj``.

    t: (N,) time since the start of each primitive, s; pos, vel: (N, 3) measured drone position and
    velocity (world); rot: (N, 3, 3) body-to-world rotation.
    """
    ez = torch.zeros(3, dtype=pos.dtype, device=pos.device)
    ez[2] = gravity
    fb = cfg.kp * (traj.position(t) - pos) + cfg.kv * (traj.velocity(t) - vel)
    # past the primitive's end (the constant-thrust-vector stretch before an impact) the attitude is held:
    # no horizontal feedback, the vertical feedback only scales the thrust
    past = (t >= traj.duration).unsqueeze(-1)
    fb = torch.cat((torch.where(past, 0.0, fb[:, :2]), fb[:, 2:]), -1)
    force = traj.acceleration(t + cfg.lead_thrust) + fb + ez
    b_z = rot[:, :, 2]
    thrust = (force * b_z).sum(-1).clamp_min(0.0)

    z_now = _tilt_limited(traj.acceleration(t + cfg.lead_now) + fb + ez, cfg.max_tilt_cos)
    f_att = traj.acceleration(t + cfg.lead_att) + fb + ez
    f_norm = f_att.norm(dim=-1, keepdim=True).clamp_min(1.0)
    z_d = _tilt_limited(f_att, cfg.max_tilt_cos)
    jerk = traj.jerk(t + cfg.lead_att)
    z_dot = (jerk - (jerk * z_d).sum(-1, keepdim=True) * z_d) / f_norm
    # feed-forward rate of the reference ``lead_att`` ahead (the rate loop realises it about that late)
    # plus feedback on the attitude error now
    w_world = torch.linalg.cross(z_d, z_dot) + cfg.k_att * torch.linalg.cross(b_z, z_now)
    w_body = (rot.transpose(1, 2) @ w_world.unsqueeze(-1)).squeeze(-1)
    yaw = torch.atan2(rot[:, 1, 0], rot[:, 0, 0])
    rates = torch.cat((w_body[:, :2], (-cfg.k_yaw * yaw).unsqueeze(-1)), -1)
    return thrust, rates
