"""The twin's vehicle and world: the batched simulator with the racket, airframe and battery effects.

:class:`Plant` steps N independent trials one physics sub-step (5 ms) at a time, so sensors can be
sampled at the IMU rate and commands can take effect at the sub-step they arrive in, as in the
real-time twin. Per sub-step: battery-scaled thrust -> physics (``physics.make_step`` with the
twin's parameters) -> racket-normal tilt of each new contact -> the task's hit/apex events
(``task.events.update_events``) -> the task's termination rules. Finished trials are frozen.

Effects applied here (see ``twin.config``):

* racket: sweet spot and annulus with the measured (drop-test) restitution, which the physics
  converts at each contact point (``RacketParams.restitution_meaning = "drop_test"``); per contact a
  random normal tilt t (2-D, std ``normal_tilt_deg``)
  kicks the ball by dv_n * t, dv_n = (1 + e) u_n the ball's normal velocity change of a drop-test e
  (first-order change of reflecting about the tilted normal; the drone's share of that tangential
  impulse, ~4 %, is neglected).
* vehicle: one airframe per experiment, ``perturbed_vehicle`` (mass, inertia, T_m, per-rotor k_f, random
  and fixed offsets);
  the policy's action mapping keeps the nominal mass (the runtime does not know the true one).
* battery: the commanded collective thrust is scaled by ``BatteryEffects.thrust_scale(t)``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch

from jugglerl.deploy.lcp import MODE_HOVER, CommandMsg
from jugglerl.estimation.drone_filter import quat_conj, quat_log, quat_mul
from jugglerl.params import QuadParams, SimParams
from jugglerl.physics import make_step
from jugglerl.physics.state import SimState
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import sample_initial_state
from jugglerl.task.events import HitTracker, StepEvents, update_events
from jugglerl.task.terminations import termination_causes as task_termination_causes
from jugglerl.twin.config import THRUST_SPREAD_PATTERN, TwinConfig

END_REASONS = ("ball_dropped", "ball_out", "drone_out", "wrong_hit", "non_finite", "battery_empty", "trial_cap")
"""Why a trial ended: the task's termination causes, the battery, or the trial cap."""


def perturbed_vehicle(cfg: TwinConfig, quad: QuadParams, seed: int) -> QuadParams:
    """The experiment's airframe: ``quad`` with mass, inertia, T_m and per-rotor k_f drawn from ``seed``, then
    the fixed factors (``mass_scale``, ``motor_time_constant_scale``, ``thrust_spread_pattern``) applied."""
    v = cfg.vehicle
    if not v.enabled:
        return quad
    rng = np.random.default_rng([seed, 0x7E1C])

    def factor(sigma: float, size: int | None = None) -> np.ndarray | float:
        return np.clip(1.0 + sigma * rng.standard_normal(size), 0.5, 1.5)

    spread = factor(v.thrust_spread_rel_sigma, 4)
    mass = quad.mass * float(factor(v.mass_rel_sigma))
    inertia = tuple(float(j * f) for j, f in zip(quad.inertia, factor(v.inertia_rel_sigma, 3), strict=True))
    t_m = quad.motor_time_constant * float(factor(v.motor_time_constant_rel_sigma))
    rotors = tuple(float(f) for f in spread)
    # the fixed offsets (VehicleEffects): applied only when set, so the default airframe is untouched
    if v.mass_scale != 1.0:
        mass *= v.mass_scale
    if v.motor_time_constant_scale != 1.0:
        t_m *= v.motor_time_constant_scale
    if v.thrust_spread_pattern:
        rotors = tuple(f * (1.0 + v.thrust_spread_pattern * p) for f, p in zip(rotors, THRUST_SPREAD_PATTERN,
                                                                                 strict=True))
    return replace(quad, mass=mass, inertia=inertia, motor_time_constant=t_m, rotor_thrust_scale=rotors)


def twin_sim(cfg: TwinConfig, task: TaskConfig, seed: int) -> SimParams:
    """The true physics of the twin (racket + airframe), stepped one sub-step per call."""
    sim = task.sim
    r = cfg.racket
    if r.enabled:  # the physics converts drop-test values itself (RacketParams.restitution_meaning)
        meaning = "drop_test" if r.measured_on_free_drone else "intrinsic"
        sim = replace(sim, racket=replace(sim.racket, sweet_radius=r.sweet_radius, outer_radius=r.outer_radius,
                                          e_sweet=r.e_sweet_measured, e_outer=r.e_outer_measured,
                                          restitution_meaning=meaning))
    sim = replace(sim, quad=perturbed_vehicle(cfg, sim.quad, seed))
    return replace(sim, control_dt=sim.dt)


def termination_causes(task: TaskConfig, state: SimState, ev: StepEvents) -> dict[str, torch.Tensor]:
    """The task's own termination rules (``task.terminations``, the env's), cause -> (N,) bool."""
    return task_termination_causes(task, state, ev)


def hover_rates(quat: np.ndarray, target: np.ndarray, hover_gain: float, rate_max: float) -> np.ndarray:
    """The flight controller's attitude hold: (k, 3) body rates = gain * Log(q^-1 q_target), clipped to
    ``rate_max``, for (k, 4) attitudes ``quat`` and targets ``target`` (w, x, y, z)."""
    rates = hover_gain * quat_log(quat_mul(quat_conj(np.asarray(quat, float)), np.asarray(target, float)))
    return np.clip(rates, -rate_max, rate_max)


def flight_controller_command(cmd: CommandMsg, quat: np.ndarray, hover_gain: float, rate_max: float) -> list[float]:
    """What the flight controller flies for a runtime command: [thrust N, body rates rad/s].

    CTBR passes through; ``MODE_HOVER`` holds the commanded attitude (:func:`hover_rates`) at the
    commanded thrust. ``quat``: (4,) the vehicle's attitude (w, x, y, z).
    """
    if cmd.mode != MODE_HOVER:
        return [cmd.thrust, *cmd.rates]
    return [cmd.thrust, *hover_rates(np.asarray(quat, float)[None], np.asarray(cmd.quat, float)[None], hover_gain,
                                     rate_max)[0].tolist()]


class Plant:
    """N trials of the twin world (see module docstring).

    Args:
        cfg: twin config. task: the experiment's task (windows, release range, ball) at control rate.
        n: trials. seed: initial states and racket tilts; ``vehicle_seed`` the airframe (default ``seed``).
        start_tasks: optional (n,) per-trial task whose release (``release_height``, ``dr.ball_z``) the trial
            starts from; each must equal ``task`` in everything else (settings that differ only in the
            release height run as one batch).
    """

    def __init__(self, cfg: TwinConfig, task: TaskConfig, n: int, seed: int, vehicle_seed: int | None = None,
                 start_tasks: list[TaskConfig] | None = None) -> None:
        self.cfg, self.task, self.n = cfg, task, n
        self.sim = twin_sim(cfg, task, seed if vehicle_seed is None else vehicle_seed)
        sub = task.sim.substeps
        self.sub_task = replace(task, sim=self.sim, min_steps_between_hits=task.min_steps_between_hits * sub)
        self.dt = self.sim.dt
        self._physics = make_step(self.sim)
        self.gen = torch.Generator().manual_seed(int(seed))
        # the twin models the racket and the airframe itself: no task randomisation of them on top
        reset_task = replace(self.sub_task, dr=replace(task.dr, restitution=(), ball_mass=(), motor_time_constant=(),
                                                       thrust_scale=()))
        self.state = sample_initial_state(reset_task, n, self.gen, torch.device("cpu"))
        if start_tasks is not None:
            if len(start_tasks) != n:
                raise ValueError(f"Plant: start_tasks has {len(start_tasks)} entries for {n} trials")
            for other in {id(t): t for t in start_tasks}.values():
                if other == task:
                    continue
                same_release = replace(other, release_height=task.release_height,
                                       dr=replace(other.dr, ball_z=task.dr.ball_z))
                if same_release != task:
                    raise ValueError("Plant: start_tasks may differ from the task only in release_height and "
                                     "dr.ball_z")
                mask = torch.tensor([t is other for t in start_tasks])
                start = replace(reset_task, release_height=other.release_height,
                                dr=replace(reset_task.dr, ball_z=other.dr.ball_z))
                self.state = self.state.where(mask, sample_initial_state(start, n, self.gen, torch.device("cpu")))
        self.initial = self.state.clone()
        self.tracker = HitTracker.initial(n, torch.device("cpu"))
        self.t = 0.0
        self.done = torch.zeros(n, dtype=torch.bool)
        self.end: list[str] = [""] * n
        self.end_t = [math.nan] * n
        self.counts = torch.zeros(3, n, dtype=torch.long)
        """(3, N): successful hits, hits, contacts of each trial."""
        self._tilt = math.radians(cfg.racket.normal_tilt_deg) if cfg.racket.enabled else 0.0
        # the ball's normal velocity change per unit approach speed is (1 + e) for drop-test restitution
        # (the physics picks the impulse so), (1 + e) / (1 + mu) for an intrinsic e
        drop = self.sim.racket.restitution_meaning == "drop_test" or not self.sim.ball_reaction
        self._mu = 0.0 if drop else self.sim.ball.mass / self.sim.quad.mass
        self.last_contacts = None
        self.last_events: StepEvents | None = None

    def step(self, command: torch.Tensor, end_now: torch.Tensor | None = None,
             end_reason: str = "ball_dropped") -> torch.Tensor:
        """Advance every trial by one sub-step with (N, 4) CTBR ``command``; returns (N,) bool newly ended.
        ``end_now`` (N,) bool: trials that end after this sub-step as ``end_reason`` unless the task's rules
        end them first (the runtime's fail-safe finished its hold)."""
        scale = self.cfg.battery.thrust_scale(self.t)
        cmd = command if scale == 1.0 else command * torch.tensor([scale, 1.0, 1.0, 1.0])
        prev = self.state
        state, contacts = self._physics(prev, cmd)
        if self._tilt > 0 and bool(contacts.any.any()):
            state = self._tilt_kick(state, contacts)
        self.tracker, ev = update_events(self.tracker, contacts, prev.ball_pos, prev.ball_vel, state.ball_vel,
                                         self.sub_task)
        self.t += self.dt
        live = ~self.done
        self.counts += torch.stack((ev.success, ev.hit, ev.contact)) & live
        causes = termination_causes(self.sub_task, state, ev)
        new = torch.zeros(self.n, dtype=torch.bool)
        fired = torch.stack(list(causes.values())) & live
        if bool(fired.any()):
            for name, m in zip(causes, fired, strict=True):
                for i in (m & ~new).nonzero().flatten().tolist():
                    self.end[i], self.end_t[i] = name, self.t
                new |= m
        if end_now is not None and bool(end_now.any()):
            for i in (end_now & live & ~new).nonzero().flatten().tolist():
                self.end[i], self.end_t[i] = end_reason, self.t
            new |= end_now & live
        if self.cfg.battery.enabled and self.t >= self.cfg.battery.flight_time_s - 1e-9:
            new = self._end_all(new, live, "battery_empty")
        if self.t >= self.cfg.trial_cap_s - 1e-9:
            new = self._end_all(new, live, "trial_cap")
        if bool(new.any()):
            self.done |= new
            state = state.where(new, self.initial)  # ended trials restart from rest (never NaN); not counted
        self.state = state
        self.last_contacts, self.last_events = contacts, ev
        return new

    @property
    def successful_hits(self) -> torch.Tensor:
        """(N,) int64 successful hits so far."""
        return self.counts[0]

    @property
    def hits(self) -> torch.Tensor:
        """(N,) int64 counted hits so far."""
        return self.counts[1]

    @property
    def contacts(self) -> torch.Tensor:
        """(N,) int64 racket contacts so far."""
        return self.counts[2]

    def _end_all(self, new: torch.Tensor, live: torch.Tensor, reason: str) -> torch.Tensor:
        for i in (live & ~new).nonzero().flatten().tolist():
            self.end[i], self.end_t[i] = reason, self.t
        return new | live

    def _tilt_kick(self, state: SimState, contacts) -> SimState:
        hit = contacts.contact[:, 0]
        u_n, e = contacts.relative_speed[:, 0], contacts.restitution[:, 0]
        q = state.quat
        w, x, y, z = q.unbind(-1)
        ex = torch.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), -1)  # body x in world
        ey = torch.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), -1)  # body y in world
        g = torch.randn(self.n, 2, generator=self.gen) * self._tilt
        tilt = g[:, :1] * ex + g[:, 1:] * ey
        kick = ((1.0 + e) * u_n / (1.0 + self._mu) * hit.to(u_n.dtype)).unsqueeze(-1) * tilt
        return state.replace(ball_vel=state.ball_vel + kick)
