"""Stable-Baselines3 VecEnv adapter: SB3's conventions, and SB3's PPO training on 256 batched envs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from jugglerl.adapters.sb3 import JuggleSB3VecEnv  # noqa: E402
from jugglerl.task.config import TaskConfig  # noqa: E402
from jugglerl.task.env import JuggleEnv  # noqa: E402


def _task(steps: int) -> TaskConfig:
    return TaskConfig.preset("real").with_overrides(episode_length=steps)


def test_shapes_and_the_auto_reset_convention():
    env = JuggleSB3VecEnv(num_envs=8, task_cfg=_task(3))
    obs = env.reset()
    assert obs.shape == (8, 24) and obs.dtype == np.float32
    hover = np.tile(JuggleEnv(_task(3), 1).hover_action.numpy(), (8, 1))
    for step in range(3):
        obs, rewards, dones, infos = env.step(hover)
        assert rewards.shape == (8,) and rewards.dtype == np.float32 and dones.dtype == bool
        assert len(infos) == 8
        if step < 2:
            assert not dones.any() and all(info == {} for info in infos)
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True  # a time-out: SB3 bootstraps from terminal_observation
        assert info["terminal_observation"].shape == (24,)
        ep = info["episode"]
        assert ep["l"] == 3 and np.isfinite(ep["r"]) and ep["cause"] == "time_out"
        # the returned observation is already the next episode's first one (the ball was re-released)
        assert not np.allclose(info["terminal_observation"], obs[i])
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 4), dtype=np.float32))


def test_a_failure_is_terminal_not_truncated():
    env = JuggleSB3VecEnv(num_envs=4, task_cfg=_task(500))
    env.reset()
    down = np.tile(np.array([-1.0, 0.0, 0.0, 0.0], dtype=np.float32), (4, 1))  # no thrust: it falls
    for _ in range(500):
        _, _, dones, infos = env.step(down)
        if dones.any():
            break
    i = int(np.flatnonzero(dones)[0])
    assert infos[i]["TimeLimit.truncated"] is False and infos[i]["episode"]["cause"] not in ("", "time_out")


def test_seed_gives_the_same_rollout():
    def first_obs(seed: int) -> np.ndarray:
        env = JuggleSB3VecEnv(num_envs=4)
        env.seed(seed)
        return env.reset()

    assert np.array_equal(first_obs(3), first_obs(3))
    assert not np.array_equal(first_obs(3), first_obs(4))


def test_sb3_ppo_trains_on_256_batched_envs():
    torch.manual_seed(0)
    env = JuggleSB3VecEnv(num_envs=256, task_cfg=_task(20))
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=512, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"net_arch": [32, 32]})
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=3 * 256 * 8)
    assert model.num_timesteps == 3 * 256 * 8
    assert len(model.ep_info_buffer) > 0 and all(np.isfinite(e["r"]) for e in model.ep_info_buffer)
    assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (256, 4) and np.abs(actions).max() <= 1.0
