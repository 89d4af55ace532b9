"""Runtime cycle: shared observation/action code, failsafe reasons and recovery, telemetry."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from jugglerl.deploy.export import OnnxPolicy
from jugglerl.deploy.lcp import MODE_CTBR, MODE_HOVER, StateMsg, pack
from jugglerl.deploy.runtime import Runtime, RuntimeConfig, state_observation
from jugglerl.deploy.telemetry import read_telemetry
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv, action_to_ctbr

from .fakes import FakeSource, ListSink

TASK = TaskConfig.preset("real")
STATE = StateMsg((0.0, 0.0, 1.0), (0.9961947, 0.0, 0.0, 0.0871557), (0.2, 0.0, 0.0), (0.0, 0.0, 0.0),
                 (0.0, 0.0, 1.6), (0.0, 0.0, -2.0))


class NanPolicy:
    meta = {}

    def __call__(self, obs):
        return np.full((obs.shape[0], 4), np.nan, dtype=np.float32)


def test_observation_is_the_training_observation():
    env = JuggleEnv(TASK, num_envs=4, seed=0)
    env.step(torch.zeros(4, 4))
    s = env.state
    want = env.observations()[0]
    for i in range(4):
        msg = StateMsg(tuple(s.pos[i].tolist()), tuple(s.quat[i].tolist()), tuple(s.vel[i].tolist()),
                       tuple(s.omega[i].tolist()), tuple(s.ball_pos[i].tolist()), tuple(s.ball_vel[i].tolist()))
        np.testing.assert_allclose(state_observation(msg)[0], want[i].numpy(), atol=1e-6)


def test_fresh_state_gives_the_policys_ctbr_and_failsafe_covers_every_reason(onnx_path, tmp_path):
    policy = OnnxPolicy(onnx_path)
    src, sink = FakeSource(), ListSink()
    rt = Runtime(policy, src, sink, TASK, RuntimeConfig(stale_after=0.05))
    t = 10**15
    cmd, row = rt.cycle(now_ns=t)  # nothing received yet
    assert cmd.mode == MODE_HOVER and row["reason"] == "no_state"
    assert cmd.thrust == pytest.approx(TASK.sim.quad.mass * 9.81) and cmd.rates == (0.0, 0.0, 0.0)

    src.offer(pack(STATE, 1, stamp_ns=t), rx_ns=t)
    cmd, row = rt.cycle(now_ns=t + 5_000_000)  # arrived 5 ms ago: fresh
    assert cmd.mode == MODE_CTBR and row["failsafe"] == 0
    obs = state_observation(STATE)
    if policy.bounce_features:  # first observation of the stream: no bounce or apex seen yet (features 0)
        obs = np.concatenate((obs, np.zeros((1, policy.obs_dim - obs.shape[1]), dtype=np.float32)), axis=1)
    action = policy(obs)
    want = action_to_ctbr(torch.from_numpy(action), TASK)[0].numpy()
    np.testing.assert_allclose([cmd.thrust, *cmd.rates], want, rtol=1e-6)
    assert row["state_age_s"] == pytest.approx(0.005)

    cmd, row = rt.cycle(now_ns=t + 60_000_000)  # 60 ms old: stale
    assert cmd.mode == MODE_HOVER and row["reason"] == "stale"
    # level hover keeps the yaw of the last good state (10 deg about z)
    assert cmd.quat == pytest.approx(STATE.quat, abs=1e-6)

    src.offer(pack(STATE, 2, stamp_ns=t + 70_000_000), rx_ns=t + 70_000_000)  # fresh again: recovers
    assert rt.cycle(now_ns=t + 71_000_000)[0].mode == MODE_CTBR and not rt.in_failsafe

    src.offer(b"garbage", rx_ns=t + 71_500_000)  # only malformed data since the last cycle
    cmd, row = rt.cycle(now_ns=t + 72_000_000)
    assert cmd.mode == MODE_HOVER and row["reason"] == "malformed"
    src.offer(pack(STATE, 2, stamp_ns=t + 70_000_000), rx_ns=t + 72_500_000)  # a duplicate is not "malformed"
    src.offer(pack(STATE, 3, stamp_ns=t + 73_000_000), rx_ns=t + 73_000_000)
    assert rt.cycle(now_ns=t + 74_000_000)[0].mode == MODE_CTBR

    assert rt.failsafe_counts == {"no_state": 1, "stale": 1, "malformed": 1, "implausible": 0,
                                  "non_finite_action": 0}
    assert len(sink.sent) == 6


def test_non_finite_policy_output_sends_hover():
    src, sink = FakeSource(), ListSink()
    rt = Runtime(NanPolicy(), src, sink, TASK, RuntimeConfig(check_mapping=False))
    src.offer(pack(STATE, 1, stamp_ns=10**15), rx_ns=10**15)
    cmd, row = rt.cycle(now_ns=10**15 + 1000)
    assert cmd.mode == MODE_HOVER and row["reason"] == "non_finite_action"
    assert rt.failsafe_counts["non_finite_action"] == 1


def test_action_mapping_mismatch_fails_at_start_up(onnx_path):
    other = TASK.with_overrides(rate_max=2.0)
    with pytest.raises(ValueError, match="rate_max"):
        Runtime(OnnxPolicy(onnx_path), FakeSource(), ListSink(), other)


def test_run_keeps_the_grid_and_writes_telemetry(onnx_path, tmp_path):
    import socket

    from jugglerl.deploy.transport import LcpUdpReceiver

    src = LcpUdpReceiver("127.0.0.1", 0)
    sink = ListSink()
    tel = tmp_path / "t.csv"
    rt = Runtime(OnnxPolicy(onnx_path), src, sink, TASK, RuntimeConfig(rate_hz=50.0, duration=0.3), telemetry=tel)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.sendto(pack(STATE, 1), src.address)
    summary = rt.run()
    rt.close()
    s.close()
    t = read_telemetry(tel)
    assert summary["cycles"] + summary["overruns"] == 15 == len(t["cycle"]) + summary["overruns"]
    np.testing.assert_allclose(np.diff(t["deadline_s"]), 0.02 * np.diff(t["cycle"]), atol=1e-9)  # no drift
    assert (t["late_s"] >= 0).all()
    assert t["failsafe"][0] == 0 and t["failsafe"][-1] == 1  # the single state went stale
    from jugglerl.cli import main

    assert main(["deploy", "plot", str(tel), "--out", str(tmp_path / "t.png")]) == 0
    assert (tmp_path / "t.png").stat().st_size > 10_000


def test_realtime_priority_is_validated():
    from jugglerl.deploy.realtime import scheduler_name, set_realtime

    set_realtime(0)  # off: nothing changes
    assert scheduler_name() in ("SCHED_OTHER", "unknown") or scheduler_name().startswith("SCHED_FIFO")
    with pytest.raises(ValueError, match="1..99"):
        set_realtime(100)


def test_mavlink_level_attitude_keeps_yaw_in_ned():
    import math

    from jugglerl.deploy.mavlink_sink import level_quat_ned

    yaw = 0.4  # z-up world, counter-clockwise seen from above
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    w, x, y, z = level_quat_ned(q)
    assert (x, y) == (0.0, 0.0)
    assert 2 * math.atan2(z, w) == pytest.approx(-yaw)  # NED yaw is clockwise: the sign flips


def test_batched_stream_observation_is_the_single_stream_observation_per_row():
    """The observation builder over N streams (the twin's ticking rows) computes per row what a
    one-stream builder computes, whichever rows tick together."""
    from jugglerl.task.bounce_memory import StreamObservation

    n, dt, g = 3, 0.02, 9.81
    rows_obs = StreamObservation(True, dt, g, n)
    streams = [StreamObservation(True, dt, g) for _ in range(n)]
    rng = np.random.default_rng(0)
    seen = 0
    for k in range(60):
        ticking = np.array([i for i in range(n) if (k + i) % (i + 1) == 0])  # rows tick on their own schedules
        obs = rng.normal(size=(ticking.size, 24)).astype(np.float32)
        obs[:, 23] = 0.2  # ball just above the drone; vertical velocity jumps make bounces
        obs[:, 20] = np.where(k % 5 == 0, 3.0, -2.0)
        got = rows_obs(obs, rows=ticking)
        for j, i in enumerate(ticking):
            want = streams[i](obs[j:j + 1])
            np.testing.assert_array_equal(got[j], want[0])
            seen += int(want[0, 24] > 0)
    assert seen > 10  # the bounce features were exercised


def test_check_action_mapping_refuses_an_onnx_file_exported_for_other_constants():
    import json
    from types import SimpleNamespace

    from jugglerl.deploy.runtime import check_action_mapping
    from jugglerl.task.config import TaskConfig
    from jugglerl.task.interface import action_mapping

    task = TaskConfig.preset("real")
    good = SimpleNamespace(path="p.onnx", meta={"action_mapping": json.dumps(action_mapping(task))})
    check_action_mapping(good, task)
    for key in ("thrust_max_acc", "mass", "rate_max"):
        stored = {**action_mapping(task), key: action_mapping(task)[key] * 1.1}
        bad = SimpleNamespace(path="p.onnx", meta={"action_mapping": json.dumps(stored)})
        with pytest.raises(ValueError, match=f"action_mapping.{key} = "):
            check_action_mapping(bad, task)
    with pytest.raises(ValueError, match="action_mapping.thrust_max_acc = None"):
        check_action_mapping(SimpleNamespace(path="p.onnx", meta={}), task)
