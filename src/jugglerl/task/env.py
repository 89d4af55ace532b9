"""The batched juggling environment: N envs as tensor rows, auto-reset, named rewards and causes.

A thin stateful wrapper over the pure task step (:mod:`jugglerl.task.step`): ``JuggleEnv`` holds the
:class:`~jugglerl.task.step.TaskState` and the episode statistics, and does the auto-reset.
``JuggleEnv.step(action)`` takes (N, 4) actions in [-1, 1] (thrust, roll, pitch, yaw rate) and
returns a :class:`StepResult`. Finished envs are reset in place (auto-reset, same step): the returned
observations of those rows are the first observations of the new episode, and ``result.episode``
holds the finished episodes' statistics.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from jugglerl.physics import make_step
from jugglerl.physics.state import ContactEvents, SimState
from jugglerl.task import step as task_step
from jugglerl.task.bounce_memory import BounceMemory
from jugglerl.task.config import REWARD_TERMS, TaskConfig, racket_tilt_at
from jugglerl.task.events import HitTracker, StepEvents
from jugglerl.task.interface import action_to_ctbr, hover_action
from jugglerl.task.step import Transition, sample_initial_state
from jugglerl.task.terminations import TERMINATION_CAUSES

__all__ = ["EPISODE_STATS", "TERMINATION_CAUSES", "JuggleEnv", "StepResult", "sample_initial_state"]

EPISODE_STATS = ("successful_hits", "hits", "contacts", "length", "apex_error_sum", "apexes",
                 "contact_radius_sum", "return")
"""Per-episode statistics accumulated by the env (sums; divide for means)."""


@dataclass
class StepResult:
    """Output of one env step. N = number of envs."""

    obs: torch.Tensor
    """(N, D) policy observation (post-reset for finished envs); D = ``cfg.policy_obs_dim``."""
    critic_obs: torch.Tensor
    """(N, 25) or (N, 27) critic observation."""
    reward: torch.Tensor
    """(N,) total reward of the step."""
    terminated: torch.Tensor
    """(N,) bool, episode ended by a failure."""
    truncated: torch.Tensor
    """(N,) bool, episode ended by the time limit (bootstrap from it)."""
    terms: dict[str, torch.Tensor]
    """name -> (N,) weighted reward terms of the step."""
    causes: dict[str, torch.Tensor]
    """cause -> (N,) bool, why each terminated env ended (plus 'time_out')."""
    events: StepEvents
    """Hit/apex events of the step (before reset)."""
    contacts: ContactEvents
    """Raw per-sub-step contact events."""
    episode: dict[str, torch.Tensor]
    """Statistics of the episode that just ended, (N,) each, valid where terminated|truncated:
    EPISODE_STATS plus ``ep_<term>`` reward sums and ``survived`` (reached the time limit)."""
    final_state: SimState
    """State after the physics step, before auto-reset (the last state of finished episodes)."""
    final_obs: torch.Tensor
    """(N, D) policy observation of ``final_state`` (equals ``obs`` where not done)."""
    final_critic_obs: torch.Tensor
    """(N, 25|27) critic observation of ``final_state``."""

    @property
    def done(self) -> torch.Tensor:
        return self.terminated | self.truncated


class JuggleEnv:
    """Batched juggling task over the physics simulator (stateful wrapper of :mod:`jugglerl.task.step`).

    Args:
        cfg: task configuration (see ``TaskConfig.preset``).
        num_envs: number of parallel envs N.
        device: torch device (CPU or CUDA; same code path).
        seed: seed of the env's own ``torch.Generator`` (same seed, same rollout).
        compiled: run the physics step through ``torch.compile``.
        compiled_task: run the task's events, rewards, terminations and observations after the
            physics (:func:`~jugglerl.task.step.make_outcome`) through ``torch.compile`` too
            (default: the same as ``compiled``).
    """

    def __init__(self, cfg: TaskConfig, num_envs: int, device: str | torch.device = "cpu", seed: int = 0,
                 compiled: bool = False, compiled_task: bool | None = None) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1 (got {num_envs})")
        self.cfg = cfg
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.dtype = torch.float32
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        self._physics = make_step(cfg.sim, compiled=compiled)
        self._outcome = task_step.make_outcome(compiled if compiled_task is None else compiled_task)
        self.hover_action = hover_action(cfg, self.device)
        self.control_steps = 0
        """Control steps run since construction (``step`` calls): when the DR mixtures' ``*_start``
        curricula begin (a resumed training run sets it to the steps it has done)."""
        self.reset()

    # the task state, as attributes (views of ``task_state``) -----------------------------------
    @property
    def state(self) -> SimState:
        """Current simulator state (``task_state.sim``)."""
        return self.task_state.sim

    @state.setter
    def state(self, value: SimState) -> None:
        self.task_state = replace(self.task_state, sim=value)

    @property
    def tracker(self) -> HitTracker:
        return self.task_state.tracker

    @property
    def prev_action(self) -> torch.Tensor:
        return self.task_state.prev_action

    @property
    def bounce(self) -> BounceMemory:
        return self.task_state.bounce

    @property
    def episode_step(self) -> torch.Tensor:
        """(N,) int64 steps into the current episode (settable: rsl_rl randomises it once)."""
        return self.task_state.episode_step

    @episode_step.setter
    def episode_step(self, value: torch.Tensor) -> None:
        self.task_state = replace(self.task_state, episode_step=value)

    # ----------------------------------------------------------------------------------------------
    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset every env. Returns (policy obs (N, D), critic obs); D = ``cfg.policy_obs_dim``."""
        n, dev = self.num_envs, self.device
        self.task_state = task_step.initial_state(self.cfg, n, self.generator, dev, self.dtype, self.control_steps)
        self._stats = {k: torch.zeros(n, device=dev) for k in EPISODE_STATS}
        self._term_sums = {k: torch.zeros(n, device=dev) for k in REWARD_TERMS}
        return self.observations()

    def observations(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Current (policy obs (N, D), critic obs (N, D + 1|3)); D = ``cfg.policy_obs_dim`` (24, 26 or 28)."""
        return task_step.observe(self.cfg, self.task_state)

    def action_to_command(self, action: torch.Tensor) -> torch.Tensor:
        """(N, 4) actions in [-1, 1] -> (N, 4) CTBR [thrust N, body rates rad/s] (see action_to_ctbr)."""
        return action_to_ctbr(action, self.cfg)

    # ----------------------------------------------------------------------------------------------
    def step(self, action: torch.Tensor) -> StepResult:
        """Advance all envs by one 50 Hz control step. action: (N, 4) in [-1, 1] (clipped)."""
        after, tr = task_step.step(self.cfg, self._physics, self.task_state, action, self.generator, self._outcome,
                                   racket_tilt_at(self.cfg.dr, self.control_steps))
        episode = self._accumulate(tr)
        final_obs, final_critic = task_step.observe(self.cfg, after, tr.obs_base)
        done = tr.done
        self.control_steps += 1
        self.task_state = task_step.reset_done(self.cfg, after, done, self.generator, self.control_steps)
        keep = (~done).to(self.dtype)
        for d in (self._stats, self._term_sums):
            for k in d:
                d[k] *= keep
        obs, critic = self.observations()
        return StepResult(obs, critic, tr.reward, tr.terminated, tr.truncated, tr.terms, tr.causes, tr.events,
                          tr.contacts, episode, after.sim, final_obs, final_critic)

    def _accumulate(self, tr: Transition) -> dict[str, torch.Tensor]:
        """Add the step to the running episode statistics; returns a copy of them (+ ``survived``)."""
        ev, st, a_lo, a_hi = tr.events, self._stats, *self.cfg.apex_window
        st["successful_hits"] += ev.success
        st["hits"] += ev.hit
        st["contacts"] += ev.contact
        st["length"] += 1
        apex_err = (ev.apex_z - 0.5 * (a_lo + a_hi)).abs()
        st["apex_error_sum"] += torch.where(ev.scored_apex, apex_err, 0.0)
        st["apexes"] += ev.scored_apex
        st["contact_radius_sum"] += torch.where(ev.hit, ev.contact_radius, 0.0)
        st["return"] += tr.reward
        finite = tr.finite
        for k, v in tr.terms.items():
            self._term_sums[k] += torch.where(finite, v, 0.0)
        episode = {k: v.clone() for k, v in st.items()}
        episode.update({f"ep_{k}": v.clone() for k, v in self._term_sums.items()})
        episode["survived"] = tr.truncated.to(self.dtype)
        return episode
