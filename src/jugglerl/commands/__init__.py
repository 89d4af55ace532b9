"""CLI sub-commands: each module exposes ``add_parser(subparsers)`` and ``run(args) -> int``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_params_arg(p: argparse.ArgumentParser) -> None:
    """The --params FILE flag shared by every command that builds a task (train, eval, play)."""
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="YAML parameter file (e.g. from 'jugglerl sysid'); replaces the preset's physical "
                        "parameters (see docs/sysid.md) (default: none, the preset's own)")


def add_policy_args(p: argparse.ArgumentParser, preset: str = "real") -> None:
    """The --checkpoint / --preset / --params flags shared by every command that runs a policy."""
    from jugglerl.commands.options import add_preset_arg

    p.add_argument("--checkpoint", default="default",
                   help="'default' (shipped policy for --preset), a policy.pt, or a run's model_*.pt "
                        "(default: default)")
    add_preset_arg(p, preset)
    add_params_arg(p)
