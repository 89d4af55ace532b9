"""``jugglerl`` command line: one sub-command per user job.

Each sub-command lives in ``jugglerl/commands/<name>.py`` and exposes ``add_parser(subparsers)``
and ``run(args) -> int``. Library code raises ``ValueError``/``FileNotFoundError`` with a clear
message; this module turns them, any other ``OSError`` (a folder that cannot be written, a name too
long, a port in use) and ``UnicodeError`` into one line ``jugglerl CMD: error: ...`` and exit code 2.
A flag argparse rejects is one such line too (with a pointer to ``--help``, no usage block).

Building the parser imports every command module but no torch: ``jugglerl --help`` and
``jugglerl --version`` answer at once, torch loads when a command runs. With ``--json -`` the
command's human-readable text goes to stderr and only the JSON to stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
from typing import NoReturn

from jugglerl import __version__

COMMANDS = ("bench", "train", "eval", "compare", "experiment", "play", "view", "curves", "report", "export", "deploy",
            "sysid", "sweep")
"""Sub-command modules under jugglerl.commands, in --help order."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, ``PROG: error: MESSAGE (see PROG --help)``, exit 2;
    its sub-command parsers are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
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
    from jugglerl.commands.options import describe_os_error, json_to_stdout, set_json_stream

    try:
        if json_to_stdout(args):
            set_json_stream(sys.stdout)
            try:
                with contextlib.redirect_stdout(sys.stderr):
                    return int(args._run(args) or 0)
            finally:
                set_json_stream(None)
        return int(args._run(args) or 0)
    except UnicodeError as exc:  # a ValueError too: a name or a file that is not valid UTF-8
        _error(args.command, f"{exc} (a file name or file that is not UTF-8?)")
        return 2
    except ValueError as exc:
        _error(args.command, str(exc))
        return 2
    except OSError as exc:  # FileNotFoundError, PermissionError, IsADirectoryError, ENAMETOOLONG, EADDRINUSE, ...
        _error(args.command, describe_os_error(exc))
        return 2
    except KeyboardInterrupt:
        print(f"jugglerl {args.command}: interrupted", file=sys.stderr)
        return 130


def _error(command: str, message: str) -> None:
    """Print ``jugglerl COMMAND: error: MESSAGE`` as one line on stderr: a multi-line message joined with
    '; ', characters that are not UTF-8 (from a file name) escaped."""
    text = "; ".join(line.strip() for line in message.splitlines() if line.strip()) or message
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    print(f"jugglerl {command}: error: {text}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
