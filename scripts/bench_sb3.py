"""SB3 PPO throughput (env-steps/s, collection + updates) on the batched VecEnv vs SB3's DummyVecEnv of
single gymnasium envs. Needs stable-baselines3. Medians of 3 timed learn() calls after one warm-up
iteration; one torch thread. Usage: python scripts/bench_sb3.py (numbers in BENCHMARKS.md)."""

import statistics
import time

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from jugglerl.adapters.gymnasium import JuggleGymEnv
from jugglerl.adapters.sb3 import JuggleSB3VecEnv


def rate(env, n: int, iters: int = 4) -> float:
    """Median env-steps/s of PPO (n_steps 16, one epoch) over ``iters`` iterations, 3 repeats."""
    m = PPO("MlpPolicy", env, n_steps=16, batch_size=min(4096, n * 16), n_epochs=1, seed=0, device="cpu",
            policy_kwargs={"net_arch": [64, 64]})
    m.learn(n * 16)  # warm-up iteration
    out = []
    for _ in range(3):
        t0 = time.perf_counter()
        m.learn(n * 16 * iters, reset_num_timesteps=False)
        out.append(n * 16 * iters / (time.perf_counter() - t0))
    return statistics.median(out)


if __name__ == "__main__":
    torch.set_num_threads(1)
    print("batched 256:", round(rate(JuggleSB3VecEnv(256), 256)))
    print("batched 1024:", round(rate(JuggleSB3VecEnv(1024), 1024, 2)))
    print("DummyVecEnv 16 x JuggleGymEnv:", round(rate(DummyVecEnv([lambda: JuggleGymEnv() for _ in range(16)]), 16)))
