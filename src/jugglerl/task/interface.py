"""The task's interface to controllers: action size and mapping, observation layout and slices.

Dependency-light on purpose (torch and the config dataclasses only, no simulator): the policy, MBPP,
the adapters, evaluation, the deployment runtime and the benchmarks read sizes and slices from here
instead of writing them out, and the constants derived from parameters (maximum thrust, hover
action) are computed from the :class:`TaskConfig` they belong to.

Action, (N, ACTION_DIM) in [-1, 1]: collective thrust, roll, pitch, yaw rate (mapping in
:func:`action_to_ctbr`). Policy observation, (N, POLICY_OBS_DIM), in the paper's order (Sec. III-B):

====== ============================== =====
index  quantity                        frame
====== ============================== =====
0:3    drone position p                world, m
3:12   rotation matrix R, row-major     body->world (R[0,0], R[0,1], ..., R[2,2])
12:15  drone linear velocity v         world, m/s
15:18  ball position                   world, m
18:21  ball velocity                   world, m/s
21:24  ball - drone relative position  world, m
24:26  bounce features (optional)      see BOUNCE_FEATURE_NAMES
26:28  apex features (optional, needs   see APEX_FEATURE_NAMES
       the bounce features)
====== ============================== =====
"""

from __future__ import annotations

import torch

from jugglerl.params import QuadParams
from jugglerl.task.config import TaskConfig

ACTION_DIM = 4
"""Action size: collective thrust, roll rate, pitch rate, yaw rate (each in [-1, 1])."""
ACTION_NAMES = ("thrust", "roll_rate", "pitch_rate", "yaw_rate")
"""Names of the action entries, in order."""

OBS_SLICES: dict[str, slice] = {
    "quad_pos": slice(0, 3),
    "rot": slice(3, 12),
    "quad_vel": slice(12, 15),
    "ball_pos": slice(15, 18),
    "ball_vel": slice(18, 21),
    "rel_pos": slice(21, 24),
}
"""Policy observation block -> its columns (see the table above)."""
POLICY_OBS_DIM = max(s.stop for s in OBS_SLICES.values())
"""Size of the policy observation (24)."""
OBS_NAMES = (
    ["quad_pos_x", "quad_pos_y", "quad_pos_z"]
    + [f"rot_{i}{j}" for i in range(3) for j in range(3)]
    + ["quad_vel_x", "quad_vel_y", "quad_vel_z"]
    + ["ball_pos_x", "ball_pos_y", "ball_pos_z"]
    + ["ball_vel_x", "ball_vel_y", "ball_vel_z"]
    + ["rel_pos_x", "rel_pos_y", "rel_pos_z"]
)
"""Names of the policy observation entries, in order."""

BOUNCE_FEATURE_NAMES = ("bounce_seen", "bounce_restitution")
"""Columns appended after the POLICY_OBS_DIM entries when ``TaskConfig.bounce_features`` is on
(``task/bounce_memory.py``: 1 after the episode's first bounce; the online restitution estimate)."""
BOUNCE_FEATURE_DIM = len(BOUNCE_FEATURE_NAMES)
APEX_FEATURE_NAMES = ("apex_seen", "last_apex_z")
"""Columns appended after the bounce features when ``TaskConfig.apex_features`` is on
(``task/bounce_memory.py``: 1 after the episode's first apex; the height of the last apex, world z in m)."""
APEX_FEATURE_DIM = len(APEX_FEATURE_NAMES)

OBSERVATION_FEATURES: dict[int, tuple[bool, bool]] = {
    POLICY_OBS_DIM: (False, False),
    POLICY_OBS_DIM + BOUNCE_FEATURE_DIM: (True, False),
    POLICY_OBS_DIM + BOUNCE_FEATURE_DIM + APEX_FEATURE_DIM: (True, True),
}
"""Policy observation width -> (bounce features, apex features): 24 (the paper's), 26, 28. The apex
features come only with the bounce features, so a width names its features unambiguously (policy files
and ONNX exports store only the width)."""


def observation_width(bounce_features: bool, apex_features: bool = False) -> int:
    """Width of the policy observation with these optional feature blocks (ValueError for apex without bounce)."""
    if apex_features and not bounce_features:
        raise ValueError("the apex features need the bounce features (--task bounce_features=true)")
    return POLICY_OBS_DIM + (BOUNCE_FEATURE_DIM if bounce_features else 0) + (APEX_FEATURE_DIM if apex_features else 0)


def policy_obs_dim(cfg: TaskConfig) -> int:
    """Width of ``cfg``'s policy observation: POLICY_OBS_DIM, + BOUNCE_FEATURE_DIM with the bounce features,
    + APEX_FEATURE_DIM with the apex features."""
    return observation_width(cfg.bounce_features, cfg.apex_features)


def observation_names(bounce_features: bool, apex_features: bool = False) -> list[str]:
    """Names of the policy observation columns with these optional feature blocks, in order (24, 26 with
    the bounce features, 28 with the apex features too; ValueError for apex without bounce)."""
    observation_width(bounce_features, apex_features)
    return [*OBS_NAMES, *(BOUNCE_FEATURE_NAMES if bounce_features else ()),
            *(APEX_FEATURE_NAMES if apex_features else ())]


def obs_part(obs: torch.Tensor, name: str) -> torch.Tensor:
    """Block ``name`` of OBS_SLICES from (N, POLICY_OBS_DIM) observations; ``"rot"`` comes as (N, 3, 3)."""
    if name not in OBS_SLICES:
        raise KeyError(f"unknown observation block {name!r}; valid: {', '.join(OBS_SLICES)}")
    part = obs[:, OBS_SLICES[name]]
    return part.reshape(-1, 3, 3) if name == "rot" else part


def max_collective_thrust(quad: QuadParams) -> float:
    """Thrust of four rotors at Omega_max, N (the airframe's limit, e.g. MAVLink thrust 1.0)."""
    return 4.0 * quad.f_max


ACTION_MAPPING_FORMULA = "thrust_N = (a0 + 1) / 2 * thrust_max_acc * mass; rates_rad_s = a[1:4] * rate_max"
"""The action -> CTBR mapping of :func:`action_to_ctbr`, in words (stored with exported policies)."""


def action_to_ctbr(action: torch.Tensor, cfg: TaskConfig) -> torch.Tensor:
    """(N, 4) actions in [-1, 1] -> (N, 4) CTBR [collective thrust N, body rates rad/s].

    The one action mapping (training, evaluation and the deployment runtime use it): thrust =
    (a0 + 1) / 2 * ``cfg.thrust_max_acc`` * mass, body rates = a1..a3 * ``cfg.rate_max``. Actions
    outside [-1, 1] are clipped. :func:`ctbr_to_action` inverts it.
    """
    a = action.clamp(-1.0, 1.0)
    thrust = (a[:, :1] + 1.0) * (0.5 * cfg.thrust_max_acc * cfg.sim.quad.mass)
    return torch.cat((thrust, a[:, 1:] * cfg.rate_max), dim=-1)


def ctbr_to_action(thrust: torch.Tensor, rates: torch.Tensor, cfg: TaskConfig) -> torch.Tensor:
    """(N,) collective thrust in N and (N, 3) body rates in rad/s -> (N, 4) actions in [-1, 1].

    The inverse of :func:`action_to_ctbr` (model-based controllers plan CTBR commands): a0 =
    2 thrust / (``cfg.thrust_max_acc`` * mass) - 1, a1..a3 = rates / ``cfg.rate_max``, clipped to [-1, 1].
    """
    a_thrust = 2.0 * thrust / (cfg.thrust_max_acc * cfg.sim.quad.mass) - 1.0
    return torch.cat((a_thrust.unsqueeze(-1), rates / cfg.rate_max), dim=-1).clamp(-1.0, 1.0)


def action_mapping(cfg: TaskConfig, stored: dict | None = None) -> dict:
    """The constants of :func:`action_to_ctbr` and its formula as a JSON-able dict (stored with exported
    policies; the deployment runtime checks them on load): formula, thrust_max_acc (m/s^2), mass (kg),
    rate_max (rad/s).

    Values come from a policy file's stored task config ``stored`` (a TaskConfig as a dict) where it has
    them, else from ``cfg``.
    """
    stored = stored or {}
    mass = (stored.get("sim") or {}).get("quad", {}).get("mass", cfg.sim.quad.mass)
    return {"formula": ACTION_MAPPING_FORMULA,
            "thrust_max_acc": float(stored.get("thrust_max_acc", cfg.thrust_max_acc)), "mass": float(mass),
            "rate_max": float(stored.get("rate_max", cfg.rate_max))}


def hover_action(cfg: TaskConfig, device: str | torch.device = "cpu") -> torch.Tensor:
    """(4,) action that holds a level drone (thrust m g, zero rates)."""
    g, acc = cfg.sim.quad.gravity, cfg.thrust_max_acc
    return torch.tensor([2.0 * g / acc - 1.0, 0.0, 0.0, 0.0], device=device)

