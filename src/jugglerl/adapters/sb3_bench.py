"""Stable-Baselines3 PPO throughput: the batched :class:`~jugglerl.adapters.sb3.JuggleSB3VecEnv` against SB3's
``DummyVecEnv`` of single :class:`~jugglerl.adapters.gymnasium.JuggleGymEnv` (``jugglerl bench --sb3``).

The rate is env-steps/s of ``PPO.learn``, collection and updates together: an untimed warm-up iteration,
then ``repeats`` timed ``learn`` calls of ``iterations`` PPO iterations each, median reported. Needs
``pip install stable-baselines3`` (the ``sb3`` extra); without it :func:`bench_sb3` raises ``ValueError``
with the install command.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class SB3BenchConfig:
    """PPO settings and timing of the SB3 throughput benchmark."""

    n_steps: int = 16
    """Rollout steps per env per PPO iteration."""
    n_epochs: int = 1
    """PPO epochs per iteration."""
    max_batch_size: int = 4096
    """Minibatch size: min(this, envs x n_steps)."""
    hidden: tuple[int, ...] = (64, 64)
    """Widths of the policy and value MLPs."""
    iterations: int = 3
    """PPO iterations per timed ``learn`` call."""
    repeats: int = 3
    """Timed ``learn`` calls; the median is reported."""
    seed: int = 0
    """Seed of the PPO model (and, through SB3, of the envs)."""
    device: str = "cpu"
    """Device of the envs' simulation and of SB3's policy."""


def require_sb3() -> None:
    """Raise ``ValueError`` (with the install command) where stable-baselines3 is not installed."""
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ValueError("the SB3 benchmark needs stable-baselines3: pip install 'jugglerl[sb3]'") from exc
    del stable_baselines3


def ppo_rate(env: Any, cfg: SB3BenchConfig) -> tuple[float, list[float]]:
    """Median env-steps/s of SB3's PPO on the VecEnv ``env`` and the per-repeat rates (see module doc)."""
    from stable_baselines3 import PPO

    n = env.num_envs
    model = PPO("MlpPolicy", env, n_steps=cfg.n_steps, batch_size=min(cfg.max_batch_size, n * cfg.n_steps),
                n_epochs=cfg.n_epochs, seed=cfg.seed, device=cfg.device,
                policy_kwargs={"net_arch": list(cfg.hidden)})
    per_iteration = n * cfg.n_steps
    model.learn(per_iteration)  # warm-up iteration
    rates = []
    for _ in range(cfg.repeats):
        t0 = time.perf_counter()
        model.learn(per_iteration * cfg.iterations, reset_num_timesteps=False)
        rates.append(per_iteration * cfg.iterations / (time.perf_counter() - t0))
    return statistics.median(rates), rates


def bench_sb3(envs: Sequence[int], single_envs: int, cfg: SB3BenchConfig,
              log: Callable[[str], None] = lambda _msg: None) -> list[dict]:
    """Time SB3's PPO on ``JuggleSB3VecEnv(n)`` for each n in ``envs``, then on a ``DummyVecEnv`` of
    ``single_envs`` ``JuggleGymEnv`` (skipped when 0).

    Returns one record per configuration: ``{"vec_env": "JuggleSB3VecEnv" | "DummyVecEnv", "envs": n,
    "env_steps_per_s": median}`` (plus the private ``_rates``, every repeat's rate).
    """
    require_sb3()
    from stable_baselines3.common.vec_env import DummyVecEnv

    from jugglerl.adapters.gymnasium import JuggleGymEnv
    from jugglerl.adapters.sb3 import JuggleSB3VecEnv

    def one_env() -> JuggleGymEnv:
        return JuggleGymEnv(device=cfg.device)

    configs: list[tuple[str, int, Callable[[], Any]]] = [
        ("JuggleSB3VecEnv", n, lambda n=n: JuggleSB3VecEnv(n, device=cfg.device, seed=cfg.seed)) for n in envs]
    if single_envs > 0:
        configs.append(("DummyVecEnv", single_envs, lambda: DummyVecEnv([one_env] * single_envs)))
    records = []
    for name, n, make in configs:
        log(f"[sb3 {name} {n}] warm-up ...")
        median, rates = ppo_rate(make(), cfg)
        log(f"[sb3 {name} {n}] median {median:,.0f} env-steps/s (range {min(rates):,.0f}-{max(rates):,.0f})")
        records.append({"vec_env": name, "envs": n, "env_steps_per_s": median, "_rates": rates})
    return records
