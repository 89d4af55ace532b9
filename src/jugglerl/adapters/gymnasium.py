"""gymnasium adapters over :class:`~jugglerl.task.env.JuggleEnv`, so other RL libraries can train on it.

* :class:`JuggleVectorEnv` — a ``gymnasium.vector.VectorEnv`` of N envs stepped as one batch.
  Observations (N, 24) float32 (the policy observation, see ``jugglerl.task.interface``),
  actions (N, 4) in [-1, 1] (thrust, roll, pitch, yaw rate). Auto-reset is *same-step*
  (``metadata["autoreset_mode"] == AutoresetMode.SAME_STEP``): when row i ends, the returned
  observation row i is already the first observation of its next episode, and, following
  gymnasium's convention, ``infos["final_obs"]`` (object array of N, the last observation of the
  ended episode where ``infos["_final_obs"]``, else None) and ``infos["final_info"]`` (dict of (N,)
  arrays: episode statistics and the termination cause, mask ``infos["_final_info"]``) report the
  episode that ended. ``infos["critic_obs"]`` is the (N, 25) privileged observation each step.
  NumPy in and out by default; ``to_numpy=False`` keeps torch tensors on the env's device (then
  ``final_obs`` is a dense (N, 24) tensor, valid where ``_final_obs``).
* :class:`JuggleGymEnv` — a single ``gymnasium.Env`` (obs (24,), action (4,)) for tools that need
  one, e.g. ``gymnasium.utils.env_checker.check_env``. It does not auto-reset: the observation of a
  final step is the last state of the episode; call ``reset()`` next. ``render_mode="rgb_array"``
  draws the scene with :mod:`jugglerl.viz.video`.

Both are registered as ``jugglerl/Juggle-v0`` when this module is imported (idempotent), so
``gymnasium.make("jugglerl.adapters.gymnasium:jugglerl/Juggle-v0")`` and
``gymnasium.make_vec("jugglerl/Juggle-v0", num_envs=N)`` (after the import) work.

Seeding: ``reset(seed=s)`` re-seeds the env's torch generator (one int seeds all N rows; the same
seed gives the same rollout); ``reset()`` without a seed continues the current random stream.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from jugglerl.task.config import TaskConfig
from jugglerl.task.env import EPISODE_STATS, JuggleEnv, StepResult
from jugglerl.task.interface import ACTION_DIM

ENV_ID = "jugglerl/Juggle-v0"
"""Registered gymnasium id (single env and vector entry point)."""

FINAL_INFO_KEYS = (*EPISODE_STATS, "survived")
"""Episode statistics reported in ``final_info`` (plus ``cause``)."""


def _task(preset: str, task_cfg: TaskConfig | None) -> TaskConfig:
    return task_cfg if task_cfg is not None else TaskConfig.preset(preset)


def _seed_value(seed: Any) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, (list, tuple, np.ndarray)):
        raise ValueError("reset(seed=...) takes one int: the N rows share one generator "
                         f"(got a sequence of {len(seed)} seeds)")
    return int(seed)


def _check_options(options: dict[str, Any] | None) -> None:
    if options:
        raise ValueError(f"reset(options=...) takes no options (got {sorted(options)})")


def _causes(result: StepResult) -> np.ndarray:
    """(N,) str array: the cause of each ended episode ('' where none)."""
    names = np.full(result.done.shape[0], "", dtype=object)
    for cause, mask in result.causes.items():
        m = mask.cpu().numpy()
        names[m & (names == "")] = cause
    return names.astype(str)


class JuggleVectorEnv(gym.vector.VectorEnv):
    """N juggling envs as one batched gymnasium VectorEnv (same-step auto-reset; see module doc).

    Args:
        num_envs: number of envs N.
        preset: task preset name (ignored when ``task_cfg`` is given).
        task_cfg: explicit task configuration.
        device: torch device of the simulation ("cpu", "cuda", ...).
        seed: initial seed of the env's generator (``reset(seed=...)`` overrides it).
        to_numpy: return NumPy arrays (default) or keep torch tensors on ``device``.
        compiled: run the physics through ``torch.compile``.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    autoreset_mode = AutoresetMode.SAME_STEP
    """Also as an attribute, like gymnasium's own vector envs (TorchRL's GymWrapper reads it there)."""

    def __init__(self, num_envs: int = 16, preset: str = "real", task_cfg: TaskConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, to_numpy: bool = True,
                 compiled: bool = False) -> None:
        self.env = JuggleEnv(_task(preset, task_cfg), num_envs, device=device, seed=seed, compiled=compiled)
        self.num_envs = num_envs
        self.to_numpy = to_numpy
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.env.cfg.policy_obs_dim,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    @property
    def task(self) -> TaskConfig:
        return self.env.cfg

    def _out(self, x: torch.Tensor) -> np.ndarray | torch.Tensor:
        return x.detach().cpu().numpy() if self.to_numpy else x

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray | torch.Tensor, dict[str, Any]]:
        """Reset all N envs. Returns (obs (N, 24), {"critic_obs": (N, 25)})."""
        seed = _seed_value(seed)
        _check_options(options)
        super().reset(seed=seed)
        if seed is not None:
            self.env.generator.manual_seed(seed)
        obs, critic = self.env.reset()
        return self._out(obs), {"critic_obs": self._out(critic)}

    def step(self, actions: np.ndarray | torch.Tensor
             ) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """actions (N, 4) in [-1, 1] -> (obs (N, 24), reward (N,), terminated (N,), truncated (N,), infos)."""
        a = torch.as_tensor(actions, dtype=torch.float32, device=self.env.device)
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"actions must have shape ({self.num_envs}, {ACTION_DIM}) "
                             f"(got {tuple(a.shape)})")
        r = self.env.step(a)
        infos: dict[str, Any] = {"critic_obs": self._out(r.critic_obs)}
        done = r.done
        if bool(done.any()):
            infos.update(self._final_infos(r, done))
        if self.to_numpy:
            return (r.obs.cpu().numpy(), r.reward.cpu().numpy().astype(np.float64),
                    r.terminated.cpu().numpy(), r.truncated.cpu().numpy(), infos)
        return r.obs, r.reward, r.terminated, r.truncated, infos

    def _final_infos(self, r: StepResult, done: torch.Tensor) -> dict[str, Any]:
        final_obs = r.final_obs
        if not self.to_numpy:
            info: dict[str, Any] = {k: r.episode[k] for k in FINAL_INFO_KEYS}
            info.update({f"_{k}": done for k in FINAL_INFO_KEYS})
            return {"final_obs": final_obs, "_final_obs": done, "final_info": info, "_final_info": done}
        mask = done.cpu().numpy()
        fo = final_obs.cpu().numpy()
        objs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(mask):
            objs[i] = fo[i]
        info = {}
        for k in FINAL_INFO_KEYS:
            info[k] = np.where(mask, r.episode[k].cpu().numpy(), 0.0)
            info[f"_{k}"] = mask
        info["cause"] = _causes(r)
        info["_cause"] = mask
        return {"final_obs": objs, "_final_obs": mask, "final_info": info, "_final_info": mask}

    def close_extras(self, **kwargs: Any) -> None:
        pass


class JuggleGymEnv(gym.Env):
    """One juggling env as a gymnasium Env: obs (24,) float32, action (4,) in [-1, 1].

    No auto-reset: on a final step the observation is the episode's last state and ``info`` holds
    the episode statistics and ``cause``; call ``reset()`` before stepping again.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, preset: str = "real", task_cfg: TaskConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None "
                             f"(got {render_mode!r})")
        self.render_mode = render_mode
        self.env = JuggleEnv(_task(preset, task_cfg), 1, device=device, seed=seed)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.env.cfg.policy_obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._renderer: Any = None
        self._trail: deque[np.ndarray] = deque(maxlen=40)
        self._t = 0.0
        self._hits = 0
        self._frame_state: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def task(self) -> TaskConfig:
        return self.env.cfg

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode. Returns (obs (24,) float32, {})."""
        seed = _seed_value(seed)
        _check_options(options)
        super().reset(seed=seed)
        if seed is not None:
            self.env.generator.manual_seed(seed)
        obs, _ = self.env.reset()
        self._trail.clear()
        self._t, self._hits = 0.0, 0
        s = self.env.state
        self._remember(s.pos[0], s.quat[0], s.ball_pos[0])
        return obs[0].cpu().numpy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """action (4,) in [-1, 1] -> (obs (24,), reward, terminated, truncated, info)."""
        a = torch.as_tensor(np.asarray(action, dtype=np.float32), device=self.env.device)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have shape ({ACTION_DIM},) (got {tuple(a.shape)})")
        r = self.env.step(a.unsqueeze(0))
        s = r.final_state
        self._t += self.env.cfg.control_dt
        self._hits += int(r.events.success[0])
        self._remember(s.pos[0], s.quat[0], s.ball_pos[0])
        info: dict[str, Any] = {"successful_hit": bool(r.events.success[0]), "hit": bool(r.events.hit[0])}
        if bool(r.done[0]):
            obs = r.final_obs[0].cpu().numpy()
            info.update({k: float(r.episode[k][0]) for k in FINAL_INFO_KEYS})
            info["cause"] = str(_causes(r)[0])
        else:
            obs = r.obs[0].cpu().numpy()
        return obs, float(r.reward[0]), bool(r.terminated[0]), bool(r.truncated[0]), info

    def _remember(self, pos: torch.Tensor, quat: torch.Tensor, ball: torch.Tensor) -> None:
        p, q, b = (x.detach().cpu().numpy().astype(np.float64) for x in (pos, quat, ball))
        self._frame_state = (p, q, b)
        self._trail.append(b)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: (H, W, 3) uint8 frame of the current state; None without a render mode."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._frame_state is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            from jugglerl.viz.video import SceneRenderer

            self._renderer = SceneRenderer(self.env.cfg)
        p, q, b = self._frame_state
        return self._renderer.frame(p, q, b, np.asarray(self._trail), self._t, self._hits)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def register_envs() -> None:
    """Register ``jugglerl/Juggle-v0`` with gymnasium (no-op when already registered)."""
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="jugglerl.adapters.gymnasium:JuggleGymEnv",
        vector_entry_point="jugglerl.adapters.gymnasium:JuggleVectorEnv",
        nondeterministic=False,
    )


register_envs()
