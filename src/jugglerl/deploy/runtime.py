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
The fail-safe (``deploy.safety``, ``RuntimeConfig.safety``) is the other guard: on a valid state, a
drone outside the soft box, too tilted or too fast, or a lost ball latches the vehicle into a position
hold and landing flown by the runtime (CTBR) until a new trial. Replayed, duplicated and reordered
datagrams never reach this loop (the receivers' replay guard, ``lcp.NewestFilter``). Telemetry
``link_delay_s`` = receive time - sender time, which includes the two clocks' offset when sender and
receiver are different hosts.
"""

from __future__ import annotations

import contextlib
import logging
import math
import select
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from jugglerl.deploy.export import OnnxPolicy
from jugglerl.deploy.lcp import (
    FRESHNESS_REJECTS,
    MODE_CTBR,
    MODE_HOVER,
    STATE_DIM,
    STATE_SLICES,
    CommandMsg,
    StateMsg,
)
from jugglerl.deploy.safety import SafetyBank, SafetyConfig
from jugglerl.deploy.telemetry import TelemetryWriter
from jugglerl.task.bounce_memory import StreamObservation
from jugglerl.task.config import TaskConfig
from jugglerl.task.interface import ACTION_DIM, action_to_ctbr
from jugglerl.task.observations import policy_observation

log = logging.getLogger("jugglerl.deploy")

OFFSET_WINDOW_NS = 5_000_000_000
"""Sliding window of the clock-offset estimate (minimum of arrival - sender time), ns."""
_NOT_MALFORMED = (*FRESHNESS_REJECTS, "stale_seq")
"""Rejections that are not malformed input: authentic datagrams that are not the newest (LCP's replay guard,
the baseline's older sequence numbers)."""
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
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    """The fail-safe that stops the policy, holds and lands (``deploy.safety``)."""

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


def state_observations(values: np.ndarray) -> np.ndarray:
    """(k, 19) received states (``lcp.STATE_SLICES`` layout) -> (k, 24) float32 observations, built by the
    training code."""
    t = torch.as_tensor(np.asarray(values, np.float64)).to(torch.float32)
    s = STATE_SLICES
    obs = policy_observation(t[:, s["pos"]], t[:, s["quat"]], t[:, s["vel"]], t[:, s["ball_pos"]], t[:, s["ball_vel"]])
    return obs.numpy()


def state_observation(msg: StateMsg) -> np.ndarray:
    """A received state -> (1, 24) float32 observation, built by the training code."""
    return state_observations(np.array([msg.values()]))


def implausible_states(values: np.ndarray, task: TaskConfig, cfg: RuntimeConfig) -> list[str | None]:
    """Why each of (k, 19) states (``lcp.STATE_SLICES`` layout) cannot be a real state of this task (a short
    phrase), or None if plausible."""
    v = np.asarray(values, np.float64)
    m = cfg.workspace_margin
    s = STATE_SLICES
    checks = []
    for what, cols, xy_bound, (z_lo, z_hi) in (("drone", s["pos"], task.quad_xy_bound, task.quad_z_bounds),
                                               ("ball", s["ball_pos"], task.ball_xy_bound, task.ball_z_bounds)):
        x = v[:, cols]
        bad = (np.maximum(np.abs(x[:, 0]), np.abs(x[:, 1])) > xy_bound + m) | ~((z_lo - m <= x[:, 2]) &
                                                                               (x[:, 2] <= z_hi + m))
        checks.append((f"{what} outside the workspace", bad))
    checks += [("drone speed", np.hypot.reduce(v[:, s["vel"]], axis=1) > cfg.max_speed),
               ("body rate", np.abs(v[:, s["omega"]]).max(axis=1) > cfg.max_rate),
               ("ball speed", np.hypot.reduce(v[:, s["ball_vel"]], axis=1) > cfg.max_ball_speed)]
    out: list[str | None] = [None] * v.shape[0]
    for why, bad in reversed(checks):  # the first failing check names the state
        for i in np.flatnonzero(bad):
            out[i] = why
    return out


def implausible(msg: StateMsg, task: TaskConfig, cfg: RuntimeConfig) -> str | None:
    """Why ``msg`` cannot be a real state of this task (a short phrase), or None if it is plausible."""
    return implausible_states(np.array([msg.values()]), task, cfg)[0]


def check_action_mapping(policy: OnnxPolicy, task: TaskConfig) -> None:
    """ValueError if the ONNX file's stored action mapping differs from ``task``'s."""
    import json

    from jugglerl.task.interface import action_mapping

    stored = json.loads(policy.meta.get("action_mapping", "{}"))
    want = action_mapping(task)
    for k, v in want.items():
        if k == "formula":
            continue
        if k not in stored or not math.isclose(float(stored[k]), v, rel_tol=1e-9):
            raise ValueError(f"{policy.path}: action_mapping.{k} = {stored.get(k)} but preset "
                             f"{task.name!r} uses {v}; export the policy for this preset")


@dataclass
class Decisions:
    """One control cycle's outcome for k vehicles (the ``vehicles`` given to ``ControlBank.decide``)."""

    reasons: list[str | None]
    """Failsafe reason per vehicle (``FAILSAFE_REASONS``), None where the policy flies."""
    age_s: np.ndarray
    """(k,) age of the state acted on, s (NaN without a state)."""
    actions: np.ndarray
    """(k, 4) float32 policy actions (NaN where the policy was not run)."""
    mode: np.ndarray
    """(k,) command mode (``MODE_CTBR`` or ``MODE_HOVER``)."""
    thrust: np.ndarray
    """(k,) collective thrust, N."""
    rates: np.ndarray
    """(k, 3) body rates, rad/s."""
    quat: np.ndarray
    """(k, 4) attitude target (hover: the last attitude seen; CTBR: identity)."""
    safety: list[str | None]
    """The fail-safe trigger (``deploy.safety.SAFETY_TRIGGERS``) each vehicle is latched on, None where
    the policy flies; a latched vehicle with a valid state flies the hold/land controller (CTBR)."""

    def command(self, j: int) -> CommandMsg:
        """Vehicle ``j`` (of the k) as the command message the sink sends."""
        return CommandMsg(float(self.thrust[j]), tuple(float(x) for x in self.rates[j]),
                          tuple(float(x) for x in self.quat[j]), int(self.mode[j]))


class ControlBank:
    """The control cycle's decision for N vehicles (indices 0..N-1): the failsafe checks, observation, policy
    and action mapping of the module docstring. :class:`Runtime` is one vehicle (N = 1); the lockstep twin
    runs N trials (one vehicle each) through the same code.

    ``policy`` is called once per ``decide`` on the (k, D) observations of the vehicles that fly (an
    ``OnnxPolicy``: vehicles are independent); with ``vehicle_policies`` (one per vehicle, e.g. stateful
    controllers) each vehicle's own policy is called on its (1, D) observation instead.
    """

    def __init__(self, policy, task: TaskConfig, cfg: RuntimeConfig, n: int = 1,
                 vehicle_policies: list | None = None) -> None:
        self.policy, self.vehicle_policies, self.task, self.cfg, self.n = policy, vehicle_policies, task, cfg, n
        self.period = 1.0 / cfg.rate_hz
        self.hover_thrust = task.sim.quad.mass * task.sim.quad.gravity
        self.failsafe = np.zeros((n, len(FAILSAFE_REASONS)), dtype=np.int64)
        """(N, len(FAILSAFE_REASONS)) failsafe cycles per vehicle and reason."""
        self.in_failsafe = np.zeros(n, dtype=bool)
        self.last_quat = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n, 1))
        self.seq_seen = np.full(n, -1, dtype=np.int64)
        self.safety = SafetyBank(cfg.safety, task, n)
        self._delays: list[deque[tuple[int, int]]] = [deque() for _ in range(n)]
        # the policy's observation: the 24-d one, + the bounce memory if it was trained with it (the same
        # code as training, task/bounce_memory.py), updated once per control cycle
        first = policy if vehicle_policies is None else vehicle_policies[0]
        self.observation = StreamObservation(getattr(first, "bounce_features", False), self.period,
                                             task.sim.quad.gravity, n,
                                             apex_features=getattr(first, "apex_features", False))

    def failsafe_counts(self, vehicle: int = 0) -> dict[str, int]:
        """Failsafe cycles of ``vehicle`` by reason."""
        return dict(zip(FAILSAFE_REASONS, (int(x) for x in self.failsafe[vehicle]), strict=True))

    def excess_delay_ns(self, vehicle: int, rx_ns: int, stamp_ns: int, fresh: bool) -> int:
        """How much later than the fastest datagram of the last ``OFFSET_WINDOW_NS`` this one travelled.

        ``rx_ns - stamp_ns`` is the transport delay plus the (unknown) offset between the two clocks;
        its minimum over a sliding window estimates the offset (plus the smallest delay), so the
        excess is the extra delay of this datagram, whatever the clocks' offset and slow drift. A
        forged or jumped timestamp can only make states look older (a failsafe), never fresher.
        """
        if not stamp_ns or not rx_ns:
            return 0
        sample = rx_ns - stamp_ns
        win = self._delays[vehicle]
        if fresh:
            while win and win[-1][1] >= sample:  # monotonic deque: the sliding minimum at win[0]
                win.pop()
            win.append((rx_ns, sample))
            while win[0][0] < rx_ns - OFFSET_WINDOW_NS:
                win.popleft()
        return max(0, sample - win[0][1]) if win else 0

    def decide(self, vehicles, now_ns, seq, rx_ns, stamp_ns, values: np.ndarray, new_rejects,
               ball_age_s: np.ndarray | None = None) -> Decisions:
        """One cycle of distinct ``vehicles`` (k,) (indices) at ``now_ns`` (k,) (receiver clock, ns) on their
        newest states: ``seq`` (k,) sequence numbers (-1: no state yet), ``rx_ns`` / ``stamp_ns`` (k,) arrival
        and sender times, ns, ``values`` (k, 19) the states (``lcp.STATE_SLICES`` layout), ``new_rejects`` (k,)
        datagrams rejected as malformed since the vehicle's last cycle, ``ball_age_s`` (k,) time since each
        state's last ball sample, s (None: unknown; the fail-safe's ``ball_timeout`` is then not checked)."""
        vehicles = np.asarray(vehicles, np.int64)
        k = vehicles.size
        seq = np.asarray(seq, np.int64)
        has = seq >= 0
        fresh = has & (seq != self.seq_seen[vehicles])
        self.seq_seen[vehicles] = seq
        age = np.full(k, np.nan)
        for j in np.flatnonzero(has):
            excess = self.excess_delay_ns(int(vehicles[j]), int(rx_ns[j]), int(stamp_ns[j]), bool(fresh[j]))
            age[j] = (int(now_ns[j]) - int(rx_ns[j]) + excess) * 1e-9
        reasons: list[str | None] = [None] * k
        why: list[str | None] = [None] * k
        for j in range(k):
            if not has[j]:
                reasons[j] = "no_state"
            elif new_rejects[j] > 0 and not fresh[j]:
                reasons[j] = "malformed"
            elif age[j] > self.cfg.stale_after:
                reasons[j] = "stale"
        actions = np.full((k, ACTION_DIM), np.nan, dtype=np.float32)
        live = np.array([r is None for r in reasons], dtype=bool)
        if live.any():
            vals = np.asarray(values, np.float64)[live]
            for j, w in zip(np.flatnonzero(live), implausible_states(vals, self.task, self.cfg), strict=True):
                if w is not None:
                    reasons[j], why[j] = "implausible", w
            live = np.array([r is None for r in reasons], dtype=bool)
        latched = self.safety.latched[vehicles]
        if live.any() and self.safety.cfg.enabled:  # the fail-safe's triggers, on valid states of flying vehicles
            new = live & ~latched
            if new.any():
                age_new = None if ball_age_s is None else np.asarray(ball_age_s, np.float64)[new]
                fired = self.safety.check(vehicles[new], np.asarray(now_ns, np.int64)[new],
                                          np.asarray(values, np.float64)[new], age_new)
                for j, w in zip(np.flatnonzero(new), fired, strict=True):
                    if w is not None:
                        log.warning("fail-safe latched: %s; policy stopped, holding at (%.2f, %.2f, %.2f) m, then "
                                    "landing", w, *self.safety.hold_xy[vehicles[j]], self.safety.cfg.hold_z)
                latched = self.safety.latched[vehicles]
        hold = live & latched
        live = live & ~latched
        if live.any():
            flying = vehicles[live]
            vals = np.asarray(values, np.float64)[live]
            self.last_quat[flying] = vals[:, STATE_SLICES["quat"]]
            obs = self.observation(state_observations(vals), rows=flying)
            if self.vehicle_policies is None:
                act = self.policy(obs)
            else:
                act = np.concatenate([self.vehicle_policies[v](obs[i:i + 1]) for i, v in enumerate(flying)])
            actions[live] = act
            for j in np.flatnonzero(live & ~np.isfinite(actions).all(axis=1)):
                reasons[j] = "non_finite_action"
        ok = np.array([r is None for r in reasons], dtype=bool)
        mode = np.where(ok, MODE_CTBR, MODE_HOVER)
        thrust = np.full(k, self.hover_thrust)
        rates = np.zeros((k, 3))
        quat = self.last_quat[vehicles].copy()
        fly = ok & ~hold
        if fly.any():
            ctbr = action_to_ctbr(torch.from_numpy(actions[fly]), self.task).double().numpy()
            thrust[fly], rates[fly], quat[fly] = ctbr[:, 0], ctbr[:, 1:4], (1.0, 0.0, 0.0, 0.0)
        if hold.any():  # the fail-safe's position hold / landing, CTBR on the valid state
            vals = np.asarray(values, np.float64)[hold]
            self.last_quat[vehicles[hold]] = vals[:, STATE_SLICES["quat"]]
            thrust[hold], rates[hold] = self.safety.command(vehicles[hold], np.asarray(now_ns, np.int64)[hold], vals)
            quat[hold] = (1.0, 0.0, 0.0, 0.0)
        for j in np.flatnonzero(~ok):
            self.failsafe[vehicles[j], FAILSAFE_REASONS.index(reasons[j])] += 1
        for j in np.flatnonzero(~ok != self.in_failsafe[vehicles]):
            if reasons[j] is not None:
                log.warning("failsafe: %s%s (state age %s s); sending level hover", reasons[j],
                            f" ({why[j]})" if why[j] else "", "n/a" if np.isnan(age[j]) else f"{age[j]:.3f}")
            else:
                log.info("failsafe cleared: fresh state (age %.3f s)", age[j])
        self.in_failsafe[vehicles] = ~ok
        return Decisions(reasons, age, actions, mode, thrust, rates, quat,
                         [self.safety.trigger[int(v)] for v in vehicles])


_VEHICLE0 = np.zeros(1, dtype=np.int64)
_NO_STATE = np.zeros((1, STATE_DIM))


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
        self.core = ControlBank(policy, task, self.cfg, 1)
        self.observation = self.core.observation
        self.cycles = 0
        self.overruns = 0
        self._stop = False
        self._rejected_seen = 0
        self._t0_ns: int | None = None
        self._errors_logged: set[str] = set()
        # warm up onnxruntime so the first cycle is not slow
        self.policy(np.zeros((1, self.observation.width), dtype=np.float32))

    @property
    def failsafe_counts(self) -> dict[str, int]:
        """Failsafe cycles by reason."""
        return self.core.failsafe_counts(0)

    @property
    def in_failsafe(self) -> bool:
        return bool(self.core.in_failsafe[0])

    def stop(self) -> None:
        """Ask the loop to end after the current wait (safe from a signal handler)."""
        self._stop = True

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
        rejected = sum(v for k, v in counts.items() if k not in _NOT_MALFORMED)
        new_rejects = rejected - self._rejected_seen
        self._rejected_seen = rejected
        if dg is None:
            d = self.core.decide(_VEHICLE0, [now_ns], [-1], [0], [0], _NO_STATE, [new_rejects])
        else:
            d = self.core.decide(_VEHICLE0, [now_ns], [dg.seq], [dg.rx_ns], [dg.stamp_ns], np.array([dg.msg.values()]),
                                 [new_rejects])
        cmd = d.command(0)
        self.sink.send(cmd)
        age = None if dg is None else float(d.age_s[0])
        action = d.actions[0]
        link = None if dg is None or not dg.stamp_ns else (time.time_ns() - (now_ns - dg.rx_ns) - dg.stamp_ns) * 1e-9
        reason = d.reasons[0]
        latched = d.safety[0]
        phase = "" if latched is None or dg is None else self.core.safety.phase(0, now_ns, dg.msg.pos[2])
        row = {"state_age_s": age, "link_delay_s": link, "state_seq": None if dg is None else dg.seq,
               "failsafe": int(reason is not None),
               "reason": reason or "", "a0": action[0], "a1": action[1], "a2": action[2], "a3": action[3],
               "mode": cmd.mode, "thrust_n": cmd.thrust, "rate_x": cmd.rates[0], "rate_y": cmd.rates[1],
               "rate_z": cmd.rates[2], "safety": latched or "", "safety_phase": phase}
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
        self._t0_ns = int(t0 * 1e9)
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
        bank = self.core.safety
        trigger = bank.trigger[0]
        at = None if trigger is None or self._t0_ns is None else (int(bank.latch_ns[0]) - self._t0_ns) * 1e-9
        return {"cycles": self.cycles, "overruns": self.overruns, "failsafe": dict(self.failsafe_counts),
                "states_accepted": src.accepted, "states_rejected": dict((k, v) for k, v in src.rejected.items() if v),
                "safety": {"trigger": trigger, "at_s": at, "cycles": int(bank.cycles[0])}}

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
