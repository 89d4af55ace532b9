"""Batched simulator state: a dataclass of ``(N, ...)`` tensors.

Frames: world z up, gravity along -z. Body frame at the CoG, x forward, z along the thrust axis.
Quaternions are (w, x, y, z), body-to-world.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import torch


@dataclass
class SimState:
    """State of N independent drone + ball worlds (every field has leading dimension N)."""

    pos: torch.Tensor
    """(N, 3) drone CoG position, world frame, m."""
    quat: torch.Tensor
    """(N, 4) unit quaternion (w, x, y, z), body to world."""
    vel: torch.Tensor
    """(N, 3) drone linear velocity, world frame, m/s."""
    omega: torch.Tensor
    """(N, 3) drone body rates, body frame, rad/s."""
    rotor_speed: torch.Tensor
    """(N, 4) rotor speeds Omega, rad/s."""
    ball_pos: torch.Tensor
    """(N, 3) ball centre, world frame, m."""
    ball_vel: torch.Tensor
    """(N, 3) ball velocity, world frame, m/s."""
    rate_integral: torch.Tensor
    """(N, 3) rate-controller integral of the rate error, rad."""
    rate_filtered: torch.Tensor
    """(N, 3) low-pass filtered measured body rates used by the derivative term, rad/s."""
    e_sweet: torch.Tensor
    """(N,) per-env restitution in the racket sweet spot."""
    e_outer: torch.Tensor
    """(N,) per-env restitution in the outer annulus."""
    ball_mass: torch.Tensor
    """(N,) per-env ball mass, kg."""
    motor_time_constant: torch.Tensor | None = None
    """(N,) per-env rotor lag T_m, s, or None: every env uses ``QuadParams.motor_time_constant``
    (domain randomisation of the airframe, ``DomainRandomization.motor_time_constant``)."""
    thrust_scale: torch.Tensor | None = None
    """(N,) per-env thrust delivered per thrust commanded (battery sag, thrust-constant error), or
    None: 1 (the flight controller's model is exact)."""

    @property
    def num_envs(self) -> int:
        return self.pos.shape[0]

    @property
    def device(self) -> torch.device:
        return self.pos.device

    @property
    def dtype(self) -> torch.dtype:
        return self.pos.dtype

    def clone(self) -> SimState:
        return SimState(**{f.name: _map(getattr(self, f.name), torch.Tensor.clone) for f in fields(self)})

    def replace(self, **changes: torch.Tensor) -> SimState:
        return replace(self, **changes)

    def where(self, mask: torch.Tensor, other: SimState) -> SimState:
        """Per-env select: rows where ``mask`` (N,) is True come from ``other``."""
        out = {}
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if a is None or b is None:
                if (a is None) != (b is None):
                    raise ValueError(f"SimState.where: {f.name} is set in one state and None in the other")
                out[f.name] = None
            elif a.dim() == 2 and a.T.is_contiguous():  # keep the simulator's rows layout (no copy next step)
                rows = torch.empty_like(a.T, memory_format=torch.contiguous_format)
                out[f.name] = torch.where(mask.view(1, -1), b.T, a.T, out=rows).T
            else:
                out[f.name] = torch.where(mask.view(-1, *([1] * (a.dim() - 1))), b, a)
        return SimState(**out)

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> SimState:
        return SimState(**{f.name: _map(getattr(self, f.name), lambda t: t.to(device=device, dtype=dtype))
                           for f in fields(self)})


def _map(x: torch.Tensor | None, fn: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor | None:
    """``fn(x)``, or None for an unset optional field."""
    return None if x is None else fn(x)


@dataclass
class ContactEvents:
    """Racket contacts of one control step, per env and per physics sub-step (S sub-steps)."""

    contact: torch.Tensor
    """(N, S) bool, a ball-racket impact happened in that sub-step."""
    position: torch.Tensor
    """(N, S, 2) contact point in racket coordinates (body x, y from the racket centre), m."""
    radius: torch.Tensor
    """(N, S) distance of the contact point from the racket centre, m."""
    relative_speed: torch.Tensor
    """(N, S) approach speed of the ball along the racket normal before impact, m/s (>= 0)."""
    restitution: torch.Tensor
    """(N, S) restitution used for the impact (0 where no contact)."""
    world_position: torch.Tensor
    """(N, S, 3) contact point in the world frame, m."""

    @property
    def any(self) -> torch.Tensor:
        """(N,) bool, at least one contact in this control step."""
        return self.contact.any(dim=1)

    def first(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Details of the first contact per env: (radius (N,), speed (N,), e (N,), world_pos (N, 3)).

        Values are zero where there was no contact in the step.
        """
        # a select per sub-step, the earliest contact last (so it wins): elementwise, which a compiled
        # task step fuses into its loop (an argmax + gather did not vectorise: ~0.5 ms at 4096 envs)
        def first_of(x: torch.Tensor) -> torch.Tensor:
            out = torch.zeros_like(x[:, 0])
            for s in reversed(range(x.shape[1])):
                out = torch.where(self.contact[:, s].view(-1, *([1] * (x.dim() - 2))), x[:, s], out)
            return out

        return (first_of(self.radius), first_of(self.relative_speed), first_of(self.restitution),
                first_of(self.world_position))
