"""CLI sub-commands: each module exposes ``add_parser(subparsers)`` and ``run(args) -> int``."""

from __future__ import annotations

import argparse


def add_policy_args(p: argparse.ArgumentParser) -> None:
    """The --checkpoint / --preset pair shared by every command that runs a policy."""
    from jugglerl.task.config import PRESETS

    p.add_argument("--checkpoint", default="default",
                   help="'default' (shipped policy for --preset), a policy.pt, or a run's model_*.pt")
    p.add_argument("--preset", default="real", choices=sorted(PRESETS), help="task preset (default real)")
