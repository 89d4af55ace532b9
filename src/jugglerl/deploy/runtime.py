"""The 50 Hz deployment loop: newest state -> 24-d observation -> ONNX policy -> CTBR -> command sink.

Timing: cycle k runs at deadline ``t0 + k * period`` on the monotonic clock (no drift: deadlines
never accumulate sleep error); between deadlines the loop waits in ``select`` on the state socket
and drains it whenever datagrams arrive, so the newest state is at most one ``select`` wake-up old.
Cycles whose deadline passed by more than a period are skipped (counted in ``overruns``).

Observation and action use the training code itself: ``task.observations.policy_observation``
and ``task.interface.action_to_ctbr``.

Failsafe: the cycle sends a level-attitude hover (mode ``MODE_HOVER``, hover thrust m g, zero rates,
level attitude keeping the last yaw) and counts the reason when there is no state yet
(``no_state``), the newest state is older than ``stale_after`` (``stale``): its age is the time since
the datagram *arrived* (this process's monotonic clock) plus its extra transport delay (arrival -
sender time, minus that quantity's minimum over the last 5 s, which absorbs any clock offset and
slow skew); so a sender clock that runs ahead or a forged timestamp can never keep a state fresh,
only make it look older, every datagram since the
last cycle was malformed (``malformed``), the state is physically implausible (``implausible``:
outside the task's workspace by more than ``workspace_margin``, or faster than ``max_speed`` /
``max_rate`` / ``max_ball_speed``), or the policy output is non-finite (``non_finite_action``).
Fresh valid state ends the failsafe on the next cycle. Transitions are logged (``logging``).
The sender's timestamp is only logged: telemetry ``link_delay_s`` = receive time - sender time,
which includes the two clocks' offset when sender and receiver are different hosts.
"""

from __future__ import annotations

import contextlib
import logging
import math
import select
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from jugglerl.deploy.export import OnnxPolicy
from jugglerl.deploy.lcp import MODE_CTBR, MODE_HOVER, CommandMsg, StateMsg
from jugglerl.deploy.telemetry import TelemetryWriter
from jugglerl.task.bounce_memory import StreamObservation
from jugglerl.task.config import TaskConfig
from jugglerl.task.interface import action_to_ctbr
from jugglerl.task.observations import policy_observation

log = logging.getLogger("jugglerl.deploy")

OFFSET_WINDOW_NS = 5_000_000_000
"""Sliding window of the clock-offset estimate (minimum of arrival - sender time), ns."""
FAILSAFE_REASONS = ("no_state", "stale", "malformed", "implausible", "non_finite_action")
"""Why a cycle sent the hover command."""


@dataclass(frozen=True)
class RuntimeConfig:
    """The control loop's timing and failsafe."""

    rate_hz: float = 50.0
    """Control rate, Hz (the policy was trained at 50 Hz)."""
    stale_after: float = 0.05
    """State that arrived longer ago than this (s, receiver's monotonic clock) triggers the failsafe."""
    duration: float | None = None
    """Stop after this many seconds (None: run until stopped)."""
    check_mapping: bool = True
    """Refuse to start if the ONNX file's action mapping differs from the preset's."""
    workspace_margin: float = 1.0
    """A state this far (m) outside the task's drone/ball workspace bounds is implausible."""
    max_speed: float = 15.0
    """Drone speed above this (m/s) is implausible."""
    max_rate: float = 35.0
    """Drone body rate above this (rad/s, any axis; 2000 deg/s, a gyro's range) is implausible."""
    max_ball_speed: float = 30.0
    """Ball speed above this (m/s) is implausible."""

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 1000:
            raise ValueError(f"RuntimeConfig.rate_hz must be in (0, 1000] (got {self.rate_hz})")
        if not 0 < self.stale_after <= 1.0:
            raise ValueError(f"RuntimeConfig.stale_after must be in (0, 1] s (got {self.stale_after}); a longer "
                             "threshold would let the vehicle fly blind")
        if self.duration is not None and not 0 < self.duration < math.inf:
            raise ValueError(f"RuntimeConfig.duration must be a finite number > 0 s or None (got {self.duration})")
        if not 0 <= self.workspace_margin < math.inf:
            raise ValueError(f"RuntimeConfig.workspace_margin must be a finite number >= 0 m "
                             f"(got {self.workspace_margin})")
        for name in ("max_speed", "max_rate", "max_ball_speed"):
            v = getattr(self, name)
            if not 0 < v < math.inf:
                raise ValueError(f"RuntimeConfig.{name} must be a finite number > 0 (got {v})")


def state_observation(msg: StateMsg) -> np.ndarray:
    """A received state -> (1, 24) float32 observation, built by the training code."""
    t = torch.tensor([msg.values()], dtype=torch.float32)
    obs = policy_observation(t[:, 0:3], t[:, 3:7], t[:, 7:10], t[:, 13:16], t[:, 16:19])
    return obs.numpy()


def implausible(msg: StateMsg, task: TaskConfig, cfg: RuntimeConfig) -> str | None:
    """Why ``msg`` cannot be a real state of this task (a short phrase), or None if it is plausible."""
    m = cfg.workspace_margin
    for what, (x, y, z), xy_bound, (z_lo, z_hi) in (("drone", msg.pos, task.quad_xy_bound, task.quad_z_bounds),
                                                     ("ball", msg.ball_pos, task.ball_xy_bound, task.ball_z_bounds)):
        if max(abs(x), abs(y)) > xy_bound + m or not z_lo - m <= z <= z_hi + m:
            return f"{what} outside the workspace"
    if math.hypot(*msg.vel) > cfg.max_speed:
        return "drone speed"
    if max(abs(w) for w in msg.omega) > cfg.max_rate:
        return "body rate"
    if math.hypot(*msg.ball_vel) > cfg.max_ball_speed:
        return "ball speed"
    return None


def check_action_mapping(policy: OnnxPolicy, task: TaskConfig) -> None:
    """ValueError if the ONNX file's stored action mapping differs from ``task``'s."""
    import json

    stored = json.loads(policy.meta.get("action_mapping", "{}"))
    want = {"thrust_max_acc": task.thrust_max_acc, "mass": task.sim.quad.mass, "rate_max": task.rate_max}
    for k, v in want.items():
        if k not in stored or not math.isclose(float(stored[k]), v, rel_tol=1e-9):
            raise ValueError(f"{policy.path}: action_mapping.{k} = {stored.get(k)} but preset "
                             f"{task.name!r} uses {v}; export the policy for this preset")


class Runtime:
    """Runs ``policy`` on states from ``source`` and sends commands to ``sink``.

    ``source``: an object with ``fileno()``, ``drain()``, ``latest`` (newest ``lcp.Datagram`` or None)
    and a ``filter.rejected_total`` counter (``transport.LcpUdpReceiver``). ``sink``: an object with
    ``send(CommandMsg)`` and ``close()`` (``LcpCommandSink``, ``MavlinkSink``).
    """

    def __init__(self, policy: OnnxPolicy, source, sink, task: TaskConfig, cfg: RuntimeConfig | None = None,
                 telemetry: Path | None = None) -> None:
        self.cfg = cfg or RuntimeConfig()
        if self.cfg.check_mapping:
            check_action_mapping(policy, task)
        self.policy, self.source, self.sink, self.task = policy, source, sink, task
        self.telemetry = TelemetryWriter(telemetry) if telemetry is not None else None
        self.period = 1.0 / self.cfg.rate_hz
        self.hover_thrust = task.sim.quad.mass * task.sim.quad.gravity
        self.failsafe_counts = dict.fromkeys(FAILSAFE_REASONS, 0)
        self.cycles = 0
        self.overruns = 0
        self.in_failsafe = False
        self._stop = False
        self._last_yaw_quat = (1.0, 0.0, 0.0, 0.0)
        self._rejected_seen = 0
        self._seq_seen: int | None = None
        self._errors_logged: set[str] = set()
        self._delays: deque[tuple[int, int]] = deque()
        # the policy's observation: the 24-d one, + the bounce memory if it was trained with it (the same
        # code as training, task/bounce_memory.py), updated once per control cycle
        self.observation = StreamObservation(getattr(policy, "bounce_features", False), self.period,
                                             task.sim.quad.gravity)
        # warm up onnxruntime so the first cycle is not slow
        self.policy(np.zeros((1, self.observation.width), dtype=np.float32))

    def _excess_delay_ns(self, dg, fresh: bool) -> int:
        """How much later than the fastest datagram of the last ``OFFSET_WINDOW_NS`` this one travelled.

        ``rx_ns - stamp_ns`` is the transport delay plus the (unknown) offset between the two clocks;
        its minimum over a sliding window estimates the offset (plus the smallest delay), so the
        excess is the extra delay of this datagram, whatever the clocks' offset and slow drift. A
        forged or jumped timestamp can only make states look older (a failsafe), never fresher.
        """
        if not dg.stamp_ns or not dg.rx_ns:
            return 0
        sample = dg.rx_ns - dg.stamp_ns
        if fresh:
            win = self._delays
            while win and win[-1][1] >= sample:  # monotonic deque: the sliding minimum at win[0]
                win.pop()
            win.append((dg.rx_ns, sample))
            while win[0][0] < dg.rx_ns - OFFSET_WINDOW_NS:
                win.popleft()
        return max(0, sample - self._delays[0][1]) if self._delays else 0

    def stop(self) -> None:
        """Ask the loop to end after the current wait (safe from a signal handler)."""
        self._stop = True

    # ----------------------------------------------------------------------------------------------
    def _hover(self) -> CommandMsg:
        return CommandMsg(self.hover_thrust, (0.0, 0.0, 0.0), self._last_yaw_quat, MODE_HOVER)

    def cycle(self, now_ns: int | None = None) -> tuple[CommandMsg, dict]:
        """One control cycle on the newest state at ``now_ns`` (monotonic clock, default now); returns the
        command sent and its telemetry fields."""
        now_ns = time.monotonic_ns() if now_ns is None else now_ns
        errors = getattr(self.source.filter, "first_errors", {})
        if len(errors) > len(self._errors_logged):  # e.g. a v1 peer, a wrong key: say so once per reason
            for reason in errors.keys() - self._errors_logged:
                log.warning("state datagrams rejected: %s", errors[reason])
            self._errors_logged = set(errors)
        dg = self.source.latest
        counts = self.source.filter.rejected
        rejected = sum(v for k, v in counts.items() if k not in ("stale_seq", "duplicate_seq"))
        new_rejects = rejected - self._rejected_seen
        self._rejected_seen = rejected
        fresh_dg = dg is not None and dg.seq != self._seq_seen
        self._seq_seen = dg.seq if dg is not None else None
        age = None if dg is None else (now_ns - dg.rx_ns + self._excess_delay_ns(dg, fresh_dg)) * 1e-9
        reason = None
        why = None
        action = np.full(4, np.nan, dtype=np.float32)
        if dg is None:
            reason = "no_state"
        elif new_rejects > 0 and not fresh_dg:
            reason = "malformed"
        elif age > self.cfg.stale_after:
            reason = "stale"
        elif (why := implausible(dg.msg, self.task, self.cfg)) is not None:
            reason = "implausible"
        else:
            self._last_yaw_quat = dg.msg.quat
            action = self.policy(self.observation(state_observation(dg.msg)))[0]
            if not np.isfinite(action).all():
                reason = "non_finite_action"
        if reason is None:
            ctbr = action_to_ctbr(torch.from_numpy(action[None, :].astype(np.float32)), self.task)[0].tolist()
            cmd = CommandMsg(ctbr[0], (ctbr[1], ctbr[2], ctbr[3]), (1.0, 0.0, 0.0, 0.0), MODE_CTBR)
        else:
            cmd = self._hover()
            self.failsafe_counts[reason] += 1
        if (reason is not None) != self.in_failsafe:
            if reason is not None:
                log.warning("failsafe: %s%s (state age %s s); sending level hover", reason,
                            f" ({why})" if why else "", "n/a" if age is None else f"{age:.3f}")
            else:
                log.info("failsafe cleared: fresh state (age %.3f s)", age)
            self.in_failsafe = reason is not None
        self.sink.send(cmd)
        link = None if dg is None or not dg.stamp_ns else (time.time_ns() - (now_ns - dg.rx_ns) - dg.stamp_ns) * 1e-9
        row = {"state_age_s": age, "link_delay_s": link, "state_seq": None if dg is None else dg.seq,
               "failsafe": int(reason is not None),
               "reason": reason or "", "a0": action[0], "a1": action[1], "a2": action[2], "a3": action[3],
               "mode": cmd.mode, "thrust_n": cmd.thrust, "rate_x": cmd.rates[0], "rate_y": cmd.rates[1],
               "rate_z": cmd.rates[2]}
        return cmd, row

    def _wait_until(self, deadline: float) -> None:
        """Drain the state socket until the monotonic ``deadline``."""
        while not self._stop:
            timeout = deadline - time.monotonic()
            if timeout <= 0:
                return
            ready, _, _ = select.select([self.source], [], [], timeout)
            if ready:
                self.source.drain()

    def run(self) -> dict:
        """Run until ``stop()``, a signal handler calling it, or ``cfg.duration``; returns the summary."""
        t0 = time.monotonic() + self.period
        end = t0 + self.cfg.duration if self.cfg.duration is not None else math.inf
        k, last_wake = 0, None
        while not self._stop:
            deadline = t0 + k * self.period
            if deadline >= end:
                break
            self._wait_until(deadline)
            if self._stop:
                break
            wake = time.monotonic()
            self.source.drain()
            _, row = self.cycle()
            done = time.monotonic()
            if self.telemetry is not None:
                row.update(cycle=k, deadline_s=deadline, wake_s=wake, late_s=wake - deadline,
                           period_s=None if last_wake is None else wake - last_wake, compute_s=done - wake)
                self.telemetry.write(row)
            self.cycles += 1
            last_wake = wake
            k += 1
            behind = int((time.monotonic() - (t0 + k * self.period)) // self.period)
            if end < math.inf:  # count only the deadlines before the end as skipped
                behind = min(behind, math.ceil((end - t0) / self.period - 1e-9) - k)
            if behind > 0:  # missed whole periods: skip them, stay on the grid
                self.overruns += behind
                k += behind
        return self.summary()

    def summary(self) -> dict:
        src = self.source.filter
        return {"cycles": self.cycles, "overruns": self.overruns, "failsafe": dict(self.failsafe_counts),
                "states_accepted": src.accepted, "states_rejected": dict((k, v) for k, v in src.rejected.items() if v)}

    def close(self) -> None:
        """Close the telemetry file, the sink and the state socket."""
        if self.telemetry is not None:
            self.telemetry.close()
        self.sink.close()
        self.source.close()


class LcpCommandSink:
    """Sends commands as LCP COMMAND datagrams over UDP (for the twin / a bridge)."""

    def __init__(self, host: str, port: int, key: bytes | None = None) -> None:
        from jugglerl.deploy.transport import LcpUdpSender

        self._tx = LcpUdpSender(host, port, key=key)
        self.sent = 0

    def send(self, cmd: CommandMsg) -> None:
        with contextlib.suppress(ConnectionRefusedError):  # nobody listening yet (ICMP); keep streaming
            self._tx.send(cmd)
        self.sent += 1

    def close(self) -> None:
        self._tx.close()
