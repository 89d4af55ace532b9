"""Shared helpers for the physics tests."""

from __future__ import annotations

import torch

from jugglerl.params import SimParams
from jugglerl.physics import SimState, reset, step

F64 = torch.float64


def hover_command(params: SimParams, n: int, dtype: torch.dtype = F64) -> torch.Tensor:
    """(n, 4) CTBR command: thrust m g, zero body rates."""
    cmd = torch.zeros(n, 4, dtype=dtype)
    cmd[:, 0] = params.quad.mass * params.quad.gravity
    return cmd


def ctbr_from_action(action: torch.Tensor, params: SimParams) -> torch.Tensor:
    """Reference-code mapping of a policy action in [-1, 1]^4 to CTBR: thrust (a+1)/2 * 15 m/s^2 * m,
    rates a * pi."""
    cmd = torch.empty_like(action)
    cmd[:, 0] = (action[:, 0] + 1.0) * 0.5 * 15.0 * params.quad.mass
    cmd[:, 1:] = action[:, 1:] * torch.pi
    return cmd


def drop_state(
    params: SimParams,
    n: int,
    height: float | torch.Tensor,
    dtype: torch.dtype = F64,
    xy: tuple[float, float] = (0.0, 0.0),
    drone_z: float = 1.0,
    **kwargs: object,
) -> SimState:
    """Level hovering drone at (0, 0, drone_z); ball at rest with its lowest point ``height`` above the
    racket surface, offset ``xy`` from the racket centre."""
    pos = torch.zeros(n, 3, dtype=dtype)
    pos[:, 2] = drone_z
    ball = pos.clone()
    ball[:, 0] += xy[0]
    ball[:, 1] += xy[1]
    ball[:, 2] += params.racket.offset + params.ball.radius + torch.as_tensor(height, dtype=dtype)
    return reset(params, pos, ball, **kwargs)


def racket_height(state: SimState, params: SimParams) -> torch.Tensor:
    """(N,) world z of the racket plane (level drone)."""
    return state.pos[:, 2] + params.racket.offset


def run(state: SimState, command: torch.Tensor, params: SimParams, steps: int) -> tuple[SimState, list]:
    """Step ``steps`` times with a constant command; returns the final state and all events."""
    events = []
    for _ in range(steps):
        state, ev = step(state, command, params)
        events.append(ev)
    return state, events


def mix(thrust: torch.Tensor, torque: torch.Tensor, params: SimParams) -> torch.Tensor:
    """Collective thrust (N,) and body torque (N, 3) -> rotor forces (N, 4) through the simulator's mixer
    (``rate_controller.mix_rows``: thrust, then roll/pitch, then yaw)."""
    from jugglerl.physics.consts import allocation_matrix, consts
    from jugglerl.physics.rate_controller import mix_rows, thrust_split

    quad = params.quad
    a_inv = torch.linalg.inv(allocation_matrix(quad)).to(dtype=torque.dtype, device=torque.device)
    c = consts(params, torque.device, torque.dtype)
    base, headroom = thrust_split(thrust, quad)
    rp = a_inv[:, 1:3] @ torque[:, :2].T / quad.k_f
    yaw = a_inv[0, 3] * c.spin[0, 0] * torque[:, 2] / quad.k_f
    return (mix_rows(base, headroom, rp, yaw, c, quad.omega_max**2) * quad.k_f).T
