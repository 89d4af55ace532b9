"""CLI sub-commands: each module exposes ``add_parser(subparsers)`` and ``run(args) -> int``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_params_arg(p: argparse.ArgumentParser) -> None:
    """The --params FILE flag shared by every command that builds a task (train, eval, play)."""
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="YAML parameter file (e.g. from 'jugglerl sysid'); replaces the preset's physical "
                        "parameters (see docs/sysid.md)")


def add_policy_args(p: argparse.ArgumentParser) -> None:
    """The --checkpoint / --preset / --params flags shared by every command that runs a policy."""
    from jugglerl.task.config import PRESETS

    p.add_argument("--checkpoint", default="default",
                   help="'default' (shipped policy for --preset), a policy.pt, or a run's model_*.pt")
    p.add_argument("--preset", default="real", choices=sorted(PRESETS), help="task preset (default real)")
    add_params_arg(p)
