"""Adversarial probes on loopback: forged but well-formed datagrams must not disable the failsafe,
lock out the real stream, or reach the policy with an implausible state."""

from __future__ import annotations

import socket
import time

from jugglerl.deploy.export import OnnxPolicy
from jugglerl.deploy.lcp import MODE_CTBR, MODE_HOVER, StateMsg, pack
from jugglerl.deploy.runtime import Runtime, RuntimeConfig
from jugglerl.deploy.transport import LcpUdpReceiver
from jugglerl.task.config import TaskConfig

from .fakes import FakeSource, ListSink

TASK = TaskConfig.preset("real")
STATE = StateMsg((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                 (0.0, 0.0, 1.6), (0.0, 0.0, -2.0))


def _drain_until(rx, n_seen: int, timeout: float = 2.0) -> None:
    end = time.monotonic() + timeout
    while rx.filter.accepted + rx.filter.rejected_total < n_seen and time.monotonic() < end:
        rx.drain()


def test_future_timestamp_and_sequence_jump_neither_lock_out_the_stream_nor_disable_the_failsafe(onnx_path):
    rx = LcpUdpReceiver("127.0.0.1", 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rt = Runtime(OnnxPolicy(onnx_path), rx, ListSink(), TASK, RuntimeConfig(stale_after=0.05))
    try:
        now = time.time_ns()
        for seq in range(5):
            tx.sendto(pack(STATE, seq, now), rx.address)
        _drain_until(rx, 5)
        # one forged datagram: sequence +1e6, sender clock an hour ahead
        tx.sendto(pack(STATE, 10**6, now + 3600 * 10**9), rx.address)
        for seq in range(5, 10):
            tx.sendto(pack(STATE, seq, time.time_ns()), rx.address)
        _drain_until(rx, 11)
        assert rx.latest.seq == 9, "the real stream was locked out by a sequence jump"
        assert rt.cycle()[0].mode == MODE_CTBR
        time.sleep(0.08)  # the stream stops: the state must go stale on the receiver's clock
        cmd, row = rt.cycle()
        assert cmd.mode == MODE_HOVER and row["reason"] == "stale"
    finally:
        tx.close()
        rt.close()


def test_a_lone_future_timestamp_still_goes_stale_on_the_receivers_clock(onnx_path):
    rx = LcpUdpReceiver("127.0.0.1", 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rt = Runtime(OnnxPolicy(onnx_path), rx, ListSink(), TASK, RuntimeConfig(stale_after=0.05))
    try:
        tx.sendto(pack(STATE, 0, time.time_ns() + 3600 * 10**9), rx.address)  # an hour ahead: outside the window
        _drain_until(rx, 1)
        assert rx.latest is None and rx.filter.rejected["future_stamp"] == 1
        tx.sendto(pack(STATE, 1, time.time_ns() + 400 * 10**6), rx.address)  # sender clock runs 0.4 s ahead
        _drain_until(rx, 2)
        assert rx.latest is not None
        time.sleep(0.08)
        cmd, row = rt.cycle()
        assert cmd.mode == MODE_HOVER and row["reason"] == "stale"
        assert row["state_age_s"] >= 0.05
    finally:
        tx.close()
        rt.close()


def test_implausible_state_goes_to_failsafe_not_to_the_policy(onnx_path):
    rx = LcpUdpReceiver("127.0.0.1", 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink = ListSink()
    rt = Runtime(OnnxPolicy(onnx_path), rx, sink, TASK, RuntimeConfig(stale_after=0.05))
    try:
        cases = [
            StateMsg((1e30, -1e30, 1e30), STATE.quat, STATE.vel, STATE.omega, STATE.ball_pos, STATE.ball_vel),
            StateMsg(STATE.pos, STATE.quat, (0.0, 0.0, 500.0), STATE.omega, STATE.ball_pos, STATE.ball_vel),
            StateMsg(STATE.pos, STATE.quat, STATE.vel, (0.0, 900.0, 0.0), STATE.ball_pos, STATE.ball_vel),
            StateMsg(STATE.pos, STATE.quat, STATE.vel, STATE.omega, (0.0, 0.0, 1e30), STATE.ball_vel),
        ]
        for i, msg in enumerate(cases):
            tx.sendto(pack(msg, i + 1), rx.address)
            _drain_until(rx, i + 1)
            assert rx.latest is not None and rx.latest.seq == i + 1
            cmd, row = rt.cycle()
            assert cmd.mode == MODE_HOVER and row["reason"] == "implausible", (i, row)
        tx.sendto(pack(STATE, 10), rx.address)  # a plausible state resumes the policy
        _drain_until(rx, len(cases) + 1)
        assert rt.cycle()[0].mode == MODE_CTBR
    finally:
        tx.close()
        rt.close()


def test_clock_offset_is_absorbed_but_a_late_datagram_is_stale(onnx_path):
    src = FakeSource()
    rt = Runtime(OnnxPolicy(onnx_path), src, ListSink(), TASK, RuntimeConfig(stale_after=0.05))
    t, ahead = 10**12, 400 * 10**6  # the sender's clock runs 0.4 s ahead (inside the window), constantly
    wall = 1_700_000_000 * 10**9 - t  # receiver CLOCK_REALTIME - CLOCK_MONOTONIC
    for k in range(5):  # 5 ms transport delay each
        rx = t + k * 10**7 + 5 * 10**6
        src.filter.offer(pack(STATE, k, wall + t + ahead + k * 10**7), rx_ns=rx, wall_ns=wall + rx)
        cmd, row = rt.cycle(now_ns=t + k * 10**7 + 6 * 10**6)
        assert cmd.mode == MODE_CTBR and row["state_age_s"] < 0.002  # the offset does not count
    # a datagram that travelled 70 ms longer than the others arrives "fresh" but is old
    rx = t + 5 * 10**7 + 75 * 10**6
    src.filter.offer(pack(STATE, 5, wall + t + ahead + 5 * 10**7), rx_ns=rx, wall_ns=wall + rx)
    cmd, row = rt.cycle(now_ns=t + 5 * 10**7 + 76 * 10**6)
    assert cmd.mode == MODE_HOVER and row["reason"] == "stale" and row["state_age_s"] > 0.07
