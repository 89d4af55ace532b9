"""Replay attacks on the state port: an attacker with a copy of authentic LCP traffic replays it after the
sender stops, after a long silence, while the sender restarts, and after the runtime restarts. The runtime
(its real cycle, on a keyed ``NewestFilter``) must fly 0 cycles on replayed states and take the live,
restarted sender at once. Clocks are injected (one clock: arrival = receiver wall time), so the scenarios
are fast and deterministic."""

from __future__ import annotations

import math

import pytest

from jugglerl.deploy.export import OnnxPolicy
from jugglerl.deploy.fake_vehicle import FakeVehicleConfig, scripted_state
from jugglerl.deploy.lcp import DEFAULT_WINDOW_NS, MODE_CTBR, pack
from jugglerl.deploy.runtime import Runtime, RuntimeConfig
from jugglerl.task.config import TaskConfig

from .fakes import FakeSource, ListSink

TASK = TaskConfig.preset("real")
KEY = bytes(range(32))
T0 = 1_700_000_000 * 10**9
"""Wall-clock start of every scenario, ns."""
S = 10**9
STATE_PERIOD = S // 200
CYCLE = S // 50
LATENCY = 200_000
"""One-way delay of every datagram (live or replayed), ns."""


def _session(t_from: int, t_to: int, seq0: int = 0) -> list[tuple[int, bytes]]:
    """A sender streaming at 200 Hz from ``t_from`` to ``t_to`` (ns): (send time, datagram), stamped at send."""
    cfg = FakeVehicleConfig()
    out = []
    for k, t in enumerate(range(t_from, t_to, STATE_PERIOD)):
        out.append((t, pack(scripted_state((t - T0) / S, cfg), seq0 + k, stamp_ns=t, key=KEY)))
    return out


def _replay(recording: list[tuple[int, bytes]], start: int) -> list[tuple[int, bytes]]:
    """``recording`` sent again from ``start`` at its original pace."""
    t0 = recording[0][0]
    return [(start + t - t0, data) for t, data in recording]


class _Run:
    """The runtime's real cycle at 50 Hz on what arrived, counting cycles flown on live and replayed states."""

    def __init__(self, onnx_path) -> None:
        self.src = FakeSource()
        self.src.filter.key = KEY
        self.rt = Runtime(OnnxPolicy(onnx_path), self.src, ListSink(), TASK, RuntimeConfig(stale_after=0.05))
        self.flown = {"live": 0, "replay": 0}
        self.accepted = {"live": 0, "replay": 0}
        self.latest_from = None

    def fly(self, live: list[tuple[int, bytes]], replay: list[tuple[int, bytes]], t_from: int, t_to: int) -> None:
        events = sorted([(t + LATENCY, 0, d, "live") for t, d in live] + [(t + LATENCY, 1, d, "replay")
                                                                          for t, d in replay])
        i = 0
        for now in range(t_from, t_to, CYCLE):
            while i < len(events) and events[i][0] <= now:
                rx, _, data, kind = events[i]
                before = self.src.filter.accepted
                self.src.offer(data, rx)
                if self.src.filter.accepted > before:
                    self.accepted[kind] += 1
                    self.latest_from = kind
                i += 1
            cmd, _ = self.rt.cycle(now_ns=now)
            if cmd.mode == MODE_CTBR:
                self.flown[self.latest_from] += 1


def test_a_long_recording_replayed_just_after_the_sender_stops_flies_no_cycle(onnx_path):
    """(a) A 7 s recording replayed 0.8 s after the sender stops (longer than the 5 s delay window, so the
    replayed delays push the real ones out of its minimum)."""
    live = _session(T0, T0 + 10 * S)
    recording = [(t, d) for t, d in live if T0 + 2 * S <= t < T0 + 9 * S]
    run = _Run(onnx_path)
    run.fly(live, _replay(recording, T0 + 10 * S + 800 * 10**6), T0, T0 + 20 * S)
    assert run.flown["live"] > 400 and run.accepted["live"] == len(live)
    assert run.flown["replay"] == 0 and run.accepted["replay"] == 0
    assert run.src.filter.rejected["replay"] == len(recording)


def test_a_short_recording_replayed_after_a_long_silence_flies_no_cycle(onnx_path):
    """(b) A 1 s recording replayed after 6 s of silence (the delay window has forgotten the real stream)."""
    live = _session(T0, T0 + 3 * S)
    recording = [(t, d) for t, d in live if T0 + S <= t < T0 + 2 * S]
    run = _Run(onnx_path)
    run.fly(live, _replay(recording, T0 + 9 * S), T0, T0 + 11 * S)
    assert run.flown["live"] > 100
    assert run.flown["replay"] == 0 and run.accepted["replay"] == 0


def test_a_restarted_sender_is_taken_at_once_while_the_old_session_is_replayed(onnx_path):
    """(c) The sender restarts (sequence back to 0) while an attacker interleaves the old session: the live
    stream flies from its first datagram, the replayed one never."""
    old = _session(T0, T0 + 20 * S, seq0=7)
    new = _session(T0 + 21 * S, T0 + 41 * S)
    replay = [(t + STATE_PERIOD // 2, d) for t, d in _replay(old, T0 + 20 * S + 600 * 10**6)]  # interleaved
    run = _Run(onnx_path)
    run.fly(old + new, replay, T0, T0 + 42 * S)
    assert run.accepted["live"] == len(old) + len(new)
    assert run.flown["replay"] == 0 and run.accepted["replay"] == 0
    restarted = T0 + 21 * S + LATENCY
    cycles_after = math.ceil((T0 + 41 * S - restarted) / CYCLE)  # while it streams
    assert run.flown["live"] >= cycles_after - 2  # flies the restarted stream from its first datagram
    assert run.src.latest.seq == len(new) - 1


@pytest.mark.parametrize("silence_s", [1.0, 6.0, 60.0])
def test_a_recording_replayed_to_a_restarted_runtime_flies_no_cycle(onnx_path, silence_s):
    """A runtime that starts (no state yet) after ``silence_s`` s is offered a recording older than the
    freshness window: refused; the live sender that comes back is taken at once."""
    old = _session(T0, T0 + 2 * S)
    start = T0 + 2 * S + round(silence_s * S)
    assert start - (T0 + 2 * S) > DEFAULT_WINDOW_NS
    run = _Run(onnx_path)  # the restarted runtime has seen nothing of ``old``
    new = _session(start + 3 * S, start + 5 * S)
    run.fly(new, _replay(old, start), start, start + 6 * S)
    assert run.flown["replay"] == 0 and run.accepted["replay"] == 0
    assert run.src.filter.rejected["stale_stamp"] == len(old)
    assert run.accepted["live"] == len(new) and run.flown["live"] > 90


@pytest.mark.parametrize("silence_s", [0.0, 0.1, 0.3])
def test_a_recording_younger_than_the_window_replayed_to_a_restarted_runtime_flies_no_cycle(onnx_path, silence_s):
    """The receiver's start bounds what it takes: a recording made before the runtime (re)started is refused
    (``before_start``) even when it is younger than the freshness window; the live sender is taken."""
    start = T0 + 2 * S + round(silence_s * S)
    old = _session(start - DEFAULT_WINDOW_NS + 50_000_000, start)  # the last 0.45 s before the restart
    assert start - old[0][0] < DEFAULT_WINDOW_NS
    run = _Run(onnx_path)
    run.src.filter.started_ns = start  # what the UDP receivers set when they start
    new = _session(start + S // 2, start + 3 * S)
    run.fly(new, _replay(old, start + 1_000_000), start, start + 4 * S)
    assert run.flown["replay"] == 0 and run.accepted["replay"] == 0
    assert run.src.filter.rejected["before_start"] == len(old)
    assert run.accepted["live"] == len(new) and run.flown["live"] > 90


def test_the_udp_receiver_refuses_datagrams_stamped_before_it_started():
    import time

    from jugglerl.deploy.lcp import MSG_STATE
    from jugglerl.deploy.security import LinkSecurity
    from jugglerl.deploy.transport import LcpUdpReceiver

    rx = LcpUdpReceiver("127.0.0.1", 0, MSG_STATE, LinkSecurity(key=KEY))
    try:
        assert rx.filter.started_ns is not None and abs(rx.filter.started_ns - time.time_ns()) < 5 * S
        cfg = FakeVehicleConfig()
        before = pack(scripted_state(0.0, cfg), 0, stamp_ns=rx.filter.started_ns - 1000, key=KEY)
        after = pack(scripted_state(0.0, cfg), 1, stamp_ns=time.time_ns(), key=KEY)
        assert rx.filter.offer(before) is None and rx.filter.rejected["before_start"] == 1
        assert rx.filter.offer(after) is not None
    finally:
        rx.sock.close()
