"""The juggling env on the compiled simulator (what training rolls out on) matches the eager env."""

from __future__ import annotations

import shutil
from dataclasses import replace

import pytest
import torch

from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("g++") is None and shutil.which("gcc") is None,
                    reason="torch.compile on CPU needs a C++ compiler")
def test_compiled_env_matches_eager_env_on_a_fixed_seed() -> None:
    task = TaskConfig.preset("real")
    task = replace(task, sim=replace(task.sim, control_dt=0.01))  # 2 sub-steps: a smaller graph compiles faster
    n = 64
    eager, compiled = JuggleEnv(task, n, seed=5), JuggleEnv(task, n, seed=5, compiled=True)
    assert torch.equal(eager.observations()[0], compiled.observations()[0])
    gen = torch.Generator().manual_seed(1)
    contacts = dones = 0
    for _ in range(60):
        action = eager.hover_action + 0.3 * torch.randn(n, 4, generator=gen)
        a, b = eager.step(action), compiled.step(action)
        assert torch.equal(a.events.contact, b.events.contact)
        assert torch.equal(a.terminated, b.terminated) and torch.equal(a.truncated, b.truncated)
        assert torch.allclose(a.obs, b.obs, atol=1e-3, rtol=1e-4)
        assert torch.allclose(a.critic_obs, b.critic_obs, atol=1e-3, rtol=1e-4)
        assert torch.allclose(a.reward, b.reward, atol=1e-3, rtol=1e-3)
        for k in a.terms:
            assert torch.allclose(a.terms[k], b.terms[k], atol=1e-3, rtol=1e-3), k
        # the bookkeeping after the task step (compiled with it: env.finish_step)
        assert torch.allclose(a.final_obs, b.final_obs, atol=1e-3, rtol=1e-4)
        assert a.episode.keys() == b.episode.keys()
        for k in a.episode:
            assert torch.allclose(a.episode[k], b.episode[k], atol=1e-2, rtol=1e-3), k
        contacts += int(a.events.contact.sum())
        dones += int(a.done.sum())
    assert contacts >= 20 and dones >= 1  # the comparison covered bounces and auto-resets
