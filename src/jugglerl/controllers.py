"""The one controller interface: a trained policy and the model-based baseline both implement it.

A controller maps the (N, POLICY_OBS_DIM) observation to (N, ACTION_DIM) actions in [-1, 1] (thrust,
roll, pitch, yaw rate; sizes, slices and the action mapping are in ``jugglerl.task.interface``).
Build one by name with ``jugglerl.registry.make_controller``. ``reset(mask)`` tells it which envs started a new
episode (stateful controllers such as a Kalman-filter planner clear their memory there).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch


@runtime_checkable
class Controller(Protocol):
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, 24) observations -> (N, 4) actions in [-1, 1]."""
        ...


def reset_controller(controller: Controller, mask: torch.Tensor) -> None:
    """Call ``controller.reset(mask)`` if the controller has one. mask: (N,) bool."""
    fn = getattr(controller, "reset", None)
    if callable(fn):
        fn(mask)

