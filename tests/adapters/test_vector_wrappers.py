"""Other RL libraries' wrappers of gymnasium vector envs accept the batched JuggleVectorEnv (skrl, TorchRL).

Both libraries are optional (not installed by requirements.txt); each test runs where its library is.
"""

from __future__ import annotations

import pytest
import torch

from jugglerl.adapters.gymnasium import JuggleVectorEnv
from jugglerl.task.config import TaskConfig


def _env(n: int, steps: int = 3) -> JuggleVectorEnv:
    return JuggleVectorEnv(num_envs=n, task_cfg=TaskConfig.preset("real").with_overrides(episode_length=steps))


def test_skrl_gymnasium_wrapper_steps_the_batch():
    pytest.importorskip("skrl")
    from skrl.envs.wrappers.torch import wrap_env

    env = wrap_env(_env(16), wrapper="gymnasium")
    assert env.num_envs == 16
    obs, _ = env.reset()
    assert tuple(obs.shape) == (16, 24) and obs.dtype == torch.float32
    for _ in range(3):
        obs, reward, terminated, truncated, _ = env.step(torch.zeros(16, 4))
    assert tuple(reward.shape) == (16, 1) and bool(truncated.all()) and not bool(terminated.any())


def test_torchrl_gym_wrapper_keeps_the_terminal_observation():
    pytest.importorskip("torchrl")
    from torchrl.envs import GymWrapper

    env = GymWrapper(_env(8))
    assert tuple(env.batch_size) == (8,)
    td = env.rollout(5, break_when_any_done=False)
    assert tuple(td.batch_size) == (8, 5)
    done = td["next", "done"].squeeze(-1)
    assert done[:, 2].all() and not done[:, :2].any()
    # 'next' of the final step is the episode's last state; the step after starts the new episode
    assert not torch.allclose(td["next", "observation"][:, 2], td["observation"][:, 3])
