"""Lockstep twin runs: N trials in simulated time, batched, through the deployment runtime's own code.

The trials are the vehicles of one batch (vehicle i = trial i): one :class:`twin.plant.Plant` (physics),
one :class:`twin.sensing.SensorSuite` (sensors and the deployment's filters, ``DroneFilterBank`` /
``BallTrackerBank``), one :class:`twin.sensing.ChannelBank` (state transport) and one
``deploy.runtime.ControlBank`` (failsafe checks, observation builder, policy, action mapping: per vehicle
the code ``jugglerl deploy run``'s ``Runtime.cycle`` runs for its one vehicle). A shared ONNX policy
is called once per sub-step on the trials that tick; per-trial policies (stateful controllers such as
MBPP) are called trial by trial. Timing per trial:

* physics and IMU every 5 ms sub-step; mocap at 120 Hz; the estimator publishes every sub-step;
* the runtime ticks every 20 ms at a random clock phase, on the newest state that has arrived;
* its command reaches the flight controller after ``compute_s + command_latency_s`` (plus U[0,
  ``compute_jitter_s``] per cycle, drawn only when the jitter is > 0) and is flown from
  the next sub-step boundary (``twin.plant.flight_controller_command``; hover mode holds attitude).
  With the transport off, ticks lie on the sub-step grid and commands are flown at once (the
  simulator env's timing, so the ``ideal`` twin is the simulator behind the runtime).

Before the ball is released the world is frozen for ``sensing.warmup_s`` (ball held, drone hovering)
while the filters settle and the runtime starts, as the real-time twin does. A trial ends on the
task's termination rules, an empty battery, or the trial cap; a trial whose runtime fail-safe latched
(``deploy.safety``) also ends, as ``ball_dropped``, when the fail-safe's hold ends (``hold_s`` later).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from jugglerl.deploy.lcp import MODE_CTBR
from jugglerl.deploy.runtime import ControlBank, RuntimeConfig, check_action_mapping
from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import TwinConfig
from jugglerl.twin.plant import Plant, hover_rates
from jugglerl.twin.sensing import ChannelBank, SensorSuite, VehicleStreams

CONTROL_PERIOD_S = 0.02
"""The runtime's period (50 Hz)."""


@dataclass
class TrialResult:
    """One trial until failure (the JSON record of a trial)."""

    successful_hits: int
    """Hits whose next apex was inside the apex window (the paper's count)."""
    hits: int
    """Counted racket hits (contact window and gates), successful or not."""
    contacts: int
    """All ball-racket contacts."""
    seconds: float
    """Simulated flight time from the release to the end, s."""
    end: str
    """Why it ended (``twin.plant.END_REASONS``)."""
    release_height: float
    """Ball release height, m."""
    mean_ball_xy_m: float
    """Mean horizontal distance of the ball from the origin over the trial (paper: 0.129 m), m."""
    apex_z: list[float] = field(default_factory=list)
    """Apex heights after counted hits, m."""
    contact_xy: list[tuple[float, float]] = field(default_factory=list)
    """Racket coordinates (body x, y from the racket centre) of the counted hits, m."""
    failsafe: dict[str, int] = field(default_factory=dict)
    """Runtime failsafe cycles by reason."""
    state_age_ms_p50: float = math.nan
    """Median age of the state the runtime acted on, ms."""
    state_age_ms_p99: float = math.nan
    """99th percentile of that age, ms."""
    trajectory: dict[str, list] | None = None
    """With ``record``: t (s), drone and ball positions (T, 3) at 50 Hz, true state."""
    safety_trigger: str | None = None
    """The runtime fail-safe's trigger (``deploy.safety.SAFETY_TRIGGERS``) if it latched, else None."""
    safety_t_s: float | None = None
    """When it latched, s after the release (None: it did not)."""

    def summary(self) -> dict:
        """The record without the long lists."""
        d = {k: v for k, v in self.__dict__.items() if k not in ("apex_z", "contact_xy", "trajectory")}
        d["apexes"] = len(self.apex_z)
        return d


class ControllerPolicy:
    """A ``controllers.Controller`` for one vehicle, callable like ``deploy.export.OnnxPolicy``."""

    def __init__(self, controller) -> None:
        self.controller = controller
        self.meta: dict[str, str] = {}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.controller.act(torch.from_numpy(np.asarray(obs, np.float32))).numpy()

    def reset(self) -> None:
        from jugglerl.controllers import reset_controller

        reset_controller(self.controller, torch.ones(1, dtype=torch.bool))


PolicyFactory = Callable[[int], object]
"""trial index -> the runtime's policy (``OnnxPolicy`` or ``ControllerPolicy``)."""


def run_lockstep(cfg: TwinConfig, task: TaskConfig, make_policy: PolicyFactory, n: int, seed: int = 0,
                 vehicle_seed: int | None = None, record: bool = False,
                 progress: Callable[[dict], None] | None = None,
                 start_tasks: list[TaskConfig] | None = None) -> list[TrialResult]:
    """Run ``n`` trials until failure (see module docstring); ``progress`` gets a dict per event.
    ``start_tasks``: per-trial release settings in one batch (``twin.plant.Plant``)."""
    log = logging.getLogger("jugglerl.deploy")
    level = log.level
    log.setLevel(logging.ERROR)  # the runtimes' failsafe messages: counted per trial instead
    try:
        return _run(cfg, task, make_policy, n, seed, vehicle_seed, record, progress, start_tasks)
    finally:
        log.setLevel(level)


def _run(cfg: TwinConfig, task: TaskConfig, make_policy: PolicyFactory, n: int, seed: int,
         vehicle_seed: int | None, record: bool, progress: Callable[[dict], None] | None,
         start_tasks: list[TaskConfig] | None = None) -> list[TrialResult]:
    plant = Plant(cfg, task, n, seed, vehicle_seed, start_tasks)
    dt, sub = plant.dt, task.sim.substeps
    rng = np.random.default_rng([seed, 0x10C5])
    seeds = [int(s) for s in rng.integers(0, 2**31, n)]
    channels = ChannelBank(cfg.transport, n, seeds, dt, drain_s=CONTROL_PERIOD_S)
    policies = [make_policy(i) for i in range(n)]
    shared = all(p is policies[0] for p in policies)
    for pol in ({id(p): p for p in policies}).values():
        if hasattr(pol, "session"):  # an OnnxPolicy: its stored action mapping must be the task's
            check_action_mapping(pol, task)
        if hasattr(pol, "reset"):
            pol.reset()
    core = ControlBank(policies[0], task, RuntimeConfig(stale_after=cfg.stale_after_s, safety=cfg.safety), n,
                       vehicle_policies=None if shared else policies)
    hover = task.sim.quad.mass * task.sim.quad.gravity
    command = np.tile(np.array([hover, 0.0, 0.0, 0.0]), (n, 1))
    # what each flight controller flies: the last command that reached it (mode, thrust, rates, target)
    fl_mode = np.full(n, MODE_CTBR)
    fl_target = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n, 1))
    pending: list[deque] = [deque() for _ in range(n)]
    head_due = np.full(n, np.iinfo(np.int64).max)
    warm = int(round(cfg.sensing.warmup_s / dt)) if cfg.sensing.enabled else 0
    sensors = SensorSuite(cfg.sensing, n, seeds, dt, task.sim.quad.gravity, t_start=-warm * dt)
    phases = rng.uniform(0.0, CONTROL_PERIOD_S, n)
    compute_jitter = None
    if cfg.transport.enabled:
        delay = cfg.transport.compute_s + cfg.transport.command_latency_s
        if cfg.transport.compute_jitter_s > 0:  # its own stream: runs without jitter draw nothing new
            compute_jitter = VehicleStreams(seeds, 0xC0DE, 1, normal=False)
    else:  # no transport: ticks on the sub-step grid and commands flown at once, as in the simulator's env
        delay, phases = 0.0, np.zeros(n)
    next_tick = -warm * dt + phases
    ages: list[list[float]] = [[] for _ in range(n)]
    release = plant.state.ball_pos[:, 2].tolist()
    xy_sum, xy_cnt = torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64)
    apexes: list[list[float]] = [[] for _ in range(n)]
    hits_xy: list[list[tuple[float, float]]] = [[] for _ in range(n)]
    frames: list[tuple[float, torch.Tensor, torch.Tensor, np.ndarray]] = []
    rate_max = task.rate_max
    no_rejects = np.zeros(n, dtype=np.int64)
    latch_t = np.full(n, math.inf)  # when each trial's fail-safe latched, s (inf: not)
    hold_s = cfg.safety.hold_s
    j = -warm
    active = np.arange(n)
    if not cfg.sensing.enabled:  # the true initial state is there at once
        channels.send(sensors.step(j * dt - dt, plant.state, plant.state, active))
    wall0, last_report = time.time(), 0.0
    while active.size:
        t0 = j * dt
        ticking = active[next_tick[active] <= t0 + 1e-12]
        if ticking.size:  # the runtimes whose 50 Hz deadline falls in this sub-step
            tick = next_tick[ticking]
            channels.deliver(ticking, tick)
            seq = channels.latest_seq[ticking]
            values = sensors.read(channels.latest_values[ticking], channels.latest_ball_t[ticking],
                                  channels.latest_stamp_ns[ticking] * 1e-9)
            d = core.decide(ticking, np.round(tick * 1e9).astype(np.int64), seq, channels.latest_rx_ns[ticking],
                            channels.latest_stamp_ns[ticking], values, no_rejects[: ticking.size],
                            ball_age_s=tick - channels.latest_ball_t[ticking])
            for k, i in enumerate(ticking.tolist()):
                if d.safety[k] is not None and not math.isfinite(latch_t[i]):
                    latch_t[i] = core.safety.latch_ns[i] * 1e-9
            late = delay
            if compute_jitter is not None:
                late = delay + cfg.transport.compute_jitter_s * compute_jitter.take(ticking)[:, 0]
            due = np.ceil((tick + late) / dt - 1e-9).astype(np.int64)
            for k, i in enumerate(ticking.tolist()):
                if seq[k] >= 0:
                    ages[i].append(float(d.age_s[k]))
                pending[i].append((int(due[k]), int(d.mode[k]), d.thrust[k], d.rates[k], d.quat[k]))
                head_due[i] = pending[i][0][0]
            next_tick[ticking] = tick + CONTROL_PERIOD_S
        arrived = active[head_due[active] <= j]
        for i in arrived.tolist():  # commands reaching the flight controllers now
            q = pending[i]
            while q and q[0][0] <= j:
                _, fl_mode[i], thrust, rates, fl_target[i] = q.popleft()
                command[i, 0], command[i, 1:] = thrust, rates
            head_due[i] = q[0][0] if q else np.iinfo(np.int64).max
        held = active[fl_mode[active] != MODE_CTBR]
        if held.size:  # hover: the flight controller closes the attitude loop
            quats = plant.state.quat.double().numpy()[held]
            command[held, 1:] = hover_rates(quats, fl_target[held], cfg.hover_gain, rate_max)
        prev = plant.state
        if j >= 0:
            end_now = None
            if np.isfinite(latch_t).any():  # the fail-safe's hold is over: the trial's juggling ended
                end_now = torch.from_numpy(t0 + dt >= latch_t + hold_s - 1e-9)
            ended = plant.step(torch.from_numpy(command).float(), end_now)
            state = plant.state
            ev, con = plant.last_events, plant.last_contacts
            marks = ev.scored_apex | ev.hit
            if bool(marks.any()):
                for i in marks.nonzero().flatten().tolist():
                    if bool(ev.scored_apex[i]):
                        apexes[i].append(float(ev.apex_z[i]))
                    if bool(ev.hit[i]):
                        hits_xy[i].append((float(con.position[i, 0, 0]), float(con.position[i, 0, 1])))
            any_ended = bool(ended.any())
            # where a trial just ended, ``state`` is its restart: sample its last state from ``prev``
            if (j + 1) % sub == 0:
                src = state if not any_ended else state.where(ended, prev)
                live = (~plant.done | ended).to(torch.float64)
                xy_sum += src.ball_pos[:, :2].norm(dim=-1).double() * live
                xy_cnt += live
                if record:
                    frames.append((round(t0 + dt, 6), src.pos.clone(), src.ball_pos.clone(), active.copy()))
            if any_ended:
                gone = ended.nonzero().flatten().numpy()
                active = active[~np.isin(active, gone)]
                if progress is not None:
                    for i in sorted(gone.tolist()):
                        progress({"event": "trial_end", "trial": i, "n": n, "hits": int(plant.successful_hits[i]),
                                  "end": plant.end[i], "seconds": plant.end_t[i], "finished": n - active.size,
                                  "hits_so_far": int(plant.successful_hits.sum())})
        else:
            state = prev
        channels.send(sensors.step(t0, prev, state, active))
        j += 1
        if progress is not None and plant.t - last_report >= 30.0:
            last_report = plant.t
            progress({"event": "tick", "t": plant.t, "n": n, "finished": n - active.size,
                      "hits_so_far": int(plant.successful_hits.sum()), "wall_s": time.time() - wall0})
    out = []
    for i in range(n):
        a = np.asarray(ages[i]) * 1e3
        traj = None
        if record:
            mine = [(t, p[i].tolist(), b[i].tolist()) for t, p, b, act in frames if i in act]
            traj = {"t": [m[0] for m in mine], "drone": [m[1] for m in mine], "ball": [m[2] for m in mine]}
        out.append(TrialResult(
            successful_hits=int(plant.successful_hits[i]), hits=int(plant.hits[i]),
            contacts=int(plant.contacts[i]), seconds=float(plant.end_t[i]), end=plant.end[i],
            release_height=float(release[i]), mean_ball_xy_m=float(xy_sum[i] / max(float(xy_cnt[i]), 1.0)),
            apex_z=apexes[i], contact_xy=hits_xy[i],
            failsafe={k: v for k, v in core.failsafe_counts(i).items() if v},
            state_age_ms_p50=float(np.percentile(a, 50)) if a.size else math.nan,
            state_age_ms_p99=float(np.percentile(a, 99)) if a.size else math.nan,
            trajectory=traj, safety_trigger=core.safety.trigger[i],
            safety_t_s=float(latch_t[i]) if math.isfinite(latch_t[i]) else None))
    return out
