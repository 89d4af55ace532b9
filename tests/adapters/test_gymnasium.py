"""gymnasium adapters: the library's own env checker, vector shapes, same-step autoreset, seeding."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from jugglerl.adapters.gymnasium import ENV_ID, JuggleGymEnv, JuggleVectorEnv, register_envs
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv
from jugglerl.task.interface import ACTION_DIM, POLICY_OBS_DIM

HOVER = JuggleEnv(TaskConfig.preset("real"), 1).hover_action.numpy()


def short_task(steps: int = 5) -> TaskConfig:
    return TaskConfig.preset("real").with_overrides(episode_length=steps)


def test_check_env_passes_on_single_env():
    """gymnasium's checker raises on API violations; its warnings count as failures too, except the two
    intended ones (unbounded observation space, no spec on a directly built env)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*infinity.*")  # unbounded Box obs space is intended
        warnings.filterwarnings("ignore", message=".*not having a spec.*")
        check_env(JuggleGymEnv())
        env = gym.make(ENV_ID)  # with a spec: the checker also renders every declared render mode
        check_env(env.unwrapped)
        assert env.unwrapped.observation_space.shape == (POLICY_OBS_DIM,)
        assert env.unwrapped.action_space.shape == (ACTION_DIM,)
        env.close()


def test_registration_is_idempotent_and_module_prefix_make_works():
    register_envs()
    register_envs()
    env = gym.make(f"jugglerl.adapters.gymnasium:{ENV_ID}")
    obs, info = env.reset(seed=0)
    assert obs.shape == (24,) and obs.dtype == np.float32 and info == {}
    env.close()


def test_single_env_final_step_returns_last_state_and_stats():
    env = JuggleGymEnv(task_cfg=short_task(3))
    obs0, _ = env.reset(seed=1)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(HOVER)
        assert isinstance(reward, float) and isinstance(terminated, bool)
    assert truncated and not terminated
    assert info["cause"] == "time_out" and info["length"] == 3.0 and info["survived"] == 1.0
    # the final observation is the last state (ball fell for 3 steps), not a fresh reset
    assert obs[17] < obs0[17]
    frame = JuggleGymEnv(render_mode="rgb_array")
    frame.reset(seed=0)
    img = frame.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    with pytest.raises(ValueError, match="render_mode"):
        JuggleGymEnv(render_mode="human")


def test_vector_env_spaces_and_step_shapes():
    env = JuggleVectorEnv(num_envs=6)
    assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert env.observation_space.shape == (6, 24) and env.action_space.shape == (6, 4)
    assert env.single_action_space.low.min() == -1.0 and env.single_action_space.high.max() == 1.0
    obs, info = env.reset(seed=0)
    assert obs.shape == (6, 24) and obs.dtype == np.float32 and obs in env.observation_space
    assert info["critic_obs"].shape == (6, 25)
    obs, rew, term, trunc, info = env.step(env.action_space.sample())
    assert obs.shape == (6, 24) and rew.shape == (6,) and term.dtype == bool and trunc.shape == (6,)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((5, 4), np.float32))
    with pytest.raises(ValueError, match="one int"):
        env.reset(seed=[1, 2])


def test_vector_env_same_step_autoreset_reports_final_obs():
    env = JuggleVectorEnv(num_envs=4, task_cfg=short_task(5))
    env.reset(seed=0)
    act = np.tile(HOVER, (4, 1))
    for _ in range(4):
        prev, _, term, trunc, info = env.step(act)
        assert not (term | trunc).any() and "final_obs" not in info
    obs, _, term, trunc, info = env.step(act)
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all() and info["_final_info"].all()
    final = np.stack(list(info["final_obs"]))
    assert final.shape == (4, 24)
    # final obs continues the episode (ball fell a little since the previous step) ...
    assert np.allclose(final[:, 15:17], prev[:, 15:17], atol=1e-4)
    assert (final[:, 17] < prev[:, 17]).all()
    # ... while the returned obs starts the next one (critic progress back to 0)
    assert np.allclose(info["critic_obs"][:, 24], 0.0)
    assert not np.allclose(obs, final)
    fi = info["final_info"]
    assert (fi["length"] == 5).all() and (fi["survived"] == 1).all() and (fi["cause"] == "time_out").all()


def test_vector_env_partial_done_masks_only_finished_rows():
    env = JuggleVectorEnv(num_envs=32)
    env.reset(seed=0)
    zeros = np.zeros((32, 4), np.float32)  # weak thrust: drone sinks, ball drops: episodes end
    for _ in range(200):
        _, _, term, trunc, info = env.step(zeros)
        if "final_obs" in info:
            break
    done = term | trunc
    assert done.any() and (info["_final_obs"] == done).all()
    assert all((o is None) != d for o, d in zip(info["final_obs"], done, strict=True))
    assert set(info["final_info"]["cause"][done]) <= {"ball_dropped", "ball_out", "drone_out", "wrong_hit"}
    assert (info["final_info"]["cause"][~done] == "").all()


def test_vector_env_seeding_is_reproducible():
    def run(seed):
        env = JuggleVectorEnv(num_envs=8)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(30):
            out.append(env.step(rng.uniform(-1, 1, (8, 4)).astype(np.float32))[0])
        return np.stack(out)

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.allclose(a[0], c[0])
    env = JuggleVectorEnv(num_envs=8)
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset()
    o3, _ = env.reset(seed=5)
    assert np.array_equal(o1, o3) and not np.allclose(o1, o2)


def test_vector_env_torch_mode_and_gymnasium_wrappers():
    env = JuggleVectorEnv(num_envs=4, task_cfg=short_task(3), to_numpy=False)
    obs, _ = env.reset(seed=0)
    assert isinstance(obs, torch.Tensor) and obs.shape == (4, 24)
    for _ in range(3):
        obs, rew, term, trunc, info = env.step(torch.zeros(4, 4))
    assert isinstance(rew, torch.Tensor) and trunc.all()
    assert info["final_obs"].shape == (4, 24) and info["_final_obs"].all()

    venv = gym.wrappers.vector.RecordEpisodeStatistics(JuggleVectorEnv(num_envs=4, task_cfg=short_task(3)))
    venv.reset(seed=0)
    for _ in range(3):
        _, _, _, _, info = venv.step(np.tile(HOVER, (4, 1)))
    assert info["_episode"].all() and (info["episode"]["l"] == 3).all()
    assert np.allclose(info["episode"]["r"], info["final_info"]["return"], rtol=1e-4)

    vec = gym.make_vec(ENV_ID, num_envs=3)
    assert vec.unwrapped.num_envs == 3 and vec.reset(seed=0)[0].shape == (3, 24)
