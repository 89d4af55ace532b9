"""The batched juggling environment: N envs as tensor rows, auto-reset, named rewards and causes.

``JuggleEnv.step(action)`` takes (N, 4) actions in [-1, 1] (thrust, roll, pitch, yaw rate) and
returns a :class:`StepResult`. Finished envs are reset in place (auto-reset, same step): the returned
observations of those rows are the first observations of the new episode, and ``result.episode``
holds the finished episodes' statistics.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from jugglerl.physics import make_step, reset
from jugglerl.physics.state import ContactEvents, SimState
from jugglerl.task.bounce_memory import BounceMemory, update_bounce_memory
from jugglerl.task.config import REWARD_TERMS, TaskConfig
from jugglerl.task.events import HitTracker, StepEvents, update_events
from jugglerl.task.observations import critic_observation, policy_observation
from jugglerl.task.rewards import reward_terms

TERMINATION_CAUSES = ("ball_dropped", "ball_out", "drone_out", "wrong_hit", "non_finite")
"""Named termination causes; ``time_out`` (truncation) is reported separately."""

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


def action_to_ctbr(action: torch.Tensor, cfg: TaskConfig) -> torch.Tensor:
    """(N, 4) actions in [-1, 1] -> (N, 4) CTBR [collective thrust N, body rates rad/s].

    The one action mapping (training, evaluation and the deployment runtime use it): thrust =
    (a0 + 1) / 2 * ``cfg.thrust_max_acc`` * mass, body rates = a1..a3 * ``cfg.rate_max``. Actions
    outside [-1, 1] are clipped.
    """
    a = action.clamp(-1.0, 1.0)
    thrust = (a[:, :1] + 1.0) * (0.5 * cfg.thrust_max_acc * cfg.sim.quad.mass)
    return torch.cat((thrust, a[:, 1:] * cfg.rate_max), dim=-1)


def _uniform(rng: tuple[float, ...], nominal: float, n: int, gen: torch.Generator,
             device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    if not rng:
        return torch.full((n,), nominal, device=device, dtype=dtype)
    lo, hi = rng
    return lo + (hi - lo) * torch.rand(n, generator=gen, device=device, dtype=dtype)


def sample_initial_state(cfg: TaskConfig, n: int, gen: torch.Generator, device: torch.device,
                         dtype: torch.dtype = torch.float32) -> SimState:
    """Sample N initial states from the task's domain randomisation (drone level and hovering,
    ball at rest)."""
    dr = cfg.dr

    def u(rng: tuple[float, ...], nominal: float) -> torch.Tensor:
        return _uniform(rng, nominal, n, gen, device, dtype)

    pos = torch.stack((u(dr.quad_xy, 0.0), u(dr.quad_xy, 0.0), u(dr.quad_z, 1.0)), dim=-1)
    ball = torch.stack((u(dr.ball_xy, 0.0), u(dr.ball_xy, 0.0), u(dr.ball_z, cfg.release_height)), dim=-1)
    return reset(
        cfg.sim, pos, ball,
        e_sweet=u(dr.restitution, cfg.sim.racket.e_sweet),
        e_outer=torch.full((n,), cfg.sim.racket.e_outer, device=device, dtype=dtype),
        ball_mass=u(dr.ball_mass, cfg.sim.ball.mass),
    )


class JuggleEnv:
    """Batched juggling task over the physics simulator.

    Args:
        cfg: task configuration (see ``TaskConfig.preset``).
        num_envs: number of parallel envs N.
        device: torch device (CPU or CUDA; same code path).
        seed: seed of the env's own ``torch.Generator`` (same seed, same rollout).
        compiled: run the physics step through ``torch.compile``.
    """

    def __init__(self, cfg: TaskConfig, num_envs: int, device: str | torch.device = "cpu", seed: int = 0,
                 compiled: bool = False) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1 (got {num_envs})")
        self.cfg = cfg
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.dtype = torch.float32
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        self._physics = make_step(cfg.sim, compiled=compiled)
        g, acc = cfg.sim.quad.gravity, cfg.thrust_max_acc
        self.hover_action = torch.tensor([2.0 * g / acc - 1.0, 0.0, 0.0, 0.0], device=self.device)
        self.reset()

    # ----------------------------------------------------------------------------------------------
    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset every env. Returns (policy obs (N, 24), critic obs)."""
        n, dev = self.num_envs, self.device
        self.state = sample_initial_state(self.cfg, n, self.generator, dev, self.dtype)
        self.tracker = HitTracker.initial(n, dev)
        self.bounce = BounceMemory.initial(n, dev, self.dtype)
        self.prev_action = self.hover_action.expand(n, 4).clone()
        self.episode_step = torch.zeros(n, dtype=torch.long, device=dev)
        self._stats = {k: torch.zeros(n, device=dev) for k in EPISODE_STATS}
        self._term_sums = {k: torch.zeros(n, device=dev) for k in REWARD_TERMS}
        return self.observations()

    def observations(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Current (policy obs (N, D), critic obs (N, D + 1|3)); D = ``cfg.policy_obs_dim`` (24 or 26)."""
        return self.observe(self.state, self.episode_step, self.bounce)

    def observe(self, s: SimState, episode_step: torch.Tensor, bounce: BounceMemory | None = None,
                base: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(policy obs (N, D), critic obs) of state ``s`` at (N,) ``episode_step`` with bounce memory
        ``bounce`` (needed when ``cfg.bounce_features``); ``base``: the 24-d part if already built."""
        obs = policy_observation(s.pos, s.quat, s.vel, s.ball_pos, s.ball_vel) if base is None else base
        if self.cfg.bounce_features:
            obs = torch.cat((obs, (bounce if bounce is not None else self.bounce).features()), dim=-1)
        progress = episode_step.to(obs.dtype) / self.cfg.episode_length
        if self.cfg.privileged_physics:
            return obs, critic_observation(obs, progress, s.e_sweet, s.ball_mass)
        return obs, critic_observation(obs, progress)

    def action_to_command(self, action: torch.Tensor) -> torch.Tensor:
        """(N, 4) actions in [-1, 1] -> (N, 4) CTBR [thrust N, body rates rad/s] (see action_to_ctbr)."""
        return action_to_ctbr(action, self.cfg)

    # ----------------------------------------------------------------------------------------------
    def step(self, action: torch.Tensor) -> StepResult:
        """Advance all envs by one 50 Hz control step. action: (N, 4) in [-1, 1] (clipped)."""
        cfg = self.cfg
        action = action.to(device=self.device, dtype=self.dtype).clamp(-1.0, 1.0)
        prev = self.state
        state, contacts = self._physics(prev, self.action_to_command(action))
        self.tracker, ev = update_events(self.tracker, contacts, prev.ball_pos, prev.ball_vel,
                                         state.ball_vel, cfg, ball_pos=state.ball_pos)
        terms = reward_terms(cfg.rewards, ev, state.pos, state.quat, state.ball_pos, action, self.prev_action,
                             apex_window=cfg.apex_window)
        reward = torch.stack(list(terms.values()), dim=0).sum(0)
        self.episode_step = self.episode_step + 1

        causes = self._termination_causes(state, ev)
        # rows whose physics blew up end with cause non_finite and get reward 0; a non-finite reward on a
        # finite state is a bug and is passed through (the training loop stops and names the term)
        finite = ~causes["non_finite"]
        reward = torch.where(finite, reward, torch.zeros_like(reward))
        terminated = torch.zeros_like(ev.contact)
        for v in causes.values():
            terminated = terminated | v
        truncated = (self.episode_step >= cfg.episode_length) & ~terminated
        causes["time_out"] = truncated
        done = terminated | truncated

        # episode statistics
        st = self._stats
        st["successful_hits"] += ev.success
        st["hits"] += ev.hit
        st["contacts"] += ev.contact
        st["length"] += 1
        a_lo, a_hi = cfg.apex_window
        apex_err = (ev.apex_z - 0.5 * (a_lo + a_hi)).abs()
        st["apex_error_sum"] += torch.where(ev.scored_apex, apex_err, 0.0)
        st["apexes"] += ev.scored_apex
        st["contact_radius_sum"] += torch.where(ev.hit, ev.contact_radius, 0.0)
        st["return"] += reward
        for k, v in terms.items():
            self._term_sums[k] += torch.where(finite, v, 0.0)
        episode = {k: v.clone() for k, v in st.items()}
        episode.update({f"ep_{k}": v.clone() for k, v in self._term_sums.items()})
        episode["survived"] = truncated.to(self.dtype)

        base = policy_observation(state.pos, state.quat, state.vel, state.ball_pos, state.ball_vel)
        if cfg.bounce_features:
            prev_base = policy_observation(prev.pos, prev.quat, prev.vel, prev.ball_pos, prev.ball_vel)
            self.bounce = update_bounce_memory(self.bounce, prev_base, base, cfg.control_dt, cfg.sim.quad.gravity)
        final_obs, final_critic = self.observe(state, self.episode_step, self.bounce, base)
        # auto-reset finished envs in place
        fresh = sample_initial_state(cfg, self.num_envs, self.generator, self.device, self.dtype)
        self.state = state.where(done, fresh)
        self.tracker = self.tracker.where(done, HitTracker.initial(self.num_envs, self.device))
        self.bounce = self.bounce.where(done, BounceMemory.initial(self.num_envs, self.device, self.dtype))
        self.prev_action = torch.where(done.unsqueeze(-1), self.hover_action, action)
        self.episode_step = torch.where(done, torch.zeros_like(self.episode_step), self.episode_step)
        keep = (~done).to(self.dtype)
        for d in (st, self._term_sums):
            for k in d:
                d[k] *= keep
        obs, critic = self.observations()
        return StepResult(obs, critic, reward, terminated, truncated, terms, causes, ev, contacts, episode,
                          state, final_obs, final_critic)

    def _termination_causes(self, s: SimState, ev: StepEvents) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        qz_lo, qz_hi = cfg.quad_z_bounds
        bz_lo, bz_hi = cfg.ball_z_bounds
        finite = torch.isfinite(s.pos).all(-1) & torch.isfinite(s.ball_pos).all(-1) \
            & torch.isfinite(s.vel).all(-1) & torch.isfinite(s.quat).all(-1) & torch.isfinite(s.omega).all(-1)
        causes = {
            "ball_dropped": s.ball_pos[:, 2] < bz_lo,
            "ball_out": (s.ball_pos[:, 2] > bz_hi) | (s.ball_pos[:, :2].abs() > cfg.ball_xy_bound).any(-1),
            "drone_out": (s.pos[:, 2] < qz_lo) | (s.pos[:, 2] > qz_hi)
            | (s.pos[:, :2].abs() > cfg.quad_xy_bound).any(-1),
            "wrong_hit": ev.wrong_hit if cfg.wrong_hit_terminates else torch.zeros_like(ev.wrong_hit),
            "non_finite": ~finite,
        }
        return causes
