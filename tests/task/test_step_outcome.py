"""The compiled task step (``make_outcome(compiled=True)``, what training rolls out on) computes what
the eager ``step_outcome`` computes, for each training recipe's task, and one graph never serves
another config."""

from __future__ import annotations

import shutil
from dataclasses import replace

import pytest
import torch

from jugglerl.task import step as task_step
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv
from jugglerl.task.overrides import apply_task_overrides
from jugglerl.training.config import RECIPES

pytestmark = pytest.mark.skipif(shutil.which("g++") is None and shutil.which("gcc") is None,
                                reason="torch.compile on CPU needs a C++ compiler")


def _task(recipe: str, *extra: str) -> TaskConfig:
    task = apply_task_overrides(TaskConfig.preset("real"), [*RECIPES[recipe], *extra])
    return replace(task, sim=replace(task.sim, control_dt=0.01))  # 2 sub-steps: a smaller graph


def _compare(task: TaskConfig, steps: int = 100, n: int = 64) -> dict[str, int]:
    """Step an eager env; at every step also run the compiled outcome on the same inputs and compare."""
    env = JuggleEnv(task, n, seed=4)
    compiled = task_step.make_outcome(compiled=True)
    seen: dict[str, tuple] = {}

    def spy(cfg, state, action, sim, contacts):
        ref = task_step.step_outcome(cfg, state, action, sim, contacts)
        seen["pair"] = (ref, compiled(cfg, state, action, sim, contacts))
        return ref

    env._outcome = spy
    gen = torch.Generator().manual_seed(2)
    counts = {"contacts": 0, "dones": 0, "hits": 0}
    for _ in range(steps):
        env.step(env.hover_action + 0.3 * torch.randn(n, 4, generator=gen))
        ref_out, new_out = seen["pair"]
        ref, new = ref_out.transition, new_out.transition
        for name in ("contact", "hit", "rewarded_hit", "wrong_hit", "apex", "success", "miss"):
            assert torch.equal(getattr(ref.events, name), getattr(new.events, name)), name
        assert torch.equal(ref.terminated, new.terminated) and torch.equal(ref.truncated, new.truncated)
        assert all(torch.equal(ref.causes[k], new.causes[k]) for k in ref.causes)
        assert torch.equal(ref_out.episode_step, new_out.episode_step)
        assert torch.equal(ref_out.tracker.steps_since_hit, new_out.tracker.steps_since_hit)
        assert torch.allclose(ref.obs_base, new.obs_base, atol=1e-5, rtol=1e-5)
        assert torch.allclose(ref.reward, new.reward, atol=1e-5, rtol=1e-5)
        for k in ref.terms:
            assert torch.allclose(ref.terms[k], new.terms[k], atol=1e-5, rtol=1e-5), k
        assert (ref_out.prev_base is None) == (new_out.prev_base is None)
        assert (ref_out.bounce is None) == (new_out.bounce is None)
        if ref_out.bounce is not None:
            assert torch.allclose(ref_out.bounce.features(), new_out.bounce.features(), atol=1e-4, rtol=1e-4)
        counts["contacts"] += int(ref.events.contact.sum())
        counts["hits"] += int(ref.events.hit.sum())
        counts["dones"] += int((ref.terminated | ref.truncated).sum())
    return counts


@pytest.mark.parametrize("recipe", [pytest.param("paper", marks=pytest.mark.slow), "adaptive",
                                    pytest.param("robust", marks=pytest.mark.slow)])
def test_compiled_outcome_matches_eager(recipe: str) -> None:
    task = _task(recipe, "rewards.near_miss=50")
    counts = _compare(task)
    assert counts["contacts"] >= 10 and counts["dones"] >= 1  # bounces and episode ends were covered


def test_a_compiled_graph_is_not_reused_for_another_config() -> None:
    n = 16
    env = JuggleEnv(_task("adaptive"), n, seed=1)
    state, action = env.task_state, env.hover_action.expand(n, 4).clone()
    sim, contacts = env._physics(state.sim, env.action_to_command(action))
    compiled = task_step.make_outcome(compiled=True)
    for task in (_task("adaptive"), _task("adaptive", "rewards.rpos=7", "episode_length=1")):
        ref = task_step.step_outcome(task, state, action, sim, contacts).transition
        new = compiled(task, state, action, sim, contacts).transition
        assert torch.allclose(ref.terms["rpos"], new.terms["rpos"]) and torch.equal(ref.truncated, new.truncated)
    assert bool(new.truncated.all())  # the second config's episode length was used
