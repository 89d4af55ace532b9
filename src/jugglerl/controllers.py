"""The one controller interface: a trained policy and the model-based baseline both implement it.

A controller maps the (N, D) observation to (N, ACTION_DIM) actions in [-1, 1] (thrust, roll, pitch,
yaw rate); D = ``TaskConfig.policy_obs_dim``: 24 (the paper's observation), 26 (with the bounce
features) or 28 (with the apex features too). Sizes, slices and the action mapping are in
``jugglerl.task.interface``; build a controller
by name with ``jugglerl.registry.make_controller``. ``reset(mask)`` tells it which envs started a new
episode (stateful controllers such as a Kalman-filter planner clear their memory there). A controller
that needs task observation settings (a trained policy needs the observation it was trained on)
exposes ``observation_overrides()``; :func:`task_for_controller` applies them.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch


@runtime_checkable
class Controller(Protocol):
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, D) observations -> (N, 4) actions in [-1, 1]."""
        ...


def task_for_controller(controller: Controller, task):
    """``task`` (a TaskConfig) with the observation settings ``controller`` requires (if it says)."""
    from dataclasses import replace

    fn = getattr(controller, "observation_overrides", None)
    return replace(task, **fn()) if callable(fn) else task


def reset_controller(controller: Controller, mask: torch.Tensor) -> None:
    """Call ``controller.reset(mask)`` if the controller has one. mask: (N,) bool."""
    fn = getattr(controller, "reset", None)
    if callable(fn):
        fn(mask)

