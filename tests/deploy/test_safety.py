"""The runtime fail-safe: triggers, the latch in the control cycle, and the hold/land controller on the simulator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from jugglerl.deploy.lcp import MODE_CTBR, STATE_DIM, STATE_SLICES
from jugglerl.deploy.runtime import ControlBank, RuntimeConfig
from jugglerl.deploy.safety import (
    SafetyBank,
    SafetyConfig,
    hold_command,
    setpoint,
    stopping_point,
    tilt_acceleration,
    triggers,
)
from jugglerl.physics.sim import reset, step
from jugglerl.task.config import TaskConfig

TASK = TaskConfig.preset("real")
CFG = SafetyConfig()
S = STATE_SLICES


def state(pos=(0.0, 0.0, 1.0), quat=(1.0, 0.0, 0.0, 0.0), vel=(0.3, 0.0, 0.5), ball_pos=(0.05, 0.0, 1.5),
          ball_vel=(0.0, 0.0, -1.0)) -> np.ndarray:
    """(1, 19) state: a nominal juggling state unless overridden."""
    v = np.zeros((1, STATE_DIM))
    for name, x in (("pos", pos), ("quat", quat), ("vel", vel), ("ball_pos", ball_pos), ("ball_vel", ball_vel)):
        v[0, S[name]] = x
    return v


def tilted(deg: float) -> tuple[float, float, float, float]:
    h = math.radians(deg) / 2
    return (math.cos(h), math.sin(h), 0.0, 0.0)


@pytest.mark.parametrize(("kw", "age", "want"), [
    ({}, 0.01, None),
    ({"pos": (0.0, 0.0, 1.0), "ball_pos": (0.0, 0.0, 1.056)}, 0.01, None),  # ball on the racket
    ({"quat": tilted(40.0)}, None, None),
    ({"pos": (1.6, 0.0, 1.0)}, None, "box"),
    ({"pos": (0.0, -1.55, 1.0)}, None, "box"),
    ({"pos": (0.0, 0.0, 0.45), "ball_pos": (0.0, 0.0, 1.0)}, None, "box"),
    ({"pos": (0.0, 0.0, 2.7), "ball_pos": (0.0, 0.0, 3.0)}, None, "box"),
    ({"quat": tilted(65.0)}, None, "tilt"),
    ({"vel": (0.5, 0.5, 4.1)}, None, "speed"),
    ({"vel": (3.0, 3.0, 0.0)}, None, "speed"),  # its stopping point is out too: the measured limit names it
    ({"pos": (1.0, 0.0, 1.0), "vel": (2.0, 0.0, 0.0)}, None, "box_ahead"),  # stops at 1.87 m
    ({"pos": (0.3, -1.3, 1.0), "vel": (0.0, -1.5, 0.0)}, None, "box_ahead"),  # 1.825 m
    ({"pos": (0.3, -1.1, 1.0), "vel": (0.0, -1.4, 0.0)}, None, None),  # 1.57 m: inside ahead_xy
    ({"pos": (1.0, 0.0, 1.0), "vel": (-2.0, 0.0, 0.0)}, None, None),  # moving in
    ({"pos": (1.2, 0.0, 1.0), "vel": (0.8, 0.0, 0.0)}, None, None),  # stops at 1.39 m
    ({"ball_pos": (0.0, 0.0, 1.055 - 0.31)}, None, "ball_below"),
    ({}, 0.6, "ball_timeout"),
    ({}, float("nan"), None),
])
def test_each_trigger_fires_on_its_state_and_not_on_a_nominal_one(kw, age, want):
    ages = None if age is None else np.array([age])
    assert triggers(state(**kw), ages, TASK, CFG) == [want]


def test_stopping_point_is_the_coast_then_the_constant_deceleration_distance():
    xy, v = np.array([[0.5, -0.2]]), np.array([[2.0, -1.0]])
    cfg = replace(CFG, brake_acc=4.0, brake_delay_s=0.05)
    want = [0.5 + 2.0 * 0.05 + 4.0 / 8.0, -0.2 - 1.0 * 0.05 - 1.0 / 8.0]
    assert stopping_point(xy, v, cfg)[0] == pytest.approx(want)
    assert stopping_point(xy, v, replace(CFG, brake_acc=math.inf)).tolist() == xy.tolist()
    a = np.array([[3.0, 0.0]])  # still speeding up along x for d
    v1 = 2.0 + 3.0 * 0.05
    want_x = 0.5 + 2.0 * 0.05 + 0.5 * 3.0 * 0.05**2 + v1 * v1 / 8.0
    assert stopping_point(xy, v, cfg, a)[0, 0] == pytest.approx(want_x)
    fast_out = state(pos=(1.0, 0.0, 1.0), vel=(2.0, 0.0, 0.0))
    assert triggers(fast_out, None, TASK, replace(CFG, brake_acc=math.inf, brake_delay_s=0.0)) == [None]
    # the look-ahead limit is never inside the box
    assert triggers(state(pos=(1.4, 0.0, 1.0), vel=(0.1, 0.0, 0.0)), None, TASK, replace(CFG, ahead_xy=1.0)) == [None]
    assert triggers(state(pos=(1.85, 0.0, 1.0), vel=(0.0, 0.0, 0.0)), None, TASK, replace(CFG, box_xy=1.9)) == [None]


def test_tilt_acceleration_is_g_tan_tilt_toward_the_tilt():
    q = (math.cos(math.radians(20) / 2), 0.0, math.sin(math.radians(20) / 2), 0.0)  # body z toward +x
    bz = np.array([[math.sin(math.radians(20)), 0.0, math.cos(math.radians(20))], [0.0, 0.0, 1.0]])
    acc = tilt_acceleration(bz, 9.81)
    assert acc[0] == pytest.approx([9.81 * math.tan(math.radians(20)), 0.0]) and acc[1].tolist() == [0.0, 0.0]
    # tilted outward while moving out: the look-ahead fires earlier than for the level drone
    moving = {"pos": (0.85, 0.0, 1.0), "vel": (1.8, 0.0, 0.0)}  # level: 0.85 + 0.18 + 0.54 = 1.57 m
    assert triggers(state(**moving), None, TASK, CFG) == [None]
    assert triggers(state(**moving, quat=q), None, TASK, CFG) == ["box_ahead"]  # 0.85 + 0.198 + 0.775 = 1.82
    assert triggers(state(**moving, quat=q), None, TASK, replace(CFG, ahead_tilt=False)) == [None]


def test_config_errors_and_the_box_inside_the_arena():
    with pytest.raises(ValueError, match="SafetyConfig.hold_z"):
        SafetyConfig(hold_z=3.0)
    with pytest.raises(ValueError, match="SafetyConfig.max_speed"):
        SafetyConfig(max_speed=float("nan"))
    for bad in ({"brake_acc": 0.0}, {"brake_acc": float("nan")}, {"brake_delay_s": -0.1}, {"brake_delay_s": 2.0}):
        with pytest.raises(ValueError, match=f"SafetyConfig.{next(iter(bad))}"):
            SafetyConfig(**bad)
    with pytest.raises(ValueError, match="strictly inside"):
        SafetyConfig(box_xy=2.0).check_task(TASK)
    with pytest.raises(ValueError, match="ahead_xy must lie below"):
        SafetyConfig(ahead_xy=2.0).check_task(TASK)
    with pytest.raises(ValueError, match="strictly inside"):
        SafetyConfig(box_z=(0.2, 2.6), hold_z=1.0, land_z=0.0).check_task(TASK)
    lo, hi = TASK.quad_z_bounds
    assert CFG.box_xy < TASK.quad_xy_bound and lo < CFG.box_z[0] and CFG.box_z[1] < hi


class CountingPolicy:
    meta: dict = {}

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, obs):
        self.calls += 1
        return np.zeros((obs.shape[0], 4), dtype=np.float32)


def decide(bank: ControlBank, vehicles, t_ns: int, values: np.ndarray, ages=None):
    k = len(vehicles)
    return bank.decide(np.array(vehicles), np.full(k, t_ns), np.full(k, 1 + t_ns // 10**6), np.full(k, t_ns),
                       np.full(k, t_ns), values, np.zeros(k, dtype=np.int64), ages)


def test_the_latch_stops_the_policy_until_cleared():
    pol = CountingPolicy()
    bank = ControlBank(pol, TASK, RuntimeConfig(), 2)
    t = 10**12
    both = np.concatenate((state(), state(ball_pos=(0.0, 0.0, 0.5))))
    d = decide(bank, [0, 1], t, both)
    assert d.safety == [None, "ball_below"] and d.reasons == [None, None] and pol.calls == 1
    assert bank.safety.hold_xy[1].tolist() == [0.0, 0.0] and int(bank.safety.latch_ns[1]) == t
    d = decide(bank, [1], t + 20_000_000, state())  # a nominal state again: still latched, no policy call
    assert d.safety == ["ball_below"] and pol.calls == 1 and d.mode[0] == MODE_CTBR and np.isnan(d.actions[0]).all()
    assert d.thrust[0] > 0 and bank.safety.cycles[1] == 2  # the hold flies from the latching cycle on
    bank.safety.clear([1])
    d = decide(bank, [1], t + 40_000_000, state())
    assert d.safety == [None] and pol.calls == 2
    off = ControlBank(pol, TASK, RuntimeConfig(safety=SafetyConfig(enabled=False)), 1)
    assert decide(off, [0], t, state(ball_pos=(0.0, 0.0, 0.5))).safety == [None]


def test_hold_xy_is_clamped_into_the_box():
    bank = SafetyBank(CFG, TASK, 1)
    bank.check(np.array([0]), np.array([0]), state(pos=(1.7, -1.6, 1.0)), None)
    assert bank.trigger == ["box"] and bank.hold_xy[0].tolist() == [1.5, -1.5]


def fly(values0: np.ndarray, seconds: float, hold_xy, cfg: SafetyConfig = CFG):
    """Fly the hold/land controller on the simulator at 50 Hz from (1, 19) ``values0``; (T, 3) positions,
    (T, 3) velocities, times (T,)."""
    sim = TASK.sim
    pos0 = torch.tensor(values0[:, S["pos"]])
    s = reset(sim, pos0, torch.tensor([[50.0, 0.0, 5.0]], dtype=torch.float64))  # ball far away
    s = s.replace(vel=torch.tensor(values0[:, S["vel"]]), quat=torch.tensor(values0[:, S["quat"]]))
    ps, vs, ts = [], [], []
    for k in range(int(round(seconds / sim.control_dt))):
        t = k * sim.control_dt
        v = np.concatenate([x.double().numpy() for x in (s.pos, s.quat, s.vel, s.omega, s.ball_pos, s.ball_vel)], 1)
        ref_p, ref_v, down = setpoint(cfg, np.asarray([hold_xy], float), np.array([t]))
        thrust, rates = hold_command(v, ref_p, ref_v, TASK, cfg)
        if down[0] and v[0, 2] < cfg.land_z + cfg.idle_below_m:
            thrust[:], rates[:] = 0.0, 0.0
        s, _ = step(s, torch.tensor([[thrust[0], *rates[0]]]), sim)
        ps.append(s.pos[0].double().numpy().copy())
        vs.append(s.vel[0].double().numpy().copy())
        ts.append(t + sim.control_dt)
    return np.array(ps), np.array(vs), np.array(ts)


def test_hold_brings_a_moving_displaced_drone_to_rest_at_the_hold_point_inside_the_box():
    """From 1 m/s sideways and 0.5 m/s up, 0.4 m above the hold point, tilted 20 deg: with
    omega_n = 2 rad/s and zeta = 0.9 the error decays as ~exp(-1.8 t), so after 3 s under 5 cm."""
    start = state(pos=(0.6, -0.5, 1.4), vel=(1.0, -0.4, 0.5), quat=tilted(20.0))
    hold_xy = (0.6, -0.5)
    p, v, t = fly(start, 3.0 + 1e-9, hold_xy, replace(CFG, hold_s=10.0))
    ref = np.array([*hold_xy, CFG.hold_z])
    assert np.linalg.norm(p[-1] - ref) < 0.05 and np.linalg.norm(v[-1]) < 0.05
    lo, hi = CFG.box_z
    assert (np.abs(p[:, :2]) <= CFG.box_xy).all() and (p[:, 2] >= lo).all() and (p[:, 2] <= hi).all()
    assert np.abs(p[:, 0] - hold_xy[0]).max() < 0.5  # the overshoot of a 1 m/s start stays small


def test_a_fast_drift_latched_by_the_look_ahead_stops_inside_the_arena_and_at_the_box_edge_would_not():
    """2.5 m/s outward: latched where the stopping point first passes ``ahead_xy`` (x = 0.55 m: 0.55 + 0.25 +
    6.25 / 6 = 1.84 > 1.8), the hold stops the drone inside the box; latched at the box edge itself (the
    position-only box, x = 1.5 m) the same hold leaves the arena (2 m): it needs ~0.45 m to brake at
    g tan 35 deg plus the turn."""
    v0 = (2.5, 0.0, 0.0)
    latch = state(pos=(0.55, 0.0, 1.0), vel=v0)
    assert triggers(latch, None, TASK, CFG) == ["box_ahead"]
    assert triggers(state(pos=(0.5, 0.0, 1.0), vel=v0), None, TASK, CFG) == [None]
    p, _, _ = fly(latch, 2.0, (0.55, 0.0), replace(CFG, hold_s=10.0))
    assert np.abs(p[:, 0]).max() < CFG.box_xy
    p_edge, _, _ = fly(state(pos=(1.5, 0.0, 1.0), vel=v0), 2.0, (1.5, 0.0), replace(CFG, hold_s=10.0))
    assert np.abs(p_edge[:, 0]).max() > TASK.quad_xy_bound


def test_landing_descends_monotonically_at_the_configured_rate_then_idles():
    cfg = replace(CFG, hold_s=1.0, land_speed=0.3)
    p, v, t = fly(state(pos=(0.2, 0.1, 1.0), vel=(0.0, 0.0, 0.0)), 1.0 + 3.8, (0.2, 0.1), cfg)
    land = (t >= cfg.hold_s) & (p[:, 2] > cfg.land_z + cfg.idle_below_m + 0.05)
    z = p[land, 2]
    assert z.size > 100 and (np.diff(z) < 1e-4).all()  # monotonic (float noise aside)
    steady = land & (t >= cfg.hold_s + 1.5)  # the PD's catch-up after the set-point starts moving has decayed
    rate = -np.polyfit(t[steady], p[steady, 2], 1)[0]
    assert rate == pytest.approx(cfg.land_speed, rel=0.05)
    assert np.abs(p[:, :2] - np.array([0.2, 0.1])).max() < 0.02  # stays over the hold point
    assert p[-1, 2] < cfg.land_z + cfg.idle_below_m  # reached the floor's set-point, motors idle


def test_cli_flags_tune_or_disable_the_failsafe_and_state_its_defaults():
    from jugglerl.cli import build_parser
    from jugglerl.commands.options import FAILSAFE_BOX_Z, FAILSAFE_FLAGS, failsafe_config

    for _, (name, _, default, _) in FAILSAFE_FLAGS.items():
        assert getattr(CFG, name) == default
    assert CFG.box_z == FAILSAFE_BOX_Z
    base = ["deploy", "run", "--policy", "p.onnx", "--state", "lcp://127.0.0.1:9000", "--command",
            "lcp://127.0.0.1:9001"]
    args = build_parser().parse_args(base)
    assert failsafe_config(args, CFG) == CFG
    args = build_parser().parse_args([*base, "--no-failsafe", "--failsafe-box-xy", "1.5", "--failsafe-box-z", "0.6",
                                      "2.0", "--failsafe-max-speed", "3"])
    assert failsafe_config(args, CFG) == replace(CFG, enabled=False, box_xy=1.5, box_z=(0.6, 2.0), max_speed=3.0)
    args = build_parser().parse_args(["experiment", "real-world", "--failsafe-hold-z", "5"])
    with pytest.raises(ValueError, match="^--failsafe-hold-z must be inside box_z"):
        failsafe_config(args, CFG)


def test_a_failsafe_flag_outside_the_tasks_arena_is_refused_by_its_flag_before_anything_runs():
    from jugglerl.cli import build_parser
    from jugglerl.commands.options import failsafe_config

    task = TASK
    args = build_parser().parse_args(["experiment", "real-world", "--failsafe-ahead-xy", "2.5"])
    failsafe_config(args, CFG)  # without the task nothing knows the arena yet
    with pytest.raises(ValueError, match=r"^--failsafe-ahead-xy must lie below the drone_out bound .* 2.0 m of task"):
        failsafe_config(args, CFG, task)
    args = build_parser().parse_args(["experiment", "real-world", "--failsafe-box-xy", "2.2"])
    with pytest.raises(ValueError, match="^fail-safe flags: SafetyConfig: the soft box"):
        failsafe_config(args, CFG, task)
    args = build_parser().parse_args(["experiment", "real-world", "--failsafe-ahead-xy", "2.5", "--no-failsafe"])
    assert not failsafe_config(args, CFG, task).enabled  # off: its box is not checked


def test_runtime_telemetry_and_summary_name_the_trigger(onnx_path):
    from jugglerl.deploy.export import OnnxPolicy
    from jugglerl.deploy.lcp import StateMsg, pack
    from jugglerl.deploy.runtime import Runtime

    from .fakes import FakeSource, ListSink

    src = FakeSource()
    rt = Runtime(OnnxPolicy(onnx_path), src, ListSink(), TASK, RuntimeConfig())
    t = 10**15
    v = state(ball_pos=(0.0, 0.0, 0.4))[0]
    src.offer(pack(StateMsg.from_values(tuple(float(x) for x in v)), 1, stamp_ns=t), rx_ns=t)
    cmd, row = rt.cycle(now_ns=t)
    assert row["safety"] == "ball_below" and row["safety_phase"] == "hold" and row["failsafe"] == 0
    assert cmd.mode == MODE_CTBR and rt.summary()["safety"] == {"trigger": "ball_below", "at_s": None, "cycles": 1}
