"""``jugglerl export``: a policy -> policy.onnx (normaliser and deterministic action baked in)."""

from __future__ import annotations

import argparse
import json

from jugglerl.commands.options import (
    add_policy_args,
    check_checkpoint,
    check_count,
    check_input_file,
    check_output_file,
    path_arg,
)

MAX_CHECK = 1_000_000
"""Most random observations --check compares (a million takes seconds; more only costs memory)."""


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("export", help="export a policy to ONNX for the deployment runtime",
                       description="Write policy.onnx: input 'obs' (N, 24|26) -> output 'action' (N, 4) in [-1, 1], "
                                   "observation normaliser and mean action inside, pinned opset, metadata "
                                   "(observation layout, action mapping, training config hash).")
    add_policy_args(p)
    p.add_argument("--out", type=path_arg, required=True, help="output .onnx FILE")
    p.add_argument("--opset", type=int, default=18, help="ONNX opset (default 18)")
    p.add_argument("--check", type=int, default=1000,
                   help="compare onnxruntime with torch on this many random observations (0: skip; default 1000)")
    return p


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from jugglerl.deploy.export import ExportConfig, OnnxPolicy, export_onnx
    from jugglerl.training.checkpoints import load_policy

    check_output_file(args.out, "--out")
    check_checkpoint(args.checkpoint)
    check_input_file(args.params, "--params")
    check_count(args.check, "--check", 0, MAX_CHECK)
    torch.set_num_threads(1)
    meta = export_onnx(args.checkpoint, args.out, preset=args.preset, cfg=ExportConfig(opset=args.opset))
    print(f"wrote {args.out} (opset {args.opset}, preset {meta['preset']}, "
          f"train config {meta['train_config_hash'][:12]})")
    print("action mapping:", json.loads(meta["action_mapping"])["formula"])
    if args.check > 0:
        policy = load_policy(args.checkpoint, preset=args.preset)
        gen = torch.Generator().manual_seed(0)
        obs = torch.randn(args.check, policy.obs_dim, generator=gen)
        err = float(np.abs(OnnxPolicy(args.out)(obs.numpy()) - policy.act(obs).numpy()).max())
        print(f"onnxruntime vs torch on {args.check} random observations: max |diff| = {err:.2e}")
        if not err <= 1e-5:  # NaN fails too
            args.out.unlink(missing_ok=True)
            raise ValueError(f"exported policy differs from torch by {err:.2e} (must be <= 1e-5); {args.out} removed")
    return 0
