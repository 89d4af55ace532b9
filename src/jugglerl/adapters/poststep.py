"""Access to the simulator state *before* :class:`~jugglerl.task.env.JuggleEnv` auto-resets.

``JuggleEnv.step`` resets finished rows in place, so ``env.state`` after a step holds the first state
of the new episode for those rows. Adapters that must report the last observation of an episode
(gymnasium's same-step ``final_obs``) and the trajectory recorder (the final frame) attach a
:class:`PostStepTap`: it wraps the env's physics step function and keeps the state it returned.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from jugglerl.physics.state import ContactEvents, SimState
from jugglerl.task.env import JuggleEnv
from jugglerl.task.observations import critic_observation, policy_observation


class PostStepTap:
    """Wraps ``env._physics``; ``state`` is the post-physics, pre-reset state of the last step."""

    def __init__(self, inner: Callable[[SimState, torch.Tensor], tuple[SimState, ContactEvents]]) -> None:
        self.inner = inner
        self.state: SimState | None = None

    def __call__(self, state: SimState, command: torch.Tensor) -> tuple[SimState, ContactEvents]:
        out = self.inner(state, command)
        self.state = out[0]
        return out


def attach_tap(env: JuggleEnv) -> PostStepTap:
    """Attach (once; idempotent) a :class:`PostStepTap` to ``env`` and return it."""
    physics = env._physics
    if isinstance(physics, PostStepTap):
        return physics
    tap = PostStepTap(physics)
    env._physics = tap
    return tap


def final_observations(env: JuggleEnv, tap: PostStepTap, length: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor]:
    """Observations of the pre-reset state of the last step (valid for every row; use them where done).

    length: (N,) episode length in steps of the episode that just ended (``result.episode["length"]``).
    Returns (policy obs (N, 24), critic obs (N, 25|27)).
    """
    s = tap.state
    if s is None:
        raise RuntimeError("no step taken yet")
    obs = policy_observation(s.pos, s.quat, s.vel, s.ball_pos, s.ball_vel)
    progress = length.to(obs.dtype) / env.cfg.episode_length
    if env.cfg.privileged_physics:
        return obs, critic_observation(obs, progress, s.e_sweet, s.ball_mass)
    return obs, critic_observation(obs, progress)
