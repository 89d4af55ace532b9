"""``jugglerl`` command line: one sub-command per user job.

Each sub-command lives in ``jugglerl/commands/<name>.py`` and exposes ``add_parser(subparsers)``
and ``run(args) -> int``. Library code raises ``ValueError``/``FileNotFoundError`` with a clear
message; this module turns them into a one-line error and exit code 2.

Building the parser imports every command module but no torch: ``jugglerl --help`` and
``jugglerl --version`` answer at once, torch loads when a command runs. With ``--json -`` the
command's human-readable text goes to stderr and only the JSON to stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys

from jugglerl import __version__

COMMANDS = ("bench", "train", "eval", "compare", "experiment", "play", "view", "curves", "report", "export", "deploy",
            "sysid", "sweep")
"""Sub-command modules under jugglerl.commands, in --help order."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jugglerl",
        description="Quadrotor ball juggling with deep RL: simulate, train, evaluate, watch.",
        epilog="Every command has --help. Shared conventions: --json FILE|- (- : stdout), --no-progress on "
               "long commands, --device cpu|cuda|cuda:N|auto, --threads (default 1), --seed.",
    )
    parser.add_argument("--version", action="version", version=f"jugglerl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"jugglerl.commands.{name}")
        p = module.add_parser(sub)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    from jugglerl.commands.options import json_to_stdout, set_json_stream

    try:
        if json_to_stdout(args):
            set_json_stream(sys.stdout)
            try:
                with contextlib.redirect_stdout(sys.stderr):
                    return int(args._run(args) or 0)
            finally:
                set_json_stream(None)
        return int(args._run(args) or 0)
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"jugglerl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jugglerl {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
