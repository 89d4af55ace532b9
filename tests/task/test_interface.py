"""The task interface (jugglerl.task.interface): layout, action mapping, derived constants, light imports."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from jugglerl.deploy.mavlink_sink import MavlinkSinkConfig
from jugglerl.params import QuadParams
from jugglerl.task.config import TaskConfig
from jugglerl.task.interface import (
    ACTION_DIM,
    ACTION_MAPPING_FORMULA,
    OBS_NAMES,
    OBS_SLICES,
    POLICY_OBS_DIM,
    action_mapping,
    action_to_ctbr,
    ctbr_to_action,
    hover_action,
    max_collective_thrust,
    obs_part,
)
from jugglerl.task.observations import policy_observation


def test_slices_cover_the_observation_and_match_the_builder() -> None:
    cols = sorted(c for s in OBS_SLICES.values() for c in range(s.start, s.stop))
    assert cols == list(range(POLICY_OBS_DIM)) and len(OBS_NAMES) == POLICY_OBS_DIM
    gen = torch.Generator().manual_seed(0)
    pos, vel, bp, bv = (torch.randn(5, 3, generator=gen) for _ in range(4))
    quat = torch.nn.functional.normalize(torch.randn(5, 4, generator=gen), dim=-1)
    obs = policy_observation(pos, quat, vel, bp, bv)
    assert torch.equal(obs_part(obs, "quad_pos"), pos) and torch.equal(obs_part(obs, "ball_vel"), bv)
    assert torch.allclose(obs_part(obs, "rel_pos"), bp - pos)
    assert obs_part(obs, "rot").shape == (5, 3, 3)
    with pytest.raises(KeyError, match="valid: quad_pos"):
        obs_part(obs, "nope")


def test_hover_action_maps_to_the_weight_and_actions_are_clipped() -> None:
    cfg = TaskConfig.preset("real")
    ctbr = action_to_ctbr(hover_action(cfg).unsqueeze(0), cfg)
    quad = cfg.sim.quad
    assert ctbr.shape == (1, ACTION_DIM)
    assert torch.allclose(ctbr[0], torch.tensor([quad.mass * quad.gravity, 0.0, 0.0, 0.0]), atol=1e-5)
    big = action_to_ctbr(torch.tensor([[5.0, -5.0, 2.0, 0.0]]), cfg)
    assert torch.allclose(big[0, 1:], torch.tensor([-cfg.rate_max, cfg.rate_max, 0.0]))


def test_ctbr_to_action_inverts_the_env_mapping() -> None:
    from jugglerl.registry import make_task
    from jugglerl.task.env import JuggleEnv

    task = make_task("paper-sim")
    env = JuggleEnv(task, 3)
    a = torch.tensor([[0.3, -0.2, 0.5, 0.1], [-0.9, 0.0, 0.0, 0.0], [1.0, 1.0, -1.0, 0.5]])
    cmd = env.action_to_command(a)
    back = ctbr_to_action(cmd[:, 0], cmd[:, 1:], task)
    assert torch.allclose(back, a, atol=1e-6)
    assert torch.equal(ctbr_to_action(torch.tensor([1e3]), torch.tensor([[-50.0, 0.0, 50.0]]), task),
                       torch.tensor([[1.0, -1.0, 0.0, 1.0]]))  # clipped


def test_action_mapping_states_the_constants_of_action_to_ctbr() -> None:
    cfg = TaskConfig.preset("real")
    m = action_mapping(cfg)
    assert m == {"formula": ACTION_MAPPING_FORMULA, "thrust_max_acc": 15.0, "mass": cfg.sim.quad.mass,
                 "rate_max": cfg.rate_max}
    a = torch.tensor([[0.2, 0.5, -0.25, 1.0]])
    want = torch.tensor([[1.2 / 2 * m["thrust_max_acc"] * m["mass"], 0.5 * m["rate_max"], -0.25 * m["rate_max"],
                          m["rate_max"]]])
    assert torch.allclose(action_to_ctbr(a, cfg), want)
    stored = {"thrust_max_acc": 12.0, "rate_max": 2.0, "sim": {"quad": {"mass": 0.5}}}
    assert action_mapping(cfg, stored) == {"formula": ACTION_MAPPING_FORMULA, "thrust_max_acc": 12.0, "mass": 0.5,
                                           "rate_max": 2.0}
    assert action_mapping(cfg, {"sim": {}})["mass"] == cfg.sim.quad.mass


def test_mavlink_max_thrust_is_derived_from_the_airframe() -> None:
    assert MavlinkSinkConfig().max_thrust == pytest.approx(4 * QuadParams().f_max)
    assert max_collective_thrust(QuadParams(omega_max=1000.0)) == pytest.approx(4 * QuadParams().k_f * 1000.0**2)


def test_importing_the_deploy_runtime_does_not_load_the_simulator() -> None:
    code = ("import sys, jugglerl.deploy.runtime; "
            "print(sorted(m for m in sys.modules if m in ('jugglerl.physics.sim', 'jugglerl.task.env')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
