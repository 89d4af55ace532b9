"""rsl_rl ``VecEnv`` adapter over :class:`~jugglerl.task.env.JuggleEnv`.

Observation groups (TensorDict, batch size N): ``policy`` (N, 24) and ``critic`` (N, 25 or 27).
``extras["time_outs"]`` marks truncations (bootstrapped by PPO); ``extras["log"]`` carries, for the
envs that finished this step, the per-episode reward-term sums (``/reward/<term>``), termination
cause fractions (``/termination/<cause>``) and episode metrics (``/episode/...``), which rsl_rl's
logger averages and writes to TensorBoard.
"""

from __future__ import annotations

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from jugglerl.params import to_dict
from jugglerl.task.config import REWARD_TERMS
from jugglerl.task.env import JuggleEnv, StepResult
from jugglerl.task.interface import ACTION_DIM


def episode_log(result: StepResult, control_dt: float) -> dict[str, torch.Tensor]:
    """Per-episode scalars of the envs that finished in ``result`` (empty dict if none did); ``control_dt``:
    seconds per env step (``TaskConfig.control_dt``)."""
    done = result.done
    if not bool(done.any()):
        return {}
    rows = done.nonzero().squeeze(-1)  # once, not one boolean-mask gather per statistic
    ep = {k: v.index_select(0, rows) for k, v in result.episode.items()}
    log = {f"/reward/{k}": ep[f"ep_{k}"] for k in REWARD_TERMS}
    log["/episode/successful_hits"] = ep["successful_hits"]
    log["/episode/hits"] = ep["hits"]
    log["/episode/length_s"] = ep["length"] * control_dt
    log["/episode/survived"] = ep["survived"]
    for cause, mask in result.causes.items():
        log[f"/termination/{cause}"] = mask.index_select(0, rows).float()
    return log


class ConfigDict(dict):
    """The task config as a plain dict with the ``to_dict()`` that rsl_rl's wandb/neptune writers call."""

    def to_dict(self) -> dict:
        return dict(self)


class RslRlVecEnv(VecEnv):
    """The juggling env as an rsl_rl VecEnv. Actions (N, 4) in [-1, 1]."""

    def __init__(self, env: JuggleEnv) -> None:
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = ACTION_DIM
        self.max_episode_length = env.cfg.episode_length
        self.device = env.device
        self.cfg = ConfigDict(to_dict(env.cfg))
        self.last_result: StepResult | None = None
        self._obs = self._pack(*env.observations())

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """(N,) int64 steps into the current episode (rsl_rl may randomise it once at start)."""
        return self.env.episode_step

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.episode_step = value.to(self.env.episode_step)

    def _pack(self, obs: torch.Tensor, critic: torch.Tensor) -> TensorDict:
        return TensorDict({"policy": obs, "critic": critic}, batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        r = self.env.step(actions)
        self.last_result = r
        self._obs = self._pack(r.obs, r.critic_obs)
        extras = {"time_outs": r.truncated, "log": episode_log(r, self.env.cfg.control_dt)}
        return self._obs, r.reward, r.done.long(), extras
