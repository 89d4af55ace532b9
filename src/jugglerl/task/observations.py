"""The one observation builder (training, evaluation, the twin and the deployment runtime use it).

Policy observation, 24-d, in the paper's order (Sec. III-B):

====== ============================== =====
index  quantity                        frame
====== ============================== =====
0:3    drone position p                world, m
3:12   rotation matrix R, row-major     body->world (R[0,0], R[0,1], ..., R[2,2])
12:15  drone linear velocity v         world, m/s
15:18  ball position                   world, m
18:21  ball velocity                   world, m/s
21:24  ball - drone relative position  world, m
====== ============================== =====

Critic ("privileged") observation: the 24 above, then t / T (episode progress), then optionally
the sweet-spot restitution and the ball mass (``TaskConfig.privileged_physics``).
"""

from __future__ import annotations

import torch

from jugglerl.physics.rotations import quat_to_matrix

POLICY_OBS_DIM = 24
OBS_NAMES = (
    ["quad_pos_x", "quad_pos_y", "quad_pos_z"]
    + [f"rot_{i}{j}" for i in range(3) for j in range(3)]
    + ["quad_vel_x", "quad_vel_y", "quad_vel_z"]
    + ["ball_pos_x", "ball_pos_y", "ball_pos_z"]
    + ["ball_vel_x", "ball_vel_y", "ball_vel_z"]
    + ["rel_pos_x", "rel_pos_y", "rel_pos_z"]
)
"""Names of the 24 policy observation entries, in order."""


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
    return torch.cat((quad_pos, rot, quad_vel, ball_pos, ball_vel, ball_pos - quad_pos), dim=-1)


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
