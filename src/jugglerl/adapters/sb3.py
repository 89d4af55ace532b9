"""Stable-Baselines3 ``VecEnv`` over the batched :class:`~jugglerl.task.env.JuggleEnv`.

SB3 drives the N envs as one batch (one tensor step for all rows), instead of N single gymnasium envs
in a ``DummyVecEnv`` (a Python loop over N one-row simulations, ~500 env-steps/s)::

    from stable_baselines3 import PPO
    from jugglerl.adapters.sb3 import JuggleSB3VecEnv

    env = JuggleSB3VecEnv(num_envs=256, preset="real")
    PPO("MlpPolicy", env, n_steps=16, batch_size=1024).learn(100_000)

Observations (N, 24) float32 (the policy observation, ``jugglerl.task.observations``), actions
(N, 4) in [-1, 1], rewards (N,) float32, dones (N,) bool. SB3's auto-reset convention: when row i
ends, ``obs[i]`` is already the first observation of its next episode, ``infos[i]["terminal_observation"]``
is the last one, ``infos[i]["TimeLimit.truncated"]`` marks a time-out (bootstrapped by SB3), and
``infos[i]["episode"]`` carries ``{"r": return, "l": length, "t": wall s}`` (what ``VecMonitor`` would
add, so SB3 logs ``rollout/ep_rew_mean`` without it) plus ``successful_hits`` and ``cause``.
Seeding: ``env.seed(s)`` (SB3 calls it with the model's ``seed``) seeds the one generator of all N
rows at the next ``reset()``. Needs ``pip install stable-baselines3`` (the ``sb3`` extra).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv
from jugglerl.task.observations import POLICY_OBS_DIM

ACTION_DIM = 4
"""CTBR action: collective thrust, roll, pitch, yaw rate, each in [-1, 1]."""


class JuggleSB3VecEnv(VecEnv):
    """N juggling envs stepped as one batch, as a Stable-Baselines3 VecEnv (see module doc).

    Args:
        num_envs: number of envs N.
        preset: task preset name (ignored when ``task_cfg`` is given).
        task_cfg: explicit task configuration.
        device: torch device of the simulation; SB3's policy may live on another device.
        seed: initial seed of the env's generator.
    """

    def __init__(self, num_envs: int = 256, preset: str = "real", task_cfg: TaskConfig | None = None,
                 device: str | torch.device = "cpu", seed: int = 0) -> None:
        task = task_cfg if task_cfg is not None else TaskConfig.preset(preset)
        self.env = JuggleEnv(task, num_envs, device=device, seed=seed)
        obs_space = spaces.Box(-np.inf, np.inf, (POLICY_OBS_DIM,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        super().__init__(num_envs, obs_space, act_space)
        self._actions: torch.Tensor | None = None
        self._t0 = time.time()

    @property
    def task(self) -> TaskConfig:
        return self.env.cfg

    def reset(self) -> VecEnvObs:
        """Reset all N envs; returns obs (N, 24) float32."""
        if self._seeds[0] is not None:
            self.env.generator.manual_seed(int(self._seeds[0]))
        self._reset_seeds()
        self._reset_options()
        obs, _ = self.env.reset()
        return obs.detach().cpu().numpy()

    def step_async(self, actions: np.ndarray) -> None:
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.env.device)
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"actions must have shape ({self.num_envs}, {ACTION_DIM}) (got {tuple(a.shape)})")
        self._actions = a.clamp(-1.0, 1.0)

    def step_wait(self) -> VecEnvStepReturn:
        """-> obs (N, 24) float32, rewards (N,) float32, dones (N,) bool, infos (N dicts)."""
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        r = self.env.step(self._actions)
        self._actions = None
        obs = r.obs.detach().cpu().numpy()
        rewards = r.reward.detach().cpu().numpy().astype(np.float32)
        dones = r.done.detach().cpu().numpy()
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            self._final_infos(r, dones, infos)
        return obs, rewards, dones, infos

    def _final_infos(self, r, dones: np.ndarray, infos: list[dict[str, Any]]) -> None:
        final_obs = r.final_obs.detach().cpu().numpy()
        truncated = (r.truncated & ~r.terminated).detach().cpu().numpy()
        ep = {k: r.episode[k].detach().cpu().numpy() for k in ("return", "length", "successful_hits")}
        causes = {c: m.detach().cpu().numpy() for c, m in r.causes.items()}
        wall = round(time.time() - self._t0, 6)
        for i in np.flatnonzero(dones):
            cause = next((c for c, m in causes.items() if m[i]), "")
            infos[i] = {"terminal_observation": final_obs[i], "TimeLimit.truncated": bool(truncated[i]),
                        "episode": {"r": float(ep["return"][i]), "l": int(ep["length"][i]), "t": wall,
                                    "successful_hits": float(ep["successful_hits"][i]), "cause": cause}}

    def close(self) -> None:
        pass

    # The N rows are one simulation, not N Python env objects: attributes are the batch's.
    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [None for _ in self._indices(indices)]
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"JuggleSB3VecEnv: the {self.num_envs} envs are one batch; set {attr_name!r} on "
                             "the TaskConfig before building the env")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
