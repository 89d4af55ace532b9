"""The one observation builder (training, evaluation, the twin and the deployment runtime use it).

Policy observation: the layout (sizes, slices, names) is owned by :mod:`jugglerl.task.interface`.

Critic ("privileged") observation: the 24 above, then t / T (episode progress), then optionally
the sweet-spot restitution and the ball mass (``TaskConfig.privileged_physics``).
"""

from __future__ import annotations

import torch

from jugglerl.physics.rotations import quat_to_matrix
from jugglerl.task.interface import OBS_SLICES, POLICY_OBS_DIM


def policy_observation(
    quad_pos: torch.Tensor,
    quat: torch.Tensor,
    quad_vel: torch.Tensor,
    ball_pos: torch.Tensor,
    ball_vel: torch.Tensor,
) -> torch.Tensor:
    """Build the (N, 24) policy observation from (N, 3) positions/velocities and (N, 4) quaternions.

    Takes plain tensors (not a SimState) so a state estimator can feed it directly.
    """
    rot = quat_to_matrix(quat).reshape(-1, 9)
    parts = {"quad_pos": quad_pos, "rot": rot, "quad_vel": quad_vel, "ball_pos": ball_pos, "ball_vel": ball_vel,
             "rel_pos": ball_pos - quad_pos}
    obs = torch.cat([parts[name] for name in OBS_SLICES], dim=-1)  # OBS_SLICES lists the blocks in order
    assert obs.shape[-1] == POLICY_OBS_DIM
    return obs


def critic_observation(
    policy_obs: torch.Tensor,
    progress: torch.Tensor,
    e_sweet: torch.Tensor | None = None,
    ball_mass: torch.Tensor | None = None,
) -> torch.Tensor:
    """(N, 24) policy obs, (N,) t/T, optional (N,) restitution and ball mass -> (N, 25) or (N, 27)."""
    parts = [policy_obs, progress.unsqueeze(-1)]
    if e_sweet is not None and ball_mass is not None:
        parts += [e_sweet.unsqueeze(-1), ball_mass.unsqueeze(-1) * 10.0]  # mass in units of 100 g
    return torch.cat(parts, dim=-1)
