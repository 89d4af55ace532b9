"""The pure task step (task/step.py), the one termination rule set, and JuggleEnv as its thin wrapper."""

from __future__ import annotations

from dataclasses import fields, replace

import pytest
import torch

from jugglerl.physics import make_step
from jugglerl.task import step as task_step
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv
from jugglerl.task.terminations import TERMINATION_CAUSES, first_cause, termination_causes

from .conftest import AltitudeHold


def _clone(state: task_step.TaskState) -> task_step.TaskState:
    return task_step.TaskState(state.sim.clone(), replace(state.tracker), state.prev_action.clone(),
                               state.episode_step.clone(), replace(state.bounce))


def _same(x: torch.Tensor | None, y: torch.Tensor | None) -> bool:
    return x is y is None or (x is not None and y is not None and torch.equal(x, y))


def _equal(a: task_step.TaskState, b: task_step.TaskState) -> bool:
    sims = all(_same(getattr(a.sim, f.name), getattr(b.sim, f.name)) for f in fields(a.sim))
    trackers = all(torch.equal(getattr(a.tracker, f.name), getattr(b.tracker, f.name)) for f in fields(a.tracker))
    bounces = all(torch.equal(getattr(a.bounce, f.name), getattr(b.bounce, f.name)) for f in fields(a.bounce))
    return sims and trackers and bounces and torch.equal(a.prev_action, b.prev_action) and torch.equal(a.episode_step,
                                                                                           b.episode_step)


def test_step_is_pure_and_deterministic() -> None:
    cfg = TaskConfig.preset("real")
    physics = make_step(cfg.sim)
    state = task_step.initial_state(cfg, 16, torch.Generator().manual_seed(3), torch.device("cpu"))
    before = _clone(state)
    action = 0.2 * torch.randn(16, 4, generator=torch.Generator().manual_seed(4))
    a, tr_a = task_step.step(cfg, physics, state, action)
    b, tr_b = task_step.step(cfg, physics, state, action)
    assert _equal(state, before)  # the input state is untouched
    assert _equal(a, b) and torch.equal(tr_a.reward, tr_b.reward)
    assert torch.equal(a.episode_step, state.episode_step + 1) and torch.equal(a.prev_action, action.clamp(-1, 1))
    assert set(tr_a.causes) == {*TERMINATION_CAUSES, "time_out"}


@pytest.mark.parametrize("bounce_features", [False, True])
def test_env_is_the_pure_step_plus_statistics_and_auto_reset(bounce_features: bool) -> None:
    cfg = TaskConfig.preset("real").with_overrides(episode_length=40, bounce_features=bounce_features)
    env = JuggleEnv(cfg, 8, seed=5)
    gen = torch.Generator().manual_seed(5)
    state = task_step.initial_state(cfg, 8, gen, torch.device("cpu"))
    physics = make_step(cfg.sim)
    ctrl = AltitudeHold(cfg)
    obs, _ = env.observations()
    assert torch.equal(obs, task_step.observe(cfg, state)[0])
    ret = torch.zeros(8)
    for _ in range(60):  # crosses the 40-step time limit: every env auto-resets once
        action = ctrl.act(obs)
        r = env.step(action)
        after, tr = task_step.step(cfg, physics, state, action)
        assert torch.equal(r.reward, tr.reward) and torch.equal(r.done, tr.done)
        assert torch.equal(r.final_obs, task_step.observe(cfg, after)[0])
        ret += tr.reward
        if bool(tr.done.any()):
            assert torch.allclose(r.episode["return"][tr.done], ret[tr.done])
            ret = torch.where(tr.done, torch.zeros_like(ret), ret)
        state = task_step.reset_done(cfg, after, tr.done, gen)
        assert _equal(env.task_state, state)
        obs = r.obs
        assert torch.equal(obs, task_step.observe(cfg, state)[0])
    assert int(env.episode_step.max()) < 40
    assert obs.shape == (8, cfg.policy_obs_dim)
    if bounce_features:  # the drone holds altitude under a falling ball: bounces were seen and remembered
        assert bool((state.bounce.seen > 0).any())


def test_episode_step_is_settable_through_the_wrapper() -> None:
    env = JuggleEnv(TaskConfig.preset("real"), 4)
    env.episode_step = torch.tensor([0, 5, 10, 15])
    assert torch.equal(env.task_state.episode_step, torch.tensor([0, 5, 10, 15]))
    _, critic = env.observations()
    assert torch.allclose(critic[:, 24], torch.tensor([0, 5, 10, 15]) / env.cfg.episode_length)


def test_termination_causes_name_each_rule() -> None:
    cfg = TaskConfig.preset("real")
    s = task_step.sample_initial_state(cfg, 6, torch.Generator().manual_seed(0), torch.device("cpu"))
    ball, pos = s.ball_pos.clone(), s.pos.clone()
    ball[1, 2] = cfg.ball_z_bounds[0] - 0.01
    ball[2, 0] = cfg.ball_xy_bound + 0.01
    pos[3, 2] = cfg.quad_z_bounds[1] + 0.01
    pos[4, 0] = float("nan")
    causes = termination_causes(cfg, s.replace(ball_pos=ball, pos=pos))
    assert [first_cause(causes, i) for i in range(6)] == [None, "ball_dropped", "ball_out", "drone_out",
                                                          "non_finite", None]
    assert not causes["wrong_hit"].any()  # no events given (the twin)
