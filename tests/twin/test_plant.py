import numpy as np
import pytest
import torch

from jugglerl.params import QuadParams
from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import TransportEffects, twin_preset, with_changes
from jugglerl.twin.plant import Plant, perturbed_vehicle
from jugglerl.twin.sensing import ChannelBank, Published


def _drop_test(cfg, radius: float = 0.0) -> float:
    """Ball dropped from 0.5 m onto the hovering twin's racket; rebound speed / impact speed."""
    from dataclasses import replace

    task = TaskConfig.preset("real")
    task = replace(task, dr=replace(task.dr, quad_xy=(), quad_z=(), ball_xy=(), ball_z=()), release_height=1.6)
    plant = Plant(cfg, task, 1, seed=0)
    plant.state = plant.state.replace(ball_pos=torch.tensor([[radius, 0.0, 1.0 + 0.055 + 0.02 + 0.5]]))
    hover = torch.tensor([[plant.sim.quad.mass * 9.81, 0.0, 0.0, 0.0]])
    v_in = None
    for _ in range(200):
        before = plant.state.ball_vel[0, 2].item()
        plant.step(hover)
        if plant.last_events.contact[0]:
            v_in = before
            break
    assert v_in is not None
    plant.step(hover)
    return plant.state.ball_vel[0, 2].item() / -v_in


def test_drop_test_on_the_twin_reproduces_the_measured_restitution():
    cfg = with_changes(twin_preset("ideal"), racket={"enabled": True, "normal_tilt_deg": 0.0})
    assert _drop_test(cfg) == pytest.approx(0.82, abs=0.015)
    plain = with_changes(twin_preset("ideal"), racket={"enabled": True, "normal_tilt_deg": 0.0,
                                                       "measured_on_free_drone": False})
    assert _drop_test(plain) < 0.78  # taking 0.82 as intrinsic loses ~7 % on the free drone


def test_vehicle_is_one_draw_per_seed():
    cfg = twin_preset("paper")
    a, b = perturbed_vehicle(cfg, QuadParams(), 3), perturbed_vehicle(cfg, QuadParams(), 3)
    assert a == b and a != QuadParams() and a != perturbed_vehicle(cfg, QuadParams(), 4)
    assert perturbed_vehicle(twin_preset("ideal"), QuadParams(), 3) == QuadParams()


def test_thrust_spread_torques_the_airframe():
    from dataclasses import replace

    from jugglerl.params import SimParams
    from jugglerl.physics import make_step, reset

    for scale, expect_roll in (((1.0, 1.0, 1.0, 1.0), False), ((1.05, 1.0, 1.0, 1.0), True)):
        sim = SimParams(quad=replace(QuadParams(), rotor_thrust_scale=scale))
        s = reset(sim, torch.tensor([[0.0, 0.0, 1.0]]), torch.tensor([[0.0, 0.0, 3.0]]))
        step = make_step(sim)
        for _ in range(3):
            s, _ = step(s, torch.tensor([[QuadParams().mass * 9.81, 0.0, 0.0, 0.0]]))
        assert (s.omega.abs().max().item() > 1e-3) == expect_roll


def test_baseline_channel_delivers_in_order_lcp_newest_wins():
    vehicles = np.array([0])

    def publish(t: float, tag: float) -> Published:
        return Published(vehicles, np.full((1, 19), tag), np.array([t]), t, None)

    for kind in ("baseline", "lcp"):
        ch = ChannelBank(TransportEffects(kind=kind, latency_quantiles_s=((0.0, 1e-4), (1.0, 1e-4))), 1, [0],
                         0.005, drain_s=0.02)
        ch.q = ((0.0, 0.03), (1.0, 0.03))
        ch.send(publish(0.0, 1.0))  # 30 ms late
        ch.q = ((0.0, 1e-4), (1.0, 1e-4))
        ch.send(publish(0.005, 2.0))
        ch.deliver(vehicles, np.array([0.01]))
        if kind == "baseline":
            assert ch.latest_seq[0] == -1  # TCP: the second state waits behind the first
            ch.deliver(vehicles, np.array([0.031]))
            assert ch.latest_seq[0] == 2 and ch.rejected_stale[0] == 0
        else:
            assert ch.latest_seq[0] == 2 and ch.latest_values[0, 0] == 2.0  # UDP: the second overtakes
            assert ch.latest_rx_ns[0] == round((0.005 + 1e-4) * 1e9) and ch.latest_stamp_ns[0] == 5_000_000
            ch.deliver(vehicles, np.array([0.031]))
            assert ch.latest_seq[0] == 2 and ch.rejected_stale[0] == 1 and ch.accepted[0] == 1


def test_fixed_vehicle_offsets_in_closed_form():
    """mass_scale and motor_time_constant_scale multiply the parameter; thrust_spread_pattern s gives rotor
    factors 1 +- s by side (+y up): the same total thrust, no yaw and no pitch torque, a roll torque."""
    from jugglerl.physics.consts import ROTOR_ANGLES_DEG, ROTOR_SPIN

    q = QuadParams()
    still = with_changes(twin_preset("paper"), vehicle={"mass_rel_sigma": 0.0, "inertia_rel_sigma": 0.0,
                                                        "motor_time_constant_rel_sigma": 0.0,
                                                        "thrust_spread_rel_sigma": 0.0})
    v = perturbed_vehicle(with_changes(still, vehicle={"mass_scale": 1.05, "motor_time_constant_scale": 0.75,
                                                       "thrust_spread_pattern": 0.08}), q, 0)
    assert v.mass == pytest.approx(1.05 * q.mass)
    assert v.motor_time_constant == pytest.approx(0.75 * q.motor_time_constant)
    f = np.asarray(v.rotor_thrust_scale)
    assert f == pytest.approx([1.08, 1.08, 0.92, 0.92])
    ang = np.radians(ROTOR_ANGLES_DEG)
    assert f.sum() == pytest.approx(4.0) and (np.asarray(ROTOR_SPIN) * f).sum() == pytest.approx(0.0)
    assert (np.cos(ang) * f).sum() == pytest.approx(0.0) and (np.sin(ang) * f).sum() > 0.2
    # the defaults change nothing: the same airframe as without the fields
    assert perturbed_vehicle(twin_preset("paper"), q, 3) == perturbed_vehicle(
        with_changes(twin_preset("paper"), vehicle={"mass_scale": 1.0}), q, 3)
