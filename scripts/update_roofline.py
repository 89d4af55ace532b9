"""How far the PPO update is from its matrix-product floor, and what a 2x end-to-end target demands.

    OMP_NUM_THREADS=1 PYTHONPATH=src python scripts/update_roofline.py [--envs 4096] [--repeats 3] [--json F]
        [--bench-json B]

1. Times the training loop (``measure_training``: the default ``cpu`` profile and the loop before
   issue 12, ``BASELINE_OVERRIDES``) back to back, as ``jugglerl bench --train --baseline`` does, or
   reads those records from ``--bench-json`` (the JSON of ``jugglerl bench --train --baseline``:
   its "baseline" and "default" records).
2. Times, single-threaded, only the matrix products one PPO update must compute for the default
   actor/critic MLPs: per minibatch of B samples and per linear layer the forward ``addmm``, the
   weight gradient and (except the first layer) the input gradient; epochs x minibatches of them.
   At one torch thread actor and critic run on two single-threaded streams in ``FastPPO``, so the
   floor of the update is the slower of the two streams (and their sum on one core). The update is
   timed in float32 (``update_precision='float32'``), the precision of the products timed here.
3. Prints the update's remainder above that floor (elementwise work, optimiser, clipping, Python)
   and the update time a 2x end-to-end speed-up over the baseline would need with today's rollout.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace

import torch

from jugglerl.task.config import TaskConfig
from jugglerl.task.overrides import apply_task_overrides
from jugglerl.training.config import TrainConfig
from jugglerl.training.throughput import Variant, baseline_variant, measure_training


def layer_dims(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> list[tuple[int, int]]:
    """(fan_in, fan_out) of each linear layer of an MLP."""
    dims = [in_dim, *hidden, out_dim]
    return list(zip(dims[:-1], dims[1:], strict=True))


def gemm_time(batch: int, layers: list[tuple[int, int]], repeats: int = 20) -> tuple[float, float]:
    """(median seconds, FLOPs) of the forward and backward matrix products of one minibatch."""
    xs = [torch.randn(batch, i) for i, _ in layers]
    ws = [torch.randn(o, i) for i, o in layers]
    bs = [torch.randn(o) for _, o in layers]
    gs = [torch.randn(batch, o) for _, o in layers]
    flops = 0
    for k, (i, o) in enumerate(layers):
        flops += 2 * batch * i * o * (3 if k else 2)  # forward, weight grad, input grad (not layer 0)

    def once() -> None:
        for k in range(len(layers)):
            torch.addmm(bs[k], xs[k], ws[k].t())
            torch.mm(gs[k].t(), xs[k])
            if k:
                torch.mm(gs[k], ws[k])

    once()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        once()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), flops


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=4096)
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", default=None)
    p.add_argument("--bench-json", default=None, help="records of `jugglerl bench --train --baseline --json`")
    args = p.parse_args()
    cfg = replace(TrainConfig(), num_envs=args.envs, update_precision="float32")
    task = apply_task_overrides(TaskConfig.preset(cfg.preset), list(cfg.training_task_overrides))
    if args.bench_json:
        with open(args.bench_json) as f:
            data = json.load(f)
        rows = data if isinstance(data, list) else data.get("records", data.get("train", []))
        by_name = {r["name"]: r for r in rows}
        base, new = by_name["baseline"], by_name["default"]
        cfg = replace(cfg, num_envs=int(new.get("num_envs", cfg.num_envs)))
    else:
        base, new = measure_training([baseline_variant(cfg), Variant("default", cfg)], iterations=args.iterations,
                                     repeats=args.repeats, task=task, log=print)
    torch.set_num_threads(1)
    b = cfg.num_envs * cfg.steps_per_env // cfg.num_minibatches
    per_update = cfg.num_epochs * cfg.num_minibatches
    actor = layer_dims(task.policy_obs_dim, cfg.hidden_dims, 4)
    critic = layer_dims(task.policy_obs_dim + (3 if task.privileged_physics else 1), cfg.hidden_dims, 1)
    ta, fa = gemm_time(b, actor)
    tc, fc = gemm_time(b, critic)
    floor_parallel = per_update * max(ta, tc)
    floor_serial = per_update * (ta + tc)
    base_total = base["rollout_s"] + base["update_s"]
    need_update = base_total / 2.0 - new["rollout_s"]
    out = {
        "minibatch": b, "minibatches_per_update": per_update, "actor_layers": actor, "critic_layers": critic,
        "gemm_s_per_minibatch": {"actor": ta, "critic": tc},
        "gemm_gflops_per_s": {"actor": fa / ta / 1e9, "critic": fc / tc / 1e9},
        "update_gemm_floor_s": {"two_streams": floor_parallel, "one_core": floor_serial},
        "baseline": {k: base[k] for k in ("env_steps_per_s", "rollout_s", "update_s")},
        "default": {k: new[k] for k in ("env_steps_per_s", "rollout_s", "update_s", "speedup")},
        "update_s_needed_for_2x_with_todays_rollout": need_update,
    }
    print(f"\nminibatch {b} samples, {per_update} per update; actor {actor}, critic {critic}")
    print(f"matrix products per minibatch (1 thread): actor {1e3 * ta:.2f} ms ({fa / ta / 1e9:.1f} GFLOP/s), "
          f"critic {1e3 * tc:.2f} ms ({fc / tc / 1e9:.1f} GFLOP/s)")
    print(f"update floor (matrix products only): {1e3 * floor_parallel:.0f} ms on two streams, "
          f"{1e3 * floor_serial:.0f} ms on one core")
    print(f"measured update: {1e3 * new['update_s']:.0f} ms per iteration (baseline {1e3 * base['update_s']:.0f}); "
          f"rollout {1e3 * new['rollout_s']:.0f} ms (baseline {1e3 * base['rollout_s']:.0f}); "
          f"speed-up {new['speedup']:.2f}x")
    print(f"2x end to end with today's rollout needs an update of <= {1e3 * need_update:.0f} ms "
          f"({need_update / floor_parallel:.1f}x the two-stream floor)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
