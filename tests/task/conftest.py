from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from jugglerl.params import SimParams
from jugglerl.task.config import DomainRandomization, TaskConfig


class AltitudeHold:
    """Scripted controller: hold the drone level at z_ref with a PD on height (thrust only)."""

    def __init__(self, task: TaskConfig, z_ref: float = 1.0) -> None:
        self.task, self.z_ref = task, z_ref

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        z, vz = obs[:, 2], obs[:, 14]
        acc = self.task.sim.quad.gravity + 20.0 * (self.z_ref - z) - 6.0 * vz
        a0 = 2.0 * acc / self.task.thrust_max_acc - 1.0
        out = torch.zeros(obs.shape[0], 4, dtype=obs.dtype)
        out[:, 0] = a0
        return out


def fixed_task(release: float = 1.75, e: float = 0.82, reaction: bool = True, **kw) -> TaskConfig:
    """`real` preset without randomisation: drone at (0, 0, 1), ball at (0, 0, release), restitution e."""
    base = TaskConfig.preset("real")
    sim = replace(base.sim, racket=replace(base.sim.racket, e_sweet=e), ball_reaction=reaction)
    dr = DomainRandomization(restitution=(), ball_z=(), ball_xy=(), quad_z=(), quad_xy=(), ball_mass=())
    return replace(base, sim=sim, dr=dr, release_height=release, **kw)


@pytest.fixture
def sim_params() -> SimParams:
    return SimParams()
