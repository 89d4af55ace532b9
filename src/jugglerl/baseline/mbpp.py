"""MBPP: the model-based predictive planner baseline as a :class:`~jugglerl.controllers.Controller`.

Every 50 Hz step, per env (all batched, on the observation's device; float32 unless ``float64``):

1. Sense: drone position, attitude and velocity from the observation; the ball position from the
   observation plus simulated mocap noise (``mocap_sigma``, own seeded generator) -- the ball
   velocity in the observation is NOT used.
2. Estimate: the ball EKF (``jugglerl.estimation``) predicts and fuses the measurement. A bounce
   shows up as an innovation above ``bounce_gate``; the filter is then restarted at the measurement
   with the planned outgoing velocity as its prior. About ``gain_delay`` s later the measured
   outgoing velocity updates the per-env bounce gain G = (1 + e) m / (m + m_b) (``adapt_restitution``;
   starts at the nominal restitution, so an env's unknown restitution is learnt from its own bounces).
3. Plan: for each candidate contact height the impact time and incoming velocity follow from the
   closed-form drag flight model (``impact.py``); the aim gives the outgoing velocity for the target
   apex that returns the ball to the centre, hence the racket normal (thrust axis) and normal speed,
   hence the drone's end state (position, velocity, acceleration = thrust along n, zero vertical).
   A minimum-jerk primitive from the measured state to each candidate end state is built in closed
   form (``min_jerk.py``) and checked for thrust and body-rate feasibility; the feasible cheapest one
   is kept (the least infeasible if none is feasible). Impacts further than ``plan_horizon`` away
   (the ball is still rising after a hit) get the return-to-hover primitive instead: to the hover
   height under the predicted landing point, ``hover_time`` ahead (receding). The plan is rebuilt
   every step (``replan``; False gives the paper's open-loop variant: the hit is planned once and
   followed to the end; ``plan_delay`` holds the first impact plan back while the filter converges)
   and frozen once its primitive has less than ``freeze_time`` s left; the last ``hold_time`` s
   before the impact are flown at the impact's thrust vector.
4. Track: ``tracking.track`` turns the plan into collective thrust and body rates -> actions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from jugglerl.baseline.impact import (
    ball_state_at,
    bounce_gain,
    outgoing_velocity,
    racket_for_bounce,
    time_to_height,
)
from jugglerl.baseline.min_jerk import FeasibilityLimits, MinJerkTrajectory, feasible, min_jerk
from jugglerl.baseline.tracking import TrackingConfig, track
from jugglerl.estimation.ball_filter import BallFilterConfig, BallKalmanFilter
from jugglerl.params import BallParams
from jugglerl.task.config import TaskConfig
from jugglerl.task.interface import ctbr_to_action, obs_part

_PLAN_FIELDS = ("p0", "v0", "a0", "alpha", "beta", "gamma", "duration")


@dataclass(frozen=True)
class MBPPConfig:
    """Planner parameters. Ball and racket values are the planner's nominal model, not the sim's."""

    target_apex: float | None = None
    """Apex height of the ball centre to aim for, m (None: the centre of the task's apex window)."""
    restitution: float = 0.82
    """Nominal racket restitution e (the start value of the per-env estimate)."""
    ball_mass: float = BallParams().mass
    """Nominal ball mass, kg (drag constant and impact reaction)."""
    drag_k: float = BallParams().drag_k
    """Nominal quadratic drag constant k of the flight model, 1/m."""
    adapt_restitution: bool = True
    """Learn the per-env bounce gain from the measured outgoing velocities."""
    gain_rate: float = 0.6
    """Weight of a new bounce-gain measurement in its running estimate."""
    gain_delay: float = 0.2
    """Time after a bounce at which the outgoing velocity is read from the filter, s."""
    contact_heights: tuple[float, ...] = (0.92, 1.02, 1.12)
    """Candidate heights of the contact point, m (inside the task's contact window)."""
    rescue_apexes: tuple[float, ...] = (2.6,)
    """Lower apexes tried when no target-apex hit is feasible (too little time or speed), m."""
    rescue_slack: float = 8.0
    """A target-apex candidate whose feasibility violation is at most this still beats a rescue hit."""
    hover_contact_height: float = 1.0
    """Racket-centre height while waiting for the ball, m."""
    plan_horizon: float = 1.2
    """Impacts further ahead than this are not planned yet (return-to-hover instead), s."""
    hover_time: float = 0.8
    """Horizon of the receding return-to-hover primitive, s."""
    freeze_time: float = 0.4
    """The impact plan is not rebuilt once its primitive (before the hold) ends within this, s."""
    hold_time: float = 0.12
    """The last this-many seconds before an impact are flown at the impact's constant thrust vector, s."""
    plan_start_from_plan: bool = True
    """Start each new primitive at the running plan's acceleration (True) or the measured one."""
    replan: bool = True
    """Rebuild the impact plan every step (False: open loop once planned, the paper's variant)."""
    plan_delay: float | None = None
    """No hit is planned before the filter has tracked the ball this long after a release/bounce, s
    (None: 0 when replanning, 0.2 open loop, the best of 0 / 0.2 measured for each, docs/baseline.md)."""
    return_gain: float = 1.0
    """Fraction of the ball's offset from the workspace centre removed per bounce."""
    vxy_max: float = 0.5
    """Cap on the outgoing horizontal ball speed, m/s."""
    workspace_xy: float = 0.6
    """The hover point is kept within +-this in x and y, m."""
    mocap_sigma: float = 1e-3
    """Std of the simulated mocap noise added to the observed ball position, m."""
    bounce_gate: float = 0.03
    """Innovation (m) above which a ball measurement is taken as a bounce."""
    filter_accel_sigma: float = 0.05
    """Process-noise density of the ball filter, m/s^2 / sqrt(Hz)."""
    filter_init_vel_sigma: float = 1.0
    """Velocity prior std at a (re)start of the ball filter, m/s."""
    seed: int = 0
    """Seed of the mocap-noise generator."""
    float64: bool = False
    """Estimate and plan in float64 (default float32: about 2x faster on CPU, same results to < 1 mm)."""
    limits: FeasibilityLimits = field(default_factory=FeasibilityLimits)
    """Input feasibility limits of the primitives."""
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    """Trajectory tracker gains."""

    def __post_init__(self) -> None:
        if not self.contact_heights:
            raise ValueError("MBPPConfig.contact_heights must not be empty")
        for name in ("plan_horizon", "hover_time", "gain_delay"):
            if getattr(self, name) <= 0:
                raise ValueError(f"MBPPConfig.{name} must be > 0 (got {getattr(self, name)})")
        if not 0 <= self.restitution <= 1:
            raise ValueError(f"MBPPConfig.restitution must be in [0, 1] (got {self.restitution})")
        if not 0 < self.gain_rate <= 1:
            raise ValueError(f"MBPPConfig.gain_rate must be in (0, 1] (got {self.gain_rate})")
        if self.mocap_sigma < 0:
            raise ValueError(f"MBPPConfig.mocap_sigma must be >= 0 (got {self.mocap_sigma})")


class MBPPController:
    """Batched MBPP for ``num_envs`` envs of ``task`` (see module docstring).

    ``act(obs (N, 24)) -> (N, 4)`` actions in [-1, 1]; ``reset(mask)`` clears the rows that start a
    new episode. ``diagnostics`` holds per-env tensors of the last step (mode, feasibility, impact time).
    """

    def __init__(self, task: TaskConfig, num_envs: int, cfg: MBPPConfig | None = None,
                 device: str | torch.device = "cpu") -> None:
        self.cfg = cfg = cfg or MBPPConfig()
        lo, hi = task.contact_window
        if not all(lo <= z <= hi for z in cfg.contact_heights):
            raise ValueError(f"MBPPConfig.contact_heights must lie in the task's contact window {(lo, hi)}")
        a_lo, a_hi = task.apex_window
        if cfg.target_apex is not None and not a_lo <= cfg.target_apex <= a_hi:
            raise ValueError(f"MBPPConfig.target_apex must lie in the task's apex window {(a_lo, a_hi)} "
                             f"(got {cfg.target_apex})")
        self.task = task
        self.n = num_envs
        self.device = torch.device(device)
        self.dt = task.control_dt
        self.g = task.sim.quad.gravity
        self.mass = task.sim.quad.mass
        self.ball_r = task.sim.ball.radius
        self.offset = task.sim.racket.offset
        self.apex = cfg.target_apex if cfg.target_apex is not None else 0.5 * sum(task.apex_window)
        drop_test = task.sim.racket.restitution_meaning == "drop_test" or not task.sim.ball_reaction
        self.g0 = bounce_gain(cfg.restitution, self.mass, cfg.ball_mass, drop_test=drop_test)
        self.dtype = dt64 = torch.float64 if cfg.float64 else torch.float32
        kw = {"device": self.device, "dtype": dt64}
        # candidates: every contact height for the target apex, then for each rescue apex
        apexes = (self.apex, *cfg.rescue_apexes)
        self.heights = torch.tensor([h for _ in apexes for h in cfg.contact_heights], **kw) + self.ball_r
        self.cand_apex = torch.tensor([a for a in apexes for _ in cfg.contact_heights], **kw)
        self.cand_rescue = self.cand_apex != self.apex
        self.ez = torch.tensor([0.0, 0.0, 1.0], **kw)
        self.kf = BallKalmanFilter(
            BallFilterConfig(meas_sigma=max(cfg.mocap_sigma, 1e-4), accel_sigma=cfg.filter_accel_sigma,
                             drag_k=cfg.drag_k, gravity=self.g, init_vel_sigma=cfg.filter_init_vel_sigma),
            num_envs, device=self.device, dtype=dt64)
        self.gen = torch.Generator(device=self.device)
        self.gen.manual_seed(cfg.seed)
        n = num_envs
        z3 = torch.zeros(n, 3, **kw)
        self.need_init = torch.ones(n, dtype=torch.bool, device=self.device)
        self.gain = torch.full((n,), self.g0, **kw)
        self.plan = MinJerkTrajectory(z3, z3, z3, z3, z3, z3, torch.ones(n, **kw))
        self.plan_t = torch.zeros(n, **kw)
        self.plan_hold = torch.zeros(n, **kw)
        self.plan_active = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.plan_impact = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.plan_v_in, self.plan_v_out, self.plan_n = z3.clone(), z3.clone(), z3.clone()
        self.plan_v_rn = torch.zeros(n, **kw)
        self.thrust_acc = torch.full((n,), self.g, **kw)
        self.since_bounce = torch.full((n,), 1e3, **kw)
        self.track_time = torch.zeros(n, **kw)
        self.bounce_v_in, self.bounce_n = z3.clone(), z3.clone()
        self.bounce_v_rn = torch.zeros(n, **kw)
        self.bounce_pending = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.diagnostics: dict[str, torch.Tensor] = {}

    # ----------------------------------------------------------------------------------------------
    def reset(self, mask: torch.Tensor) -> None:
        """Forget the rows in (N,) bool ``mask`` (new episodes): filter, plan and bounce gain."""
        m = mask.to(self.device, torch.bool)
        self.need_init |= m
        self.gain = torch.where(m, self.g0, self.gain)
        self.plan_active &= ~m
        self.bounce_pending &= ~m
        self.since_bounce = torch.where(m, 1e3, self.since_bounce)
        self.thrust_acc = torch.where(m, self.g, self.thrust_acc)

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, 24) observations -> (N, 4) actions in [-1, 1]."""
        cfg, dt = self.cfg, self.dt
        o = obs.to(self.device, self.dtype)
        pos, rot, vel = obs_part(o, "quad_pos"), obs_part(o, "rot"), obs_part(o, "quad_vel")
        meas = obs_part(o, "ball_pos")
        if cfg.mocap_sigma > 0:
            noise = torch.randn(meas.shape, generator=self.gen, device=self.device, dtype=torch.float32)
            meas = meas + cfg.mocap_sigma * noise.to(self.dtype)
        b_z = rot[:, :, 2]

        # --- estimate ---------------------------------------------------------------------------
        self.kf.predict(dt)
        innov = (meas - self.kf.pos).norm(dim=-1)
        bounce = ~self.need_init & (innov > cfg.bounce_gate)
        self._learn_gain(bounce)
        prior = torch.where(self.plan_impact.unsqueeze(-1), self.plan_v_out, torch.zeros_like(meas))
        restart = self.need_init | bounce
        self.kf.reset(meas, restart, vel=prior - self.g * dt * 0.5 * self.ez)
        self.kf.update(meas, ~restart)
        self.track_time = torch.where(restart, 0.0, self.track_time + dt)
        self.need_init = torch.zeros_like(self.need_init)
        # a bounce ends the impact plan
        self.plan_active &= ~bounce

        # --- plan -------------------------------------------------------------------------------
        # start acceleration: where a plan is running, its own acceleration now (keeps successive plans
        # consistent, the tracker absorbs the lag); else the measured thrust axis times the last thrust
        a_meas = self.thrust_acc.unsqueeze(-1) * b_z - self.g * self.ez
        a0 = torch.where(self.plan_active.unsqueeze(-1) & cfg.plan_start_from_plan,
                         self.plan.acceleration(self.plan_t), a_meas)
        new = self.replan(pos, vel, a0)
        # rebuilding a primitive with little time left asks for huge corrections (they scale as
        # 1 / T^2): the impact plan is frozen once its primitive has less than ``freeze_time`` left
        t_left = self.plan.duration - self.plan_t
        keep = self.plan_active & self.plan_impact & ((t_left < cfg.freeze_time) | (not cfg.replan))
        self._adopt(new, ~keep)

        # --- track ------------------------------------------------------------------------------
        thrust_acc, rates = track(self.plan, self.plan_t, pos, vel, rot, cfg.tracking, self.g)
        self.thrust_acc = thrust_acc.clamp(0.0, self.task.thrust_max_acc)
        self.plan_t = self.plan_t + dt
        self.plan_active &= self.plan_t < self.plan.duration + self.plan_hold
        self.since_bounce = self.since_bounce + dt
        action = ctbr_to_action(self.thrust_acc * self.mass, rates, self.task)
        return action.to(obs.dtype)

    # ----------------------------------------------------------------------------------------------
    def _learn_gain(self, bounce: torch.Tensor) -> None:
        """Record the planned bounce at a detected bounce; later read the outgoing velocity and update G."""
        cfg = self.cfg
        self.bounce_v_in = torch.where(bounce.unsqueeze(-1), self.plan_v_in, self.bounce_v_in)
        self.bounce_n = torch.where(bounce.unsqueeze(-1), self.plan_n, self.bounce_n)
        self.bounce_v_rn = torch.where(bounce, self.plan_v_rn, self.bounce_v_rn)
        self.bounce_pending = (self.bounce_pending | (bounce & self.plan_impact))
        self.since_bounce = torch.where(bounce, 0.5 * self.dt, self.since_bounce)
        if not cfg.adapt_restitution:
            return
        ready = self.bounce_pending & (self.since_bounce >= cfg.gain_delay)
        if not bool(ready.any()):
            return
        v = self.kf.vel
        drag = cfg.drag_k * v.norm(dim=-1, keepdim=True) * v
        v_out = v + self.since_bounce.unsqueeze(-1) * (self.g * self.ez + drag)  # back to the impact
        n = self.bounce_n
        approach = self.bounce_v_rn - (self.bounce_v_in * n).sum(-1)
        measured = ((v_out - self.bounce_v_in) * n).sum(-1) / approach.clamp_min(0.5)
        ok = ready & (approach > 0.5) & (measured > 1.2) & (measured < 2.0)
        w = cfg.gain_rate
        self.gain = torch.where(ok, (1 - w) * self.gain + w * measured, self.gain)
        self.bounce_pending &= ~ready

    def replan(self, pos: torch.Tensor, vel: torch.Tensor, a0: torch.Tensor) -> dict[str, torch.Tensor]:
        """One batched replan from the drone state (N, 3) pos, vel, a0 (world) and the ball estimate:
        impact candidates, aim, primitives, feasibility, selection, and the return-to-hover plan.
        Returns the chosen plan per row (primitive fields, ``impact``, ``hold``, ``v_in``, ``v_out``,
        ``normal``, ``v_rn``); does not change the controller state except ``diagnostics``."""
        cfg, g, n = self.cfg, self.g, self.n
        k = self.heights.numel()
        bp, bv = self.kf.pos, self.kf.vel
        bp_k, bv_k = bp.unsqueeze(1), bv.unsqueeze(1)  # (N, 1, 3): the flight maths broadcasts over K
        t_hit = time_to_height(bp_k, bv_k, self.heights.expand(n, k), cfg.drag_k, g)  # (N, K)
        valid = torch.isfinite(t_hit) & (t_hit > 0.5 * self.dt)
        t_safe = torch.where(valid, t_hit, torch.ones_like(t_hit))
        p_c, v_in = ball_state_at(bp_k, bv_k, t_safe, cfg.drag_k, g)
        land_z = cfg.hover_contact_height + self.ball_r
        v_out = outgoing_velocity(p_c, self.cand_apex, torch.zeros(2, dtype=p_c.dtype, device=self.device), land_z,
                                  cfg.drag_k, g, cfg.return_gain, cfg.vxy_max)
        normal, v_rn = racket_for_bounce(v_in, v_out, self.gain.unsqueeze(-1))
        nz = normal[..., 2].clamp_min(0.3)
        p_end = p_c - (self.ball_r + self.offset) * normal
        v_end = (v_rn / nz).unsqueeze(-1) * self.ez
        a_end = g * (normal / nz.unsqueeze(-1) - self.ez)
        # the primitive ends ``hold`` s before the impact; the last stretch is flown at the impact's
        # constant thrust vector (attitude settled), which the trajectory's extension past T models
        hold = torch.minimum(torch.full_like(t_safe, cfg.hold_time), 0.5 * t_safe)
        h3 = hold.unsqueeze(-1)
        v_h = v_end - a_end * h3
        p_h = p_end - v_end * h3 + 0.5 * a_end * h3 * h3
        ex = (lambda x: x.unsqueeze(1).expand(n, k, 3))  # noqa: E731
        traj = min_jerk(ex(pos), ex(vel), ex(a0), t_safe - hold, p_h, v_h, a_end)
        ok, violation = feasible(traj, cfg.limits)
        cost = traj.cost()
        # feasible target-apex candidates first (cheapest), then feasible rescue hits (a lower apex
        # that keeps the ball in play), then the least infeasible
        usable = ok | (~self.cand_rescue & (violation <= cfg.rescue_slack))
        score = torch.where(usable, cost + 1e6 * self.cand_rescue, 1e9 * (1.0 + violation))
        score = torch.where(valid, score, torch.full_like(score, float("inf")))
        best = score.argmin(dim=1)
        pick = (lambda x: x.gather(1, best.view(-1, 1)).squeeze(1))  # noqa: E731
        pick3 = (lambda x: x.gather(1, best.view(-1, 1, 1).expand(-1, 1, 3)).squeeze(1))  # noqa: E731
        impact_traj = traj.select(best)
        t_best = pick(t_safe)
        impact = pick(valid.to(self.dtype)) > 0
        impact &= t_best <= cfg.plan_horizon
        # no hit is planned before the filter has tracked the ball for ``plan_delay`` (after a release or
        # a bounce): early estimates would send the drone the wrong way (and, open loop, fix the plan)
        delay = cfg.plan_delay if cfg.plan_delay is not None else (0.0 if cfg.replan else 0.2)
        impact &= self.track_time >= delay

        # return-to-hover: under the predicted landing point
        t_land = time_to_height(bp, bv, torch.full((n,), land_z, dtype=bp.dtype, device=self.device),
                                cfg.drag_k, g)
        t_land = torch.where(torch.isfinite(t_land) & (t_land > 0), t_land, torch.zeros_like(t_land))
        land, _ = ball_state_at(bp, bv, t_land, cfg.drag_k, g)
        hover = land.clone()
        hover[:, :2] = land[:, :2].clamp(-cfg.workspace_xy, cfg.workspace_xy)
        hover[:, 2] = cfg.hover_contact_height - self.offset
        zeros = torch.zeros_like(pos)
        hover_traj = min_jerk(pos, vel, a0, torch.full((n,), cfg.hover_time, dtype=pos.dtype,
                                                        device=self.device), hover, zeros, zeros)
        sel = impact.unsqueeze(-1)
        plan = {f: torch.where(sel if getattr(impact_traj, f).dim() == 2 else impact,
                               getattr(impact_traj, f), getattr(hover_traj, f)) for f in _PLAN_FIELDS}
        plan["impact"] = impact
        plan["hold"] = torch.where(impact, pick(hold), 0.0)
        plan["v_in"], plan["v_out"], plan["normal"] = pick3(v_in), pick3(v_out), pick3(normal)
        plan["v_rn"] = pick(v_rn)
        self.diagnostics = {"impact_mode": impact, "feasible": pick(ok.to(self.dtype)) > 0,
                            "t_impact": torch.where(impact, t_best, torch.nan), "gain": self.gain.clone(),
                            "candidates_feasible": ok.sum(1),
                            "rescue": pick(self.cand_rescue.expand(n, k).to(self.dtype)) > 0}
        return plan

    def _adopt(self, plan: dict[str, torch.Tensor], rows: torch.Tensor) -> None:
        """Replace the stored plan by ``plan`` in ``rows`` (N,) bool."""
        r3 = rows.unsqueeze(-1)
        fields = {f: torch.where(r3 if plan[f].dim() == 2 else rows, plan[f], getattr(self.plan, f))
                  for f in _PLAN_FIELDS}
        self.plan = MinJerkTrajectory(**fields)
        self.plan_t = torch.where(rows, 0.0, self.plan_t)
        self.plan_active = torch.where(rows, True, self.plan_active)
        self.plan_impact = torch.where(rows, plan["impact"], self.plan_impact)
        self.plan_hold = torch.where(rows, plan["hold"], self.plan_hold)
        for name, key in (("plan_v_in", "v_in"), ("plan_v_out", "v_out"), ("plan_n", "normal")):
            setattr(self, name, torch.where(r3, plan[key], getattr(self, name)))
        self.plan_v_rn = torch.where(rows, plan["v_rn"], self.plan_v_rn)
