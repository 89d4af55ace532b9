"""Configuration of the juggling task (paper Sec. III-B and IV-C), with named presets.

Every reward weight, window, gate and randomisation range is a field. An empty range ``()`` turns a
randomisation off (the nominal value is used instead). ``TaskConfig.preset(name)`` builds the
presets; unknown names raise ``ValueError`` listing the valid ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from jugglerl.params import RacketParams, SimParams

Range = tuple[float, ...]
"""``(lo, hi)`` sampled uniformly per env at reset, or ``()`` for no randomisation."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the seven reward terms of the paper's Eq. 6 (0 disables a term, for ablations)."""

    hit: float = 50.0
    """r_hit = w * 1[hit]: a counted racket contact inside the contact window."""
    apex: float = 50.0
    """r_apex = w * 1[apex in window], paid at the apex that follows a counted hit."""
    rpos: float = 1.0
    """r_rpos = w / (1 + max(d_xy, 0.2)): horizontal drone-ball distance d_xy (dense)."""
    contact: float = 10.0
    """r_contact = w * exp(-5 d_axis) * 1[hit]: contact distance from the racket centre d_axis."""
    xy: float = 1.0
    """r_xy = -w * d_quad: horizontal distance of the drone from the origin (dense)."""
    smooth: float = 2.0
    """r_smooth = w * exp(-||a_t - a_{t-1}||) (dense)."""
    spin: float = 10.0
    """r_spin = -w * |yaw| (dense)."""
    apex_shaping: float = 0.0
    """Not in the paper (0 = off, the paper's recipe): r_apex_shaping = w * exp(-|z_pred - z_mid| / s),
    paid on the step of a hit, z_pred = the apex the ball's outgoing state predicts (drag-free), z_mid the
    apex window's centre (``apex_shaping_at``), s = ``apex_shaping_scale``: credit for the hit strength
    right at the hit."""
    apex_shaping_scale: float = 0.2
    """Length scale s of r_apex_shaping, m."""
    apex_shaping_at: float = 0.5
    """Where in the apex window r_apex_shaping peaks, as a fraction of its height: 0.5 = the centre
    z_mid (default), 0 = the bottom. Lower = a shorter hit-to-hit cycle, hence more hits a minute,
    at a smaller margin below the window."""
    near_miss: float = 0.0
    """Not in the paper (0 = off, the paper's recipe): r_near_miss = w * exp(-d / s), paid on the step an
    armed ball falls through the racket plane without a contact, d = its horizontal distance from the
    racket centre then, s = ``near_miss_scale``: graded credit for a catch that just misses (the
    first catch after a short drop is where policies fail). Always far below a hit's reward."""
    near_miss_scale: float = 0.05
    """Length scale s of r_near_miss, m."""

    def as_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in REWARD_TERMS}


REWARD_TERMS = ("hit", "apex", "rpos", "contact", "xy", "smooth", "spin", "apex_shaping", "near_miss")
"""Names of the reward terms: the paper's seven (Eq. 6, in its order), then our two shaping terms."""


@dataclass(frozen=True)
class DomainRandomization:
    """Reset distributions (paper Tab. III). Positions in m, world frame."""

    restitution: Range = (0.75, 0.90)
    """Sweet-spot restitution R_s per env (nominal: RacketParams.e_sweet)."""
    restitution_low: Range = ()
    """A second restitution range mixed into ``restitution`` (off by default; not in the paper): with
    probability ``restitution_low_prob`` a reset draws R_s from here instead, so a few rackets are
    less bouncy than the main range (harder hits than any in it). Ignored when ``restitution`` is
    empty (a fixed restitution)."""
    restitution_low_prob: float = 0.0
    """Probability that a reset draws R_s from ``restitution_low`` (0 = off)."""
    restitution_low_start: int = 0
    """Control steps of the env (``JuggleEnv.step`` calls; 16 per training iteration by default) before
    ``restitution_low`` is drawn at all: a curriculum, the main range only while the basic task is
    learnt (0 = from the start)."""
    ball_z: Range = (1.5, 2.0)
    """Ball release height (nominal: ``release_height``)."""
    ball_z_short: Range = ()
    """A second release-height range mixed into ``ball_z`` (off by default; not in the paper): with
    probability ``ball_z_short_prob`` a reset draws its release height from here instead, so short
    drops (hard first catches) are common in training. Ignored when ``ball_z`` is empty (fixed release)."""
    ball_z_short_prob: float = 0.0
    """Probability that a reset draws its release height from ``ball_z_short`` (0 = off)."""
    ball_z_short_start: int = 0
    """Control steps of the env before ``ball_z_short`` is drawn at all (as ``restitution_low_start``;
    0 = from the start)."""
    ball_xy: Range = (-0.07, 0.07)
    """Ball release x and y (nominal 0)."""
    quad_z: Range = (0.9, 1.1)
    """Drone start height (nominal 1.0)."""
    quad_xy: Range = (-0.07, 0.07)
    """Drone start x and y (nominal 0)."""
    ball_mass: Range = ()
    """Ball mass, kg (off by default; nominal BallParams.mass)."""
    motor_time_constant: Range = ()
    """Rotor lag T_m as a multiple of ``QuadParams.motor_time_constant`` (off by default; not in the
    paper: the twin's airframe perturbation, ``robust`` recipe)."""
    thrust_scale: Range = ()
    """Thrust delivered per thrust commanded (off by default; not in the paper: battery sag and a wrong
    thrust constant or mass, ``robust`` recipe)."""
    racket_tilt_deg: float = 0.0
    """Std of a random tilt of the racket's contact normal per hit, per horizontal axis, deg (0 = off;
    not in the paper: an uneven racket, as the twin's ``racket.normal_tilt_deg``). A contact's rebound
    gets the horizontal kick ``theta * dv_n`` (``theta`` ~ N(0, std) per axis, ``dv_n`` the impulse's
    vertical velocity change), the first-order effect of a normal tilted by ``theta``."""
    racket_tilt_final_deg: float = 0.0
    """A curriculum for ``racket_tilt_deg`` (0 = off; not in the paper): the tilt's std grows linearly
    from ``racket_tilt_deg`` to this, deg, between control steps ``racket_tilt_ramp_start`` and
    ``racket_tilt_ramp_end`` of the env (:func:`racket_tilt_at`), and stays there."""
    racket_tilt_ramp_start: int = 0
    """Control step of the env at which the tilt's std starts to grow (16 per training iteration)."""
    racket_tilt_ramp_end: int = 0
    """Control step of the env at which the tilt's std reaches ``racket_tilt_final_deg`` (at or before
    ``racket_tilt_ramp_start``: the std steps up there; the two are checked apart, so a config can set
    them in either order)."""


@dataclass(frozen=True)
class Perception:
    """What the policy sees instead of the true state, and how late its command acts (off by default:
    the paper trains on the true state with an immediate command). The observation part is applied to
    the policy observation only (the critic sees the truth) and to the stream the bounce memory is
    built from, as the deployment estimators feed ``StreamObservation``. Not in the paper: the
    ``robust`` and ``margins`` recipes use it to train for a lab's sensing and loop latency
    (task/perception.py)."""

    delay_steps: Range = ()
    """Per-env observation latency, in control steps (U[lo, hi] at reset, hi <= 1): the policy sees
    the state ``d`` steps old, linearly interpolated between the last two states (estimator lag)."""
    delay_jitter_steps: float = 0.0
    """Per-step jitter of the observation latency, control steps in [0, 1]: each step's latency is
    ``min(d + U[0, jitter], 1)`` (0 = a constant latency per env). Needs ``delay_steps``."""
    action_delay_steps: Range = ()
    """Per-env command latency, in control steps (U[lo, hi] at reset, hi <= 1): the step flies
    ``a_prev + (a - a_prev) (1 - d)`` instead of the action ``a`` (the previous command holds for a
    fraction ``d`` of the step, averaged over it: compute and command-link delay). The reward terms
    see the policy's action."""
    quad_pos: float = 0.0
    """Std of white noise on the drone position, m."""
    rot: float = 0.0
    """Std of white noise on each rotation-matrix entry (~ attitude error, rad)."""
    quad_vel: float = 0.0
    """Std of white noise on the drone velocity, m/s."""
    ball_pos: float = 0.0
    """Std of white noise on the ball position, m."""
    ball_vel: float = 0.0
    """Std of white noise on the ball velocity, m/s."""

    @property
    def enabled(self) -> bool:
        """Any perturbation is on."""
        return bool(self.delay_steps) or any(getattr(self, f) > 0 for f in NOISE_BLOCKS)


DR_MIXTURES = {"ball_z": ("ball_z_short", "ball_z_short_prob", "ball_z_short_start"),
               "restitution": ("restitution_low", "restitution_low_prob", "restitution_low_start")}
"""DomainRandomization main range -> (second range, probability of drawing from it, control step it
starts at): the mixtures a reset can draw from (``task.step.sample_initial_state``), each off while its
probability is 0."""

DR_SCALARS = (*(f for _, prob, start in DR_MIXTURES.values() for f in (prob, start)), "racket_tilt_deg",
              "racket_tilt_final_deg", "racket_tilt_ramp_start", "racket_tilt_ramp_end")
"""DomainRandomization fields that are numbers, not (lo, hi) ranges."""


NOISE_BLOCKS = ("quad_pos", "rot", "quad_vel", "ball_pos", "ball_vel")
"""Observation blocks (task.interface.OBS_SLICES) that ``Perception`` can add noise to."""


@dataclass(frozen=True)
class TaskConfig:
    """The juggling task: timing, action mapping, windows, gates, rewards, termination, DR."""

    name: str = "real"
    """Preset name this config was derived from."""
    sim: SimParams = field(default_factory=SimParams)
    """Physics parameters (50 Hz control, 200 Hz physics by default)."""
    episode_length: int = 500
    """Steps per episode before truncation (500 = 10 s at 50 Hz, the paper's training episode)."""
    thrust_max_acc: float = 15.0
    """Collective thrust at a = +1, as acceleration (m/s^2): thrust = (a + 1) / 2 * this * mass."""
    rate_max: float = math.pi
    """Body rate at |a| = 1, rad/s."""
    contact_window: tuple[float, float] = (0.8, 1.2)
    """Contact height window [z_min^hit, z_max^hit] of the ball-racket contact point, m (world z)."""
    apex_window: tuple[float, float] = (1.6, 1.85)
    """Apex window [z_min^apex, z_max^apex] of the ball after a hit, m."""
    release_height: float = 1.75
    """Nominal ball release height, m (used when ``dr.ball_z`` is empty)."""
    min_incoming_speed: float | None = None
    """A contact counts as a hit only if the ball falls at least this fast (m/s, world -v_z).
    None: 0.8 * the speed of a fall from the bottom of the apex window to the top of the contact
    window (blocks low 'dribbling' bounces)."""
    require_apex_between_hits: bool = True
    """A contact counts as a hit only if the ball passed an apex since the previous contact."""
    min_steps_between_hits: int = 0
    """Reference-code gate: minimum steps between counted hits (the reference used 30); 0 = off."""
    wrong_hit_terminates: bool = True
    """A second contact before the ball passed an apex ('wrong hit') ends the episode."""
    quad_z_bounds: tuple[float, float] = (0.3, 3.5)
    """Drone height outside this range terminates (drone_out), m."""
    quad_xy_bound: float = 2.0
    """|x| or |y| of the drone above this terminates (drone_out), m."""
    ball_z_bounds: tuple[float, float] = (0.2, 4.0)
    """Ball below the lower bound: ball_dropped; above the upper: ball_out, m."""
    ball_xy_bound: float = 2.0
    """|x| or |y| of the ball above this terminates (ball_out), m."""
    rewards: RewardWeights = field(default_factory=RewardWeights)
    """Reward term weights."""
    dr: DomainRandomization = field(default_factory=DomainRandomization)
    """Domain randomisation at reset."""
    perception: Perception = field(default_factory=Perception)
    """Observation noise and latency in training (off: the policy sees the true state, the paper)."""
    privileged_physics: bool = False
    """Add restitution and ball mass to the critic observation."""
    bounce_features: bool = False
    """Append the bounce-memory features (online restitution estimate, task/bounce_memory.py) to the
    policy observation: 26-d instead of the paper's 24-d."""
    apex_features: bool = False
    """Also append the apex features (the height of the ball's last apex, task/bounce_memory.py): 28-d.
    Needs ``bounce_features``. Not in the paper: feedback on the apex error for the next hit."""

    def __post_init__(self) -> None:
        if self.apex_features and not self.bounce_features:
            raise ValueError("TaskConfig.apex_features needs bounce_features (--task bounce_features=true)")
        if self.episode_length < 1:
            raise ValueError(f"TaskConfig.episode_length must be >= 1 (got {self.episode_length})")
        for name in ("contact_window", "apex_window", "quad_z_bounds", "ball_z_bounds"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"TaskConfig.{name} must be (lo, hi) with lo < hi (got {(lo, hi)})")
        if not 0.0 <= self.rewards.apex_shaping_at <= 1.0:
            raise ValueError(f"RewardWeights.apex_shaping_at must lie in [0, 1] (got {self.rewards.apex_shaping_at})")
        for name in ("apex_shaping_scale", "near_miss_scale"):
            value = getattr(self.rewards, name)
            if not 0.0 < value < math.inf:
                raise ValueError(f"RewardWeights.{name} must be a finite number > 0 (got {value})")
        if self.apex_window[0] <= self.contact_window[1] + self.sim.ball.radius:
            raise ValueError("TaskConfig.apex_window must lie above contact_window by more than the ball radius "
                             f"({self.sim.ball.radius:g} m: the contact window holds the contact point, the apex "
                             "window the ball centre)")
        for name in ("thrust_max_acc", "rate_max"):
            if getattr(self, name) <= 0:
                raise ValueError(f"TaskConfig.{name} must be > 0 (got {getattr(self, name)})")
        for fname in DomainRandomization.__dataclass_fields__:
            if fname in DR_SCALARS:
                continue
            rng = getattr(self.dr, fname)
            if len(rng) not in (0, 2) or (len(rng) == 2 and rng[0] > rng[1]):
                raise ValueError(f"DomainRandomization.{fname} must be () or (lo, hi) with lo <= hi (got {rng})")
        for fname in ("motor_time_constant", "thrust_scale"):
            rng = getattr(self.dr, fname)
            if rng and rng[0] <= 0:
                raise ValueError(f"DomainRandomization.{fname} must be > 0 (got {rng})")
        for second, prob, start in DR_MIXTURES.values():
            first = getattr(self.dr, start)
            if isinstance(first, bool) or not isinstance(first, int) or first < 0:
                raise ValueError(f"DomainRandomization.{start} must be a whole number of control steps >= 0 "
                                 f"(got {first!r})")
            p = getattr(self.dr, prob)
            if not 0.0 <= p <= 1.0:  # also rejects nan
                raise ValueError(f"DomainRandomization.{prob} must lie in [0, 1] (got {p})")
            if p > 0 and not getattr(self.dr, second):
                raise ValueError(f"DomainRandomization.{prob} > 0 needs a {second} range "
                                 f"(e.g. --task dr.{second}=lo,hi)")
        pr = self.perception
        for fname in ("delay_steps", "action_delay_steps"):
            rng = getattr(pr, fname)
            if rng and (len(rng) != 2 or not 0.0 <= rng[0] <= rng[1] <= 1.0):
                raise ValueError(f"Perception.{fname} must be () or (lo, hi) with 0 <= lo <= hi <= 1 (got {rng})")
        if not 0.0 <= pr.delay_jitter_steps <= 1.0:  # also rejects nan
            raise ValueError(f"Perception.delay_jitter_steps must lie in [0, 1] (got {pr.delay_jitter_steps})")
        if pr.delay_jitter_steps > 0 and not pr.delay_steps:
            raise ValueError("Perception.delay_jitter_steps > 0 needs a delay_steps range "
                             "(e.g. --task perception.delay_steps=0,0.75)")
        for fname in ("racket_tilt_deg", "racket_tilt_final_deg"):
            if not 0.0 <= getattr(self.dr, fname) <= 20.0:  # also rejects nan
                raise ValueError(f"DomainRandomization.{fname} must lie in [0, 20] (got {getattr(self.dr, fname)})")
        ramp = (self.dr.racket_tilt_ramp_start, self.dr.racket_tilt_ramp_end)
        if any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in ramp):
            raise ValueError("DomainRandomization.racket_tilt_ramp_start and racket_tilt_ramp_end must be whole "
                             f"numbers of control steps >= 0 (got {ramp})")
        for fname in NOISE_BLOCKS:
            if getattr(pr, fname) < 0:
                raise ValueError(f"Perception.{fname} must be >= 0 (got {getattr(pr, fname)})")
        for fname in ("restitution", "restitution_low"):
            lo, hi = getattr(self.dr, fname) or (0.0, 1.0)
            if not 0.0 <= lo <= hi <= 1.0:
                raise ValueError(f"DomainRandomization.{fname} must lie in [0, 1] (got {getattr(self.dr, fname)})")

    @property
    def control_dt(self) -> float:
        return self.sim.control_dt

    @property
    def policy_obs_dim(self) -> int:
        """Width of the policy observation: 24 (the paper's), + 2 with ``bounce_features``, + 2 more with
        ``apex_features``."""
        from jugglerl.task.interface import policy_obs_dim

        return policy_obs_dim(self)

    @property
    def incoming_speed_gate(self) -> float:
        """Resolved ``min_incoming_speed``, m/s."""
        if self.min_incoming_speed is not None:
            return self.min_incoming_speed
        drop = self.apex_window[0] - self.contact_window[1]
        return 0.8 * math.sqrt(2.0 * self.sim.quad.gravity * drop)

    @property
    def min_rise(self) -> float:
        """Shortest legal rise of the ball centre from a hit to its apex, m: from the highest legal contact
        (the contact window's top is the contact point on the racket surface, so the ball centre is at most
        one ball radius above it) to the lowest legal apex (the apex window's bottom, a ball-centre height)."""
        return self.apex_window[0] - (self.contact_window[1] + self.sim.ball.radius)

    @property
    def min_cycle_time(self) -> float:
        """Shortest legal time between two successful apexes: free flight of the ball centre from the
        bottom of the apex window down to the highest legal contact and back up (drag-free), s."""
        return 2.0 * math.sqrt(2.0 * self.min_rise / self.sim.quad.gravity)

    def cycle_limited_max_hits(self, seconds: float) -> float:
        """Most successful hits the event counter can score in ``seconds`` (the windows' bound).

        Every successful apex but the first needs a full cycle (:attr:`min_cycle_time`) after the one before;
        the first needs at least the rise from a hit at t = 0, half a cycle. So at most
        1 + (seconds - C / 2) / C = seconds / C + 1/2 of them fit (C = ``min_cycle_time``).
        """
        return seconds / self.min_cycle_time + 0.5

    def with_overrides(self, **changes: object) -> TaskConfig:
        return replace(self, **changes)

    @staticmethod
    def preset(name: str) -> TaskConfig:
        """Build a named preset (see PRESETS)."""
        if name not in PRESETS:
            raise ValueError(f"unknown preset {name!r}; valid presets: {', '.join(sorted(PRESETS))}")
        return PRESETS[name]()


def _real() -> TaskConfig:
    """The paper's real-world setting: apex [1.6, 1.85] m, release U[1.5, 2.0] m."""
    return TaskConfig(name="real")


def _paper_sim() -> TaskConfig:
    """The paper's simulation comparison: apex [2.85, 3.2] m, releases up to 4.5 m."""
    return TaskConfig(
        name="paper-sim",
        apex_window=(2.85, 3.2),
        release_height=4.0,
        ball_z_bounds=(0.2, 5.0),
        dr=DomainRandomization(ball_z=(2.0, 4.5)),
    )


def _twin() -> TaskConfig:
    """The `real` task on a harsher racket: sweet spot 0.82 inside 5.5 cm, 0.64 out to 10 cm."""
    base = _real()
    sim = replace(base.sim, racket=RacketParams(sweet_radius=0.055, outer_radius=0.10))
    return replace(base, name="twin", sim=sim)


PRESETS = {"real": _real, "paper-sim": _paper_sim, "twin": _twin}
"""Preset name -> factory."""


def racket_tilt_at(dr: DomainRandomization, control_step: int | None) -> float:
    """The racket tilt's std, deg, at the env's ``control_step`` (``racket_tilt_deg`` when the curriculum is
    off or ``control_step`` is None; see ``DomainRandomization.racket_tilt_final_deg``)."""
    if dr.racket_tilt_final_deg <= 0 or control_step is None or control_step <= dr.racket_tilt_ramp_start:
        return dr.racket_tilt_deg
    if control_step >= dr.racket_tilt_ramp_end:
        return dr.racket_tilt_final_deg
    frac = (control_step - dr.racket_tilt_ramp_start) / (dr.racket_tilt_ramp_end - dr.racket_tilt_ramp_start)
    return dr.racket_tilt_deg + frac * (dr.racket_tilt_final_deg - dr.racket_tilt_deg)
