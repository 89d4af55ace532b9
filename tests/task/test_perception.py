"""Observation latency and noise in training (``TaskConfig.perception``, task/perception.py)."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from jugglerl.physics import make_step
from jugglerl.task import step as task_step
from jugglerl.task.config import Perception, TaskConfig
from jugglerl.task.env import JuggleEnv
from jugglerl.task.interface import OBS_SLICES, POLICY_OBS_DIM
from jugglerl.task.observations import policy_observation
from jugglerl.task.overrides import apply_task_overrides
from jugglerl.training.config import RECIPES

D = POLICY_OBS_DIM


def _cfg(**perception: object) -> TaskConfig:
    return replace(TaskConfig.preset("real"), perception=Perception(**perception))


def test_off_by_default_and_the_policy_sees_the_truth() -> None:
    env = JuggleEnv(TaskConfig.preset("real"), 8, seed=0)
    assert env.task_state.seen is None and env.task_state.obs_delay is None
    r = env.step(env.hover_action.expand(8, 4))
    assert torch.equal(r.obs[:, :D], r.critic_obs[:, :D])


def test_full_step_delay_shows_the_previous_state() -> None:
    cfg = _cfg(delay_steps=(1.0, 1.0))
    physics = make_step(cfg.sim)
    state = task_step.initial_state(cfg, 16, torch.Generator().manual_seed(0), torch.device("cpu"))
    action = 0.2 * torch.randn(16, 4, generator=torch.Generator().manual_seed(1))
    prev = state.sim
    after, tr = task_step.step(cfg, physics, state, action, torch.Generator().manual_seed(2))
    obs, critic = task_step.observe(cfg, after, tr.obs_base)
    expected = policy_observation(prev.pos, prev.quat, prev.vel, prev.ball_pos, prev.ball_vel)
    assert torch.allclose(obs[:, :D], expected)
    assert torch.equal(critic[:, :D], tr.obs_base)  # the critic sees the state after the step
    assert not torch.allclose(obs[:, :D], tr.obs_base)


def test_noise_has_the_configured_std_and_consistent_relative_position() -> None:
    cfg = _cfg(ball_vel=0.05, quad_pos=0.002)
    env = JuggleEnv(cfg, 4096, seed=0)
    r = env.step(env.hover_action.expand(4096, 4))
    diff = r.obs[:, :D] - r.critic_obs[:, :D]
    assert diff[:, OBS_SLICES["ball_vel"]].std().item() == pytest.approx(0.05, rel=0.05)
    assert diff[:, OBS_SLICES["quad_pos"]].std().item() == pytest.approx(0.002, rel=0.05)
    assert diff[:, OBS_SLICES["quad_vel"]].abs().max().item() == 0.0
    seen = r.obs
    rel = seen[:, OBS_SLICES["ball_pos"]] - seen[:, OBS_SLICES["quad_pos"]]
    assert torch.allclose(seen[:, OBS_SLICES["rel_pos"]], rel, atol=1e-6)


def test_robust_recipe_runs_with_every_effect_on() -> None:
    cfg = apply_task_overrides(TaskConfig.preset("real"), RECIPES["robust"])
    assert cfg.perception.enabled and cfg.dr.motor_time_constant and cfg.dr.thrust_scale and cfg.bounce_features
    env = JuggleEnv(cfg, 32, seed=0)
    tm = env.state.motor_time_constant / cfg.sim.quad.motor_time_constant
    assert float(tm.min()) >= 0.8 - 1e-6 and float(tm.max()) <= 1.25 + 1e-6
    for _ in range(100):
        r = env.step(env.hover_action.expand(32, 4))
        assert torch.isfinite(r.obs).all() and torch.isfinite(r.critic_obs).all()
    assert r.obs.shape == (32, D + 2)


@pytest.mark.parametrize("item", ["perception.delay_steps=0,2", "perception.ball_vel=-1", "dr.thrust_scale=0,1",
                                  "dr.motor_time_constant=-1,1"])
def test_bad_values_are_refused_with_the_field_name(item: str) -> None:
    with pytest.raises(ValueError, match=item.split("=")[0].split(".")[1]):
        apply_task_overrides(TaskConfig.preset("real"), [item])


def test_action_delay_flies_the_blend_of_the_previous_and_the_new_command() -> None:
    d = 0.4
    cfg = _cfg(action_delay_steps=(d, d))
    physics = make_step(cfg.sim)
    state = task_step.initial_state(cfg, 16, torch.Generator().manual_seed(0), torch.device("cpu"))
    assert torch.allclose(state.action_delay, torch.full((16,), d, dtype=state.action_delay.dtype))
    prev_action = 0.3 * torch.randn(16, 4, generator=torch.Generator().manual_seed(1))
    state = replace(state, prev_action=prev_action.to(state.prev_action.dtype))
    action = 0.3 * torch.randn(16, 4, generator=torch.Generator().manual_seed(2))
    after, _ = task_step.step(cfg, physics, state, action, torch.Generator().manual_seed(3))
    blend = prev_action + (action - prev_action) * (1.0 - d)
    plain = replace(cfg, perception=Perception())
    expected, _ = task_step.step(plain, physics, replace(state, action_delay=None), blend,
                                 torch.Generator().manual_seed(3))
    assert torch.allclose(after.sim.pos, expected.sim.pos) and torch.allclose(after.sim.omega, expected.sim.omega)
    assert torch.equal(after.prev_action, action.to(after.prev_action.dtype))  # the policy's own action


def test_delay_jitter_keeps_the_observation_between_the_last_two_states() -> None:
    cfg = _cfg(delay_steps=(0.0, 0.0), delay_jitter_steps=1.0)
    physics = make_step(cfg.sim)
    state = task_step.initial_state(cfg, 512, torch.Generator().manual_seed(0), torch.device("cpu"))
    prev = policy_observation(state.sim.pos, state.sim.quat, state.sim.vel, state.sim.ball_pos, state.sim.ball_vel)
    action = 0.5 * torch.randn(512, 4, generator=torch.Generator().manual_seed(1))
    after, tr = task_step.step(cfg, physics, state, action, torch.Generator().manual_seed(2))
    obs, _ = task_step.observe(cfg, after, tr.obs_base)
    sl = OBS_SLICES["ball_pos"]
    now, old, seen = tr.obs_base[:, sl], prev[:, sl], obs[:, sl]
    frac = ((now - seen) / (now - old))[:, 2]  # the latency each env saw this step, in steps
    assert float(frac.min()) >= -1e-4 and float(frac.max()) <= 1.0 + 1e-4
    assert frac.std().item() == pytest.approx(1.0 / 12**0.5, rel=0.1)  # U[0, 1]


@pytest.mark.parametrize("item", ["perception.action_delay_steps=0,1.5", "perception.delay_jitter_steps=2"])
def test_bad_latency_values_are_refused(item: str) -> None:
    with pytest.raises(ValueError, match=item.split("=")[0].split(".")[1]):
        apply_task_overrides(TaskConfig.preset("real"), [item])


def test_jitter_needs_a_latency_range() -> None:
    with pytest.raises(ValueError, match="delay_steps"):
        apply_task_overrides(TaskConfig.preset("real"), ["perception.delay_jitter_steps=0.2"])


def test_margins_recipe_runs_with_every_effect_on() -> None:
    cfg = apply_task_overrides(TaskConfig.preset("real"), RECIPES["margins"])
    assert cfg.perception.action_delay_steps and cfg.perception.delay_jitter_steps > 0 and cfg.dr.racket_tilt_deg > 0
    env = JuggleEnv(cfg, 32, seed=0)
    for _ in range(100):
        r = env.step(env.hover_action.expand(32, 4))
        assert torch.isfinite(r.obs).all() and torch.isfinite(r.critic_obs).all()
    assert r.obs.shape == (32, D + 4)
