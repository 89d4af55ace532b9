"""rsl_rl VecEnv adapter: observation groups, time-outs and episode log keys."""

from __future__ import annotations

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from jugglerl.adapters.rsl_rl import RslRlVecEnv
from jugglerl.task.config import REWARD_TERMS, TaskConfig
from jugglerl.task.env import TERMINATION_CAUSES, JuggleEnv


def make(n: int = 8, steps: int = 500, privileged: bool = False) -> RslRlVecEnv:
    cfg = TaskConfig.preset("real").with_overrides(episode_length=steps, privileged_physics=privileged)
    return RslRlVecEnv(JuggleEnv(cfg, n, seed=0))


def test_observation_groups_and_step_outputs():
    env = make(8)
    assert isinstance(env, VecEnv) and env.num_envs == 8 and env.num_actions == 4
    assert env.max_episode_length == 500 and isinstance(env.cfg, dict)
    obs = env.get_observations()
    assert isinstance(obs, TensorDict) and obs.batch_size == torch.Size([8])
    assert obs["policy"].shape == (8, 24) and obs["critic"].shape == (8, 25)
    assert torch.equal(obs["critic"][:, :24], obs["policy"])
    obs, rew, dones, extras = env.step(torch.zeros(8, 4))
    assert obs["policy"].shape == (8, 24) and rew.shape == (8,) and dones.shape == (8,)
    assert dones.dtype == torch.long and extras["time_outs"].shape == (8,)
    assert extras["log"] == {}  # nobody finished on step 1
    assert make(2, privileged=True).get_observations()["critic"].shape == (2, 27)


def test_time_outs_mark_truncation_and_log_keys_appear_when_episodes_end():
    env = make(4, steps=5)
    hover = env.env.hover_action.expand(4, 4)
    for _ in range(4):
        _, _, dones, extras = env.step(hover)
        assert not dones.any() and not extras["time_outs"].any()
    _, _, dones, extras = env.step(hover)
    assert dones.all() and extras["time_outs"].all()
    log = extras["log"]
    for term in REWARD_TERMS:
        assert log[f"/reward/{term}"].shape == (4,)
    for key in ("/episode/successful_hits", "/episode/hits", "/episode/length_s", "/episode/survived"):
        assert key in log
    assert torch.allclose(log["/episode/length_s"], torch.full((4,), 0.1))
    assert (log["/termination/time_out"] == 1).all()
    for cause in TERMINATION_CAUSES:
        assert (log[f"/termination/{cause}"] == 0).all()
    assert (env.episode_length_buf == 0).all()  # auto-reset in the same step


def test_terminations_are_not_time_outs_and_episode_buffer_is_settable():
    env = make(16)
    env.episode_length_buf = torch.randint(0, 400, (16,))
    assert env.env.episode_step.dtype == torch.long
    seen = False
    for _ in range(150):
        _, _, dones, extras = env.step(torch.zeros(16, 4))  # weak thrust: ball and drone fall
        if dones.any():
            seen = True
            assert not extras["time_outs"][dones.bool()].any()
            log = extras["log"]
            n = int(dones.sum())
            assert log["/episode/successful_hits"].shape == (n,)
            causes = sum(log[f"/termination/{c}"] for c in TERMINATION_CAUSES)
            assert (causes >= 1).all()
            break
    assert seen
