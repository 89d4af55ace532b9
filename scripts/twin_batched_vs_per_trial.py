"""Batched lockstep twin vs the previous per-trial implementation (tests/reference), same seed and twin.

    PYTHONPATH=src:. python scripts/twin_batched_vs_per_trial.py --twin paper --cap 20 --trials 20 --seed 0

Prints, for each implementation, the CPU time, the successful hits per trial and their mean, the
simulated trial-seconds and the runtimes' mean state age (p50 / p99). Used for BENCHMARKS.md (issue 13,
"Speed" and "Batched vs per-trial"). Run from the repository root (it imports ``tests.reference``).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--twin", default="paper", help="twin preset or YAML file (default paper)")
    ap.add_argument("--cap", type=float, default=20.0, help="trial cap, s (default 20)")
    ap.add_argument("--trials", type=int, default=20, help="trials (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from tests.reference.lockstep_v1 import run_lockstep as run_per_trial

    from jugglerl.commands.experiment import load_twin
    from jugglerl.deploy.export import OnnxPolicy, export_onnx
    from jugglerl.twin.experiments import FIXED_RELEASE_M, _task
    from jugglerl.twin.lockstep import run_lockstep

    twin = replace(load_twin(args.twin), trial_cap_s=args.cap)
    task = _task(twin, FIXED_RELEASE_M)
    with tempfile.TemporaryDirectory() as tmp:
        export_onnx("default", Path(tmp) / "policy.onnx", preset=twin.task_preset)
        policy = OnnxPolicy(Path(tmp) / "policy.onnx")
        for name, run in (("per-trial (previous)", run_per_trial), ("batched", run_lockstep)):
            t0 = time.process_time()
            res = run(twin, task, lambda i: policy, args.trials, seed=args.seed)
            cpu = time.process_time() - t0
            hits = [r.successful_hits for r in res]
            print(f"{name}: cpu {cpu:.1f} s, hits {hits}, mean {np.mean(hits):.2f}, trial-seconds "
                  f"{sum(r.seconds for r in res):.1f}, state age p50 {np.mean([r.state_age_ms_p50 for r in res]):.3f} "
                  f"ms / p99 {np.mean([r.state_age_ms_p99 for r in res]):.3f} ms", flush=True)


if __name__ == "__main__":
    main()
