"""The juggling task as pure functions over an explicit batched state (what ``JuggleEnv`` wraps).

:class:`TaskState` holds everything the task remembers between control steps for N envs: the
simulator state, the hit logic's memory, the previous action (smoothness reward), the step counter,
and the bounce memory behind the optional bounce features of the observation. :func:`initial_state`
samples N fresh episodes from the task's domain randomisation, :func:`observe` builds the policy and
critic observations, :func:`step` advances one control step and returns the new state with
everything that happened (:class:`Transition`), *without* resetting finished envs: episode
statistics and auto-reset are the thin :class:`~jugglerl.task.env.JuggleEnv` wrapper's job.
Nothing here mutates its inputs; the only hidden input is the ``torch.Generator``
passed to :func:`initial_state`.

Every field has the env batch N as its leading dimension, and per-drone quantities keep their
component axis last (``SimState`` drone fields (N, 3|4), ``prev_action`` (N, ACTION_DIM)), so a
second drone becomes one more axis (N, D, ...) of those fields and of the action, not a new code path
(docs/task.md, "Shape of the state").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from jugglerl.physics.sim import reset as sim_reset
from jugglerl.physics.state import ContactEvents, SimState
from jugglerl.task.bounce_memory import BounceMemory, update_bounce_memory
from jugglerl.task.config import DR_MIXTURES, TaskConfig
from jugglerl.task.events import HitTracker, StepEvents, update_events
from jugglerl.task.interface import ACTION_DIM, action_to_ctbr, hover_action
from jugglerl.task.observations import critic_observation, policy_observation
from jugglerl.task.perception import perceive, sample_delay
from jugglerl.task.rewards import reward_terms
from jugglerl.task.terminations import termination_causes

PhysicsFn = Callable[[SimState, torch.Tensor], tuple[SimState, ContactEvents]]
"""``physics.make_step(cfg.sim, compiled)``: (state, CTBR command (N, 4)) -> (state, contacts)."""


@dataclass
class TaskState:
    """Everything the task carries from one control step to the next, for N envs."""

    sim: SimState
    """Drone, ball and rate-controller state, and the per-env physical constants."""
    tracker: HitTracker
    """Hit logic memory (armed, pending apex, steps since the last hit), (N,) each."""
    prev_action: torch.Tensor
    """(N, ACTION_DIM) action of the previous step (the hover action at an episode's start)."""
    episode_step: torch.Tensor
    """(N,) int64 control steps into the episode."""
    bounce: BounceMemory
    """Memory of the episode's bounces and apexes (the bounce and apex features; updated only with
    ``cfg.bounce_features``)."""
    seen: torch.Tensor | None = None
    """(N, POLICY_OBS_DIM) what the policy perceives of the current state (``cfg.perception`` on), or
    None: the true observation (task/perception.py)."""
    obs_delay: torch.Tensor | None = None
    """(N,) per-env observation latency in control steps (``cfg.perception.delay_steps``), or None."""
    action_delay: torch.Tensor | None = None
    """(N,) per-env command latency in control steps (``cfg.perception.action_delay_steps``), or None."""

    @property
    def num_envs(self) -> int:
        return self.sim.num_envs

    def where(self, mask: torch.Tensor, other: TaskState) -> TaskState:
        """Per-env select: rows where ``mask`` (N,) is True come from ``other``."""
        return TaskState(
            sim=self.sim.where(mask, other.sim),
            tracker=self.tracker.where(mask, other.tracker),
            prev_action=torch.where(mask.unsqueeze(-1), other.prev_action, self.prev_action),
            episode_step=torch.where(mask, other.episode_step, self.episode_step),
            bounce=self.bounce.where(mask, other.bounce),
            seen=_where_optional(mask, other.seen, self.seen),
            obs_delay=_where_optional(mask, other.obs_delay, self.obs_delay),
            action_delay=_where_optional(mask, other.action_delay, self.action_delay),
        )


def _where_optional(mask: torch.Tensor, a: torch.Tensor | None, b: torch.Tensor | None) -> torch.Tensor | None:
    """``torch.where(mask, a, b)`` per row, for fields that are None when their feature is off."""
    if a is None or b is None:
        if (a is None) != (b is None):
            raise ValueError("TaskState.where: a perception field is set in one state and None in the other")
        return None
    return torch.where(mask.view(-1, *([1] * (a.dim() - 1))), a, b)


@dataclass
class Transition:
    """What one :func:`step` produced for N envs (before any reset)."""

    reward: torch.Tensor
    """(N,) total reward (0 where the physics became non-finite)."""
    terms: dict[str, torch.Tensor]
    """name -> (N,) weighted reward terms (raw: non-finite rows not zeroed)."""
    terminated: torch.Tensor
    """(N,) bool, ended by a failure (any termination cause)."""
    truncated: torch.Tensor
    """(N,) bool, reached ``episode_length`` without failing."""
    causes: dict[str, torch.Tensor]
    """cause -> (N,) bool (TERMINATION_CAUSES plus ``time_out``)."""
    events: StepEvents
    """Hit/apex events of the step."""
    contacts: ContactEvents
    """Raw per-sub-step contact events."""
    action: torch.Tensor
    """(N, ACTION_DIM) the clipped action that was applied."""
    obs_base: torch.Tensor
    """(N, POLICY_OBS_DIM) the paper's observation of the state after the step (reused by :func:`observe`)."""

    @property
    def done(self) -> torch.Tensor:
        return self.terminated | self.truncated

    @property
    def finite(self) -> torch.Tensor:
        """(N,) bool, the physics stayed finite."""
        return ~self.causes["non_finite"]


def initial_state(cfg: TaskConfig, n: int, gen: torch.Generator, device: torch.device,
                  dtype: torch.dtype = torch.float32, control_step: int | None = None) -> TaskState:
    """N fresh episodes: initial states from the domain randomisation, fresh hit memory, hover as the
    previous action, step 0, empty bounce memory. Draws from ``gen`` as ``sample_initial_state`` (with
    ``control_step``), then (``cfg.perception`` on) the observation latencies; the first perceived
    observation is the truth."""
    sim = sample_initial_state(cfg, n, gen, device, dtype, control_step)
    seen = delay = None
    if cfg.perception.enabled:
        delay = sample_delay(cfg.perception.delay_steps, n, gen, device, dtype)
        seen = policy_observation(sim.pos, sim.quat, sim.vel, sim.ball_pos, sim.ball_vel)
    action_delay = sample_delay(cfg.perception.action_delay_steps, n, gen, device, dtype)
    return TaskState(
        sim=sim,
        tracker=HitTracker.initial(n, device),
        prev_action=hover_action(cfg, device).expand(n, ACTION_DIM).clone(),
        episode_step=torch.zeros(n, dtype=torch.long, device=device),
        bounce=BounceMemory.initial(n, device, dtype),
        seen=seen,
        obs_delay=delay,
        action_delay=action_delay,
    )


def observe(cfg: TaskConfig, state: TaskState, base: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """(policy obs (N, D), critic obs (N, D + 1|3)) of ``state``; D = ``cfg.policy_obs_dim`` (24, 26
    with the bounce features, 28 with the apex features too). ``base``: the state's true (N, POLICY_OBS_DIM)
    part if already built. The policy sees ``state.seen`` where perception is on; the critic always sees the truth."""
    s = state.sim
    true = policy_observation(s.pos, s.quat, s.vel, s.ball_pos, s.ball_vel) if base is None else base
    obs = true if state.seen is None else state.seen
    if cfg.bounce_features:
        features = state.bounce.features(cfg.apex_features)
        obs = torch.cat((obs, features), dim=-1)
        true = obs if state.seen is None else torch.cat((true, features), dim=-1)
    progress = state.episode_step.to(obs.dtype) / cfg.episode_length
    if cfg.privileged_physics:
        return obs, critic_observation(true, progress, s.e_sweet, s.ball_mass)
    return obs, critic_observation(true, progress)


@dataclass
class Outcome:
    """What :func:`step_outcome` derives from one physics step (the part of :func:`step` that
    ``make_outcome(compiled=True)`` fuses): the step's :class:`Transition` and the task memory it
    updates. Shapes as in :class:`Transition` and :class:`TaskState`."""

    transition: Transition
    """What the step produced (rewards, terminations, events, the observation after it)."""
    tracker: HitTracker
    """The hit logic's memory after the step."""
    episode_step: torch.Tensor
    """(N,) int64 control steps into the episode, after the step."""
    prev_base: torch.Tensor | None
    """(N, POLICY_OBS_DIM) observation of the state before it (bounce features or perception on), else None."""
    bounce: BounceMemory | None
    """The updated bounce memory where it follows from the true states (bounce features on, perception
    off); None: :func:`step` updates it (perception on) or keeps it (bounce features off)."""


def step_outcome(cfg: TaskConfig, state: TaskState, action: torch.Tensor, sim: SimState,
                 contacts: ContactEvents) -> Outcome:
    """Events, rewards, terminations and observations of one control step, from the state before it,
    the clipped (N, ACTION_DIM) ``action`` and the physics' result ``sim``, ``contacts``. Pure tensor
    code with no random draws and no host synchronisation (what ``torch.compile`` fuses)."""
    prev = state.sim
    tracker, ev = update_events(state.tracker, contacts, prev.ball_pos, prev.ball_vel, sim.ball_vel, cfg,
                                ball_pos=sim.ball_pos, prev_quad_pos=prev.pos, quad_pos=sim.pos)
    terms = reward_terms(cfg.rewards, ev, sim.pos, sim.quat, sim.ball_pos, action, state.prev_action,
                         apex_window=cfg.apex_window)
    reward = torch.stack(list(terms.values()), dim=0).sum(0)
    episode_step = state.episode_step + 1

    causes = termination_causes(cfg, sim, ev)
    # rows whose physics blew up end with cause non_finite and get reward 0; a non-finite reward on a
    # finite state is a bug and is passed through (the training loop stops and names the term)
    finite = ~causes["non_finite"]
    reward = torch.where(finite, reward, torch.zeros_like(reward))
    terminated = torch.zeros_like(ev.contact)
    for v in causes.values():
        terminated = terminated | v
    truncated = (episode_step >= cfg.episode_length) & ~terminated
    causes["time_out"] = truncated
    base = policy_observation(sim.pos, sim.quat, sim.vel, sim.ball_pos, sim.ball_vel)
    prev_base = bounce = None
    if cfg.bounce_features or state.seen is not None:
        prev_base = policy_observation(prev.pos, prev.quat, prev.vel, prev.ball_pos, prev.ball_vel)
        if cfg.bounce_features and state.seen is None:
            bounce = update_bounce_memory(state.bounce, prev_base, base, cfg.control_dt, cfg.sim.quad.gravity,
                                          apex=cfg.apex_features)
    transition = Transition(reward, terms, terminated, truncated, causes, ev, contacts, action, base)
    return Outcome(transition, tracker, episode_step, prev_base, bounce)


OutcomeFn = Callable[[TaskConfig, TaskState, torch.Tensor, SimState, ContactEvents], Outcome]
""":func:`step_outcome` or its compiled form (:func:`make_outcome`)."""


def make_outcome(compiled: bool = False) -> OutcomeFn:
    """:func:`step_outcome`, or (``compiled``) a ``torch.compile`` of it: one graph per task config,
    batch size and layout of the inputs (``dynamic=False``; Dynamo guards on the config values it
    reads, so another config recompiles instead of reusing a graph). Same values up to float32 rounding."""
    return torch.compile(step_outcome, dynamic=False) if compiled else step_outcome


def step(cfg: TaskConfig, physics: PhysicsFn, state: TaskState, action: torch.Tensor,
         gen: torch.Generator | None = None, outcome: OutcomeFn = step_outcome,
         tilt_deg: float | None = None) -> tuple[TaskState, Transition]:
    """Advance every env by one control step; finished envs are *not* reset (see the module docstring).

    action: (N, ACTION_DIM) in [-1, 1] (clipped); ``physics`` from ``physics.make_step(cfg.sim)``;
    ``gen``: where the observation noise is drawn from (``cfg.perception``; unused when it is off);
    ``outcome``: :func:`step_outcome` or its compiled form (:func:`make_outcome`); ``tilt_deg``: the
    racket tilt's std now (None: ``cfg.dr.racket_tilt_deg``; ``JuggleEnv`` passes its curriculum's value).
    Returns (state after the step, transition).
    """
    prev = state.sim
    action = action.to(device=prev.device, dtype=prev.dtype).clamp(-1.0, 1.0)
    flown = action if state.action_delay is None else torch.lerp(action, state.prev_action,
                                                                  state.action_delay.unsqueeze(-1))
    sim, contacts = physics(prev, action_to_ctbr(flown, cfg))
    tilt_deg = cfg.dr.racket_tilt_deg if tilt_deg is None else tilt_deg
    if tilt_deg > 0:
        sim = tilt_rebounds(sim, prev, contacts, tilt_deg, cfg.control_dt, cfg.sim.quad.gravity, gen)
    out = outcome(cfg, state, action, sim, contacts)
    bounce, seen = state.bounce if out.bounce is None else out.bounce, None
    if state.seen is not None:  # the policy's (and its bounce memory's) stream is the perceived one
        delay = state.obs_delay
        if cfg.perception.delay_jitter_steps > 0 and delay is not None:
            jitter = torch.rand(delay.shape, generator=gen, device=delay.device, dtype=delay.dtype)
            delay = (delay + cfg.perception.delay_jitter_steps * jitter).clamp(max=1.0)
        seen = perceive(cfg.perception, out.transition.obs_base, out.prev_base, delay, gen)
        if cfg.bounce_features:
            bounce = update_bounce_memory(bounce, state.seen, seen, cfg.control_dt, cfg.sim.quad.gravity,
                                          apex=cfg.apex_features)
    new = TaskState(sim=sim, tracker=out.tracker, prev_action=action, episode_step=out.episode_step,
                    bounce=bounce, seen=seen, obs_delay=state.obs_delay, action_delay=state.action_delay)
    return new, out.transition


def tilt_rebounds(sim: SimState, prev: SimState, contacts: ContactEvents, tilt_deg: float, control_dt: float,
                  gravity: float, gen: torch.Generator | None) -> SimState:
    """``sim`` with each rebound of this control step deflected by a random racket-normal tilt.

    A normal tilted by the small angle ``theta`` (2-D, N(0, ``tilt_deg``) per axis, drawn for every env)
    turns the impulse's vertical velocity change ``dv_n`` (N,) into a horizontal kick ``theta * dv_n`` of
    the ball (world x, y: the racket is near level at a hit). ``dv_n`` is the ball's vertical velocity
    change over the step plus the free fall's ``g dt`` (drag neglected). Envs without a contact keep
    their state; the drone's reaction to the kick (a 47 g ball on a ~1 kg drone) is neglected.
    """
    n = sim.ball_vel.shape[0]
    theta = torch.randn((n, 2), generator=gen, device=sim.ball_vel.device, dtype=sim.ball_vel.dtype)
    theta = theta * math.radians(tilt_deg)
    dv_n = (sim.ball_vel[:, 2] - prev.ball_vel[:, 2] + gravity * control_dt).clamp(min=0.0)
    kick = theta * (dv_n * contacts.any.to(dv_n.dtype)).unsqueeze(-1)
    ball_vel = sim.ball_vel.clone()  # keeps the simulator's memory layout
    ball_vel[:, :2] += kick
    return sim.replace(ball_vel=ball_vel)


def reset_done(cfg: TaskConfig, state: TaskState, done: torch.Tensor, gen: torch.Generator,
               control_step: int | None = None) -> TaskState:
    """``state`` with the rows where ``done`` (N,) replaced by fresh episodes (samples all N from ``gen``,
    so the random stream does not depend on which envs finished; ``control_step`` as in
    :func:`sample_initial_state`)."""
    fresh = initial_state(cfg, state.num_envs, gen, state.sim.device, state.sim.dtype, control_step)
    return state.where(done, fresh)


def _uniform(rng: tuple[float, ...], nominal: float, n: int, gen: torch.Generator,
             device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    if not rng:
        return torch.full((n,), nominal, device=device, dtype=dtype)
    lo, hi = rng
    return lo + (hi - lo) * torch.rand(n, generator=gen, device=device, dtype=dtype)


def sample_initial_state(cfg: TaskConfig, n: int, gen: torch.Generator, device: torch.device,
                         dtype: torch.dtype = torch.float32, control_step: int | None = None) -> SimState:
    """Sample N initial simulator states from the task's domain randomisation (drone level and
    hovering, ball at rest).

    control_step: how many control steps the caller's env has run (``JuggleEnv.control_steps``); a
    mixture whose ``*_start`` is above it draws from its main range only (its coin is still tossed, so
    the random stream does not depend on it). None = every mixture on (evaluation, the twin).
    """
    dr = cfg.dr

    def u(rng: tuple[float, ...], nominal: float) -> torch.Tensor:
        return _uniform(rng, nominal, n, gen, device, dtype)

    pos = torch.stack((u(dr.quad_xy, 0.0), u(dr.quad_xy, 0.0), u(dr.quad_z, 1.0)), dim=-1)
    ball = torch.stack((u(dr.ball_xy, 0.0), u(dr.ball_xy, 0.0), u(dr.ball_z, cfg.release_height)), dim=-1)
    e_sweet = u(dr.restitution, cfg.sim.racket.e_sweet)
    ball_mass = u(dr.ball_mass, cfg.sim.ball.mass)
    # airframe perturbations (off by default: None keeps the nominal fast path); drawn last, so the
    # random stream of the other fields does not depend on them
    motor_tc = u(dr.motor_time_constant, 1.0) * cfg.sim.quad.motor_time_constant if dr.motor_time_constant else None
    thrust_scale = u(dr.thrust_scale, 1.0) if dr.thrust_scale else None
    # the mixtures (DR_MIXTURES: main range -> second range, probability), drawn after everything else
    # in the table's order, so a config without them keeps its random stream
    drawn = {"ball_z": ball[:, 2], "restitution": e_sweet}
    nominal = {"ball_z": cfg.release_height, "restitution": cfg.sim.racket.e_sweet}
    if drawn.keys() != DR_MIXTURES.keys():  # a new mixture must say here which drawn field it replaces
        raise NotImplementedError(f"sample_initial_state draws mixtures for {sorted(drawn)}, not {sorted(DR_MIXTURES)}")
    for main, (second, prob_field, start_field) in DR_MIXTURES.items():
        prob = getattr(dr, prob_field)
        if getattr(dr, main) and prob > 0:
            pick = torch.rand(n, generator=gen, device=device, dtype=dtype) < prob
            if control_step is not None and control_step < getattr(dr, start_field):
                pick = torch.zeros_like(pick)
            drawn[main] = torch.where(pick, u(getattr(dr, second), nominal[main]), drawn[main])
    ball[:, 2] = drawn["ball_z"]
    e_sweet = drawn["restitution"]
    return sim_reset(
        cfg.sim, pos, ball,
        e_sweet=e_sweet,
        e_outer=torch.full((n,), cfg.sim.racket.e_outer, device=device, dtype=dtype),
        ball_mass=ball_mass,
        motor_time_constant=motor_tc,
        thrust_scale=thrust_scale,
    )

