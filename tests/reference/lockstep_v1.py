"""(Reference: the implementation before the batched one.)

Lockstep twin runs: N trials in simulated time, batched, through the deployment runtime's own code.

Each trial has its own ``deploy.runtime.Runtime`` (observation builder, policy, action mapping and
failsafe exactly as ``jugglerl deploy run`` runs them; ``Runtime.cycle`` is called at simulated
times), its own estimators and its own state channel; the physics of all trials is one batched
:class:`twin.plant.Plant`. Timing per trial:

* physics and IMU every 5 ms sub-step; mocap at 120 Hz; the estimator publishes every sub-step;
* the runtime ticks every 20 ms at a random clock phase, on the newest state that has arrived;
* its command reaches the flight controller after ``compute_s + command_latency_s`` and is flown from
  the next sub-step boundary (``twin.plant.flight_controller_command``; hover mode holds attitude).
  With the transport off, ticks lie on the sub-step grid and commands are flown at once (the
  simulator env's timing, so the ``ideal`` twin is the simulator behind the runtime).

Before the ball is released the world is frozen for ``sensing.warmup_s`` (ball held, drone hovering)
while the filters settle and the runtime starts, as the real-time twin does. A trial ends on the
task's termination rules, an empty battery, or the trial cap.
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

from jugglerl.deploy.lcp import MODE_CTBR, CommandMsg
from jugglerl.deploy.runtime import Runtime, RuntimeConfig
from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import TwinConfig
from jugglerl.twin.plant import Plant, flight_controller_command
from tests.reference.sensing_v1 import Channel, SensorSuite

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

    def summary(self) -> dict:
        """The record without the long lists."""
        d = {k: v for k, v in self.__dict__.items() if k not in ("apex_z", "contact_xy", "trajectory")}
        d["apexes"] = len(self.apex_z)
        return d


class _Sink:
    """The runtime's command sink: the lockstep loop takes the command from ``cycle``'s return value."""

    def send(self, cmd: CommandMsg) -> None:
        pass

    def close(self) -> None:
        pass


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
                 progress: Callable[[dict], None] | None = None) -> list[TrialResult]:
    """Run ``n`` trials until failure (see module docstring); ``progress`` gets a dict per event."""
    log = logging.getLogger("jugglerl.deploy")
    level = log.level
    log.setLevel(logging.ERROR)  # the runtimes' failsafe messages: counted per trial instead
    try:
        return _run(cfg, task, make_policy, n, seed, vehicle_seed, record, progress)
    finally:
        log.setLevel(level)


def _run(cfg: TwinConfig, task: TaskConfig, make_policy: PolicyFactory, n: int, seed: int,
         vehicle_seed: int | None, record: bool, progress: Callable[[dict], None] | None) -> list[TrialResult]:
    plant = Plant(cfg, task, n, seed, vehicle_seed)
    dt, sub = plant.dt, task.sim.substeps
    rng = np.random.default_rng([seed, 0x10C5])
    seeds = [int(s) for s in rng.integers(0, 2**31, n)]
    channels = [Channel(cfg.transport, np.random.default_rng([s, 0xC4A7])) for s in seeds]
    rcfg = RuntimeConfig(stale_after=cfg.stale_after_s)
    runtimes = []
    for i in range(n):
        pol = make_policy(i)
        check = hasattr(pol, "session")
        rt = Runtime(pol, channels[i], _Sink(), task, RuntimeConfig(stale_after=rcfg.stale_after, check_mapping=check))
        if hasattr(pol, "reset"):
            pol.reset()  # forget the runtime's warm-up call
        runtimes.append(rt)
    hover = task.sim.quad.mass * task.sim.quad.gravity
    command = np.tile(np.array([hover, 0.0, 0.0, 0.0]), (n, 1))
    flown: list[CommandMsg] = [CommandMsg(hover, (0.0, 0.0, 0.0))] * n
    pending: list[deque] = [deque() for _ in range(n)]
    warm = int(round(cfg.sensing.warmup_s / dt)) if cfg.sensing.enabled else 0
    sensors = SensorSuite(cfg.sensing, n, seeds, dt, task.sim.quad.gravity, t_start=-warm * dt)
    phases = rng.uniform(0.0, CONTROL_PERIOD_S, n)
    if cfg.transport.enabled:
        delay = cfg.transport.compute_s + cfg.transport.command_latency_s
    else:  # no transport: ticks on the sub-step grid and commands flown at once, as in the simulator's env
        delay, phases = 0.0, np.zeros(n)
    next_tick = [-warm * dt + float(p) for p in phases]
    ages: list[list[float]] = [[] for _ in range(n)]
    release = plant.state.ball_pos[:, 2].tolist()
    xy_sum, xy_cnt = torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64)
    apexes: list[list[float]] = [[] for _ in range(n)]
    hits_xy: list[list[tuple[float, float]]] = [[] for _ in range(n)]
    traj = [{"t": [], "drone": [], "ball": []} for _ in range(n)] if record else None
    rate_max = task.rate_max
    j = -warm
    if not cfg.sensing.enabled:  # the true initial state is there at once
        for i, p in enumerate(sensors.step(j * dt - dt, plant.state, plant.state, list(range(n)))):
            channels[i].send(j * dt, p)
    wall0, last_report = time.time(), 0.0
    active = list(range(n))
    while active:
        t0 = j * dt
        for i in active:
            while next_tick[i] <= t0 + 1e-12:
                tick = next_tick[i]
                channels[i].deliver(tick)
                cmd, row = runtimes[i].cycle(now_ns=int(round(tick * 1e9)))
                if row["state_age_s"] is not None:
                    ages[i].append(row["state_age_s"])
                pending[i].append((math.ceil((tick + delay) / dt - 1e-9), cmd))
                next_tick[i] = tick + CONTROL_PERIOD_S
        quats = None
        for i in active:
            q = pending[i]
            changed = False
            while q and q[0][0] <= j:
                flown[i] = q.popleft()[1]
                changed = True
            if flown[i].mode != MODE_CTBR:  # hover: the flight controller closes the attitude loop
                quats = plant.state.quat.double().numpy() if quats is None else quats
                command[i] = flight_controller_command(flown[i], quats[i], cfg.hover_gain, rate_max)
            elif changed:
                command[i] = (flown[i].thrust, *flown[i].rates)
        prev = plant.state
        if j >= 0:
            ended = plant.step(torch.from_numpy(command).float())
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
                    for i in active:
                        traj[i]["t"].append(round(t0 + dt, 6))
                        traj[i]["drone"].append(src.pos[i].tolist())
                        traj[i]["ball"].append(src.ball_pos[i].tolist())
            if any_ended:
                gone = set(ended.nonzero().flatten().tolist())
                active = [i for i in active if i not in gone]
                if progress is not None:
                    for i in sorted(gone):
                        progress({"event": "trial_end", "trial": i, "n": n, "hits": int(plant.successful_hits[i]),
                                  "end": plant.end[i], "seconds": plant.end_t[i], "finished": n - len(active),
                                  "hits_so_far": int(plant.successful_hits.sum())})
        else:
            state = prev
        t1 = t0 + dt
        published = sensors.step(t0, prev, state, active)
        for i, p in zip(active, published, strict=True):
            channels[i].send(t1, p)
        j += 1
        if progress is not None and plant.t - last_report >= 30.0:
            last_report = plant.t
            progress({"event": "tick", "t": plant.t, "n": n, "finished": n - len(active),
                      "hits_so_far": int(plant.successful_hits.sum()), "wall_s": time.time() - wall0})
    out = []
    for i in range(n):
        a = np.asarray(ages[i]) * 1e3
        out.append(TrialResult(
            successful_hits=int(plant.successful_hits[i]), hits=int(plant.hits[i]),
            contacts=int(plant.contacts[i]), seconds=float(plant.end_t[i]), end=plant.end[i],
            release_height=float(release[i]), mean_ball_xy_m=float(xy_sum[i] / max(float(xy_cnt[i]), 1.0)),
            apex_z=apexes[i], contact_xy=hits_xy[i],
            failsafe={k: v for k, v in runtimes[i].failsafe_counts.items() if v},
            state_age_ms_p50=float(np.percentile(a, 50)) if a.size else math.nan,
            state_age_ms_p99=float(np.percentile(a, 99)) if a.size else math.nan,
            trajectory=traj[i] if record else None))
    return out
