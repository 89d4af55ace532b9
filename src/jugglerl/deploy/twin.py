"""The real-time twin loop, and the simulated vehicle it paces: the batched simulator (one env) behind LCP.

:func:`run_paced` is the one real-time loop of every twin (this module's :class:`SimVehicle`, ``jugglerl
deploy twin``, and ``twin.realtime.RealtimeTwin``, ``deploy twin --twin``): before the first command the
world is frozen (the twin publishes its initial state every sub-step), so the runtime can start first or
second; then sub-step k runs at deadline ``t0 + k * wall_dt`` on the monotonic clock (no drift), and
between deadlines the command socket is drained, so each sub-step flies the newest command.

:class:`SimVehicle`: its sockets are opened through :mod:`jugglerl.deploy.endpoints` with a
``LinkSecurity``, so its command port takes commands only from allowed addresses, tagged under the
pre-shared key (or signed, for ``mavlink://``). Every physics sub-step (5 ms) it takes the newest
command, steps the physics by one sub-step with it and sends the true state as LCP STATE (or, for the
transport comparison, as baseline JSON over TCP); the frozen world holds the ball at its release point. A
``MODE_HOVER`` command is flown as the flight controller would: body rates from the attitude error
(``hover_gain`` * Log(q^-1 q_target)) at the commanded thrust. Hits and successful hits are counted
with the task's own event logic; the run ends at ``seconds``, or at the task's own termination
rules (``task.terminations``: ball dropped or out, drone out, non-finite state; wrong hits are
counted, not ended on).
"""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import torch

from jugglerl.deploy.endpoints import Source, open_command_source, open_state_sink
from jugglerl.deploy.lcp import MODE_HOVER, StateMsg
from jugglerl.deploy.security import LinkSecurity
from jugglerl.estimation.drone_filter import quat_conj, quat_log, quat_mul
from jugglerl.physics import make_step, reset
from jugglerl.task.config import TaskConfig
from jugglerl.task.events import HitTracker, update_events
from jugglerl.task.terminations import first_cause, termination_causes


@dataclass(frozen=True)
class PacedRun:
    """How a :func:`run_paced` run went."""

    t0: float
    """Monotonic time of the first command (the run's start), s."""
    late_steps: int
    """Sub-steps that ended more than one ``wall_dt`` after their deadline."""


def run_paced(rx: Source, wall_dt: float, steps: int, start_timeout: float, frozen: Callable[[], None],
              step: Callable[[int], bool]) -> PacedRun:
    """The real-time twin loop (module docstring) on command source ``rx``.

    Frozen world: until ``rx`` holds a command, call ``frozen()`` (publish the held state), then wait up to
    ``wall_dt`` s for commands; ValueError if none came within ``start_timeout`` s. Then for sub-step
    k = 1..``steps``: ``step(k)`` steps the world with ``rx.latest`` (and publishes it) and returns True to
    end the run; the loop then drains ``rx`` until the deadline ``t0 + k * wall_dt``.
    """
    give_up = time.monotonic() + start_timeout
    while rx.latest is None:  # frozen world: publish the held state until commanded
        frozen()
        select.select([rx], [], [], wall_dt)
        rx.drain()
        if time.monotonic() > give_up:
            raise ValueError(f"twin: no command within {start_timeout} s")
    t0 = time.monotonic()
    late = 0
    for k in range(1, steps + 1):
        if step(k):
            break
        deadline = t0 + k * wall_dt
        if time.monotonic() > deadline + wall_dt:
            late += 1
        while (timeout := deadline - time.monotonic()) > 0:
            if select.select([rx], [], [], timeout)[0]:
                rx.drain()
        rx.drain()
    return PacedRun(t0, late)


@dataclass(frozen=True)
class SimVehicleConfig:
    """The simulated vehicle's task, timing and length (``jugglerl deploy twin`` without ``--twin``)."""

    preset: str = "real"
    """Task preset (physics, windows)."""
    seconds: float = 20.0
    """Simulated (= wall-clock) seconds to run after the first command."""
    release_height: float | None = None
    """Ball release height, m (None: the preset's nominal height)."""
    hover_gain: float = 4.0
    """Attitude error -> body rate gain in hover mode, 1/s."""
    start_timeout: float = 30.0
    """Give up if no command arrives within this many seconds."""
    continuous: bool = False
    """When the ball drops or leaves, or the drone leaves the workspace, release a new ball and go on
    (counted in ``episode_ends``) instead of ending the run (the soak benchmark)."""

    def __post_init__(self) -> None:
        if not 0 < self.seconds < math.inf:
            raise ValueError(f"SimVehicleConfig.seconds must be a finite number > 0 (got {self.seconds})")
        if self.release_height is not None and not 0 < self.release_height < math.inf:
            raise ValueError("SimVehicleConfig.release_height must be a finite height > 0 m "
                             f"(got {self.release_height})")
        if not 0 < self.hover_gain < math.inf:
            raise ValueError(f"SimVehicleConfig.hover_gain must be a finite number > 0 (got {self.hover_gain})")
        if not 0 < self.start_timeout < math.inf:
            raise ValueError("SimVehicleConfig.start_timeout must be a finite number > 0 s "
                             f"(got {self.start_timeout})")


def _task_for_substeps(preset: str) -> TaskConfig:
    """The preset with its control period set to one physics sub-step (the twin steps per sub-step)."""
    task = TaskConfig.preset(preset)
    return replace(task, sim=replace(task.sim, control_dt=task.sim.dt))


class SimVehicle:
    """Simulated vehicle: sends state to ``state_url`` (``lcp://`` or, for the transport comparison,
    ``json+tcp://``) and binds ``command_url`` (a command source: ``lcp://``, ``mavlink://``) for commands,
    both under ``security``."""

    def __init__(self, cfg: SimVehicleConfig, state_url: str, command_url: str,
                 security: LinkSecurity | None = None) -> None:
        self.cfg = cfg
        self.task = _task_for_substeps(cfg.preset)
        self.base_task = TaskConfig.preset(cfg.preset)
        z = cfg.release_height if cfg.release_height is not None else self.task.release_height
        self.rx = open_command_source(command_url, security)
        try:
            self.tx = open_state_sink(state_url, security, timeout=cfg.start_timeout)
        except Exception:
            self.rx.close()
            raise
        self._physics = make_step(self.task.sim)
        self._release = (torch.tensor([[0.0, 0.0, 1.0]]), torch.tensor([[0.0, 0.0, z]]))
        self.state = reset(self.task.sim, *self._release)
        self.tracker = HitTracker.initial(1, torch.device("cpu"))
        self.episode_ends: dict[str, int] = {}
        self.t0: float | None = None
        """Monotonic time of the first command (the run's start), s; set by ``run``."""
        self.counts = {"contacts": 0, "hits": 0, "successful_hits": 0, "wrong_hits": 0, "hover_steps": 0,
                       "steps": 0, "late_steps": 0}
        self.end_reason = "time_out"

    def _state_msg(self) -> StateMsg:
        s = self.state

        def tup(x: torch.Tensor) -> tuple[float, ...]:
            return tuple(float(v) for v in x[0])

        return StateMsg(tup(s.pos), tup(s.quat), tup(s.vel), tup(s.omega), tup(s.ball_pos), tup(s.ball_vel))

    def _command_tensor(self) -> torch.Tensor:
        cmd = self.rx.latest.msg
        rates = np.array(cmd.rates, dtype=float)
        if cmd.mode == MODE_HOVER:
            q = self.state.quat[0].double().numpy()
            rates = self.cfg.hover_gain * quat_log(quat_mul(quat_conj(q), np.array(cmd.quat, dtype=float)))
            rates = np.clip(rates, -self.base_task.rate_max, self.base_task.rate_max)
            self.counts["hover_steps"] += 1
        return torch.tensor([[cmd.thrust, *rates]], dtype=torch.float32)

    def _ended(self) -> str | None:
        """The task's termination rules (``task.terminations``) on the true state; wrong hits are counted,
        not ended on."""
        return first_cause(termination_causes(self.base_task, self.state))

    def _step(self, k: int) -> bool:
        """Sub-step ``k`` with the newest command; True when the run ends."""
        prev = self.state
        self.state, contacts = self._physics(prev, self._command_tensor())
        self.tracker, ev = update_events(self.tracker, contacts, prev.ball_pos, prev.ball_vel,
                                         self.state.ball_vel, self.task)
        self.counts["contacts"] += int(ev.contact[0])
        self.counts["hits"] += int(ev.hit[0])
        self.counts["successful_hits"] += int(ev.success[0])
        self.counts["wrong_hits"] += int(ev.wrong_hit[0])
        self.counts["steps"] = k
        self.tx.send(self._state_msg())
        reason = self._ended()
        if reason is not None and self.cfg.continuous:
            self.episode_ends[reason] = self.episode_ends.get(reason, 0) + 1
            self.state = reset(self.task.sim, *self._release)
            self.tracker = HitTracker.initial(1, torch.device("cpu"))
        elif reason is not None:
            self.end_reason = reason
            return True
        return False

    def run(self) -> dict:
        """Run the vehicle (see module docstring); returns the counts and why it ended."""
        dt = self.task.sim.dt
        paced = run_paced(self.rx, dt, int(round(self.cfg.seconds / dt)), self.cfg.start_timeout,
                          lambda: self.tx.send(self._state_msg()), self._step)
        self.t0 = paced.t0
        self.counts["late_steps"] = paced.late_steps
        return {**self.counts, "seconds": self.counts["steps"] * dt, "end": self.end_reason,
                "episode_ends": dict(self.episode_ends), "commands_rejected": self.rx.filter.rejected_total}

    def close(self) -> None:
        self.tx.close()
        self.rx.close()
