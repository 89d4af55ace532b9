"""Flags that mean the same thing in every sub-command, and the one ``--json`` writer.

Every sub-command builds its shared flags here so that a flag has one name, one default and one help
text everywhere (``tests/test_cli_conventions.py`` walks every parser and checks it). This module is
imported while ``jugglerl --help`` builds its parsers, so it imports nothing heavy (no torch).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    from jugglerl.registry import ControllerOptions

DEFAULT_THREADS = 1
"""torch CPU threads of every command that runs torch. One: on a 2-core machine two-thread kernels wait
on each other whenever the other core is busy (docs/training.md, "Speed"); at one thread
training still uses both cores (the critic's share of its rollout and PPO update on a second stream)."""

PRESET_NAMES = ("paper-sim", "real", "twin")
"""Task presets (``jugglerl.task.config.PRESETS``; a test keeps the two equal without importing torch here)."""

JSON_STDOUT = "-"
"""``--json -``: the JSON goes to standard output and the command's human-readable text to stderr."""

_json_stream: TextIO | None = None
"""Where ``write_json(JSON_STDOUT, ...)`` writes: the real stdout, saved by :func:`json_to_stdout`."""


def add_device_arg(p: argparse.ArgumentParser, default: str = "cpu") -> None:
    """--device: cpu, cuda, cuda:N or auto (CUDA when available, else cpu)."""
    p.add_argument("--device", default=default,
                   help=f"torch device: cpu, cuda, cuda:N, or auto (CUDA if available, else cpu) (default {default})")


def check_threads(threads: int, flag: str = "--threads") -> None:
    """ValueError unless 1 <= ``threads`` <= this machine's logical CPUs (more would only oversubscribe the
    cores, and a typo such as 1000000000 makes torch start that many threads and hang)."""
    import os

    cpus = os.cpu_count() or 1
    if not 1 <= threads <= cpus:
        raise ValueError(f"{flag} must be between 1 and this machine's {cpus} logical CPU(s) (got {threads})")


def add_threads_arg(p: argparse.ArgumentParser) -> None:
    """--threads N, with the one project-wide default."""
    p.add_argument("--threads", type=int, default=DEFAULT_THREADS,
                   help=f"torch CPU threads (default {DEFAULT_THREADS})")


def add_preset_arg(p: argparse.ArgumentParser, default: str | None = "real", none_means: str = "") -> None:
    """--preset NAME, validated up front against the task presets."""
    what = f"default {default}" if default is not None else f"default: {none_means}"
    p.add_argument("--preset", default=default, choices=PRESET_NAMES,
                   help=f"task preset: {', '.join(PRESET_NAMES)} ({what})")


def add_params_arg(p: argparse.ArgumentParser) -> None:
    """The --params FILE flag shared by every command that builds a task (train, eval, play)."""
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="YAML parameter file (e.g. from 'jugglerl sysid'); replaces the preset's physical "
                        "parameters (see docs/sysid.md) (default: none, the preset's own)")


def add_policy_args(p: argparse.ArgumentParser, preset: str = "real") -> None:
    """The --checkpoint / --preset / --params flags shared by every command that runs a policy."""
    p.add_argument("--checkpoint", default="default",
                   help="'default' (shipped policy for --preset), a policy.pt, or a run's model_*.pt "
                        "(default: default)")
    add_preset_arg(p, preset)
    add_params_arg(p)


def add_mbpp_args(p: argparse.ArgumentParser) -> None:
    """The MBPP baseline's options (eval and compare)."""
    p.add_argument("--mbpp-open-loop", action="store_true",
                   help="MBPP: plan each hit once and follow it (no replanning; the paper's variant)")
    p.add_argument("--mocap-sigma", type=float, default=1e-3,
                   help="MBPP: std of the simulated mocap noise on the ball position, m (default 0.001)")
    p.add_argument("--mbpp-target-apex", type=float, default=None, metavar="Z",
                   help="MBPP: apex height of the ball to aim for, m, inside the apex window "
                        "(default: the window's centre)")


def controller_options(args: argparse.Namespace) -> ControllerOptions:
    """The registry's controller options from the flags of :func:`add_policy_args` and :func:`add_mbpp_args`
    and --seed (eval and compare)."""
    from jugglerl.registry import ControllerOptions

    return ControllerOptions(checkpoint=args.checkpoint, preset=args.preset, mbpp_open_loop=args.mbpp_open_loop,
                             mocap_sigma=args.mocap_sigma, seed=args.seed,
                             mbpp_target_apex=args.mbpp_target_apex)


def add_json_arg(p: argparse.ArgumentParser, what: str = "the result") -> None:
    """--json FILE|-: write ``what`` as JSON to a file, or to stdout with '-'."""
    p.add_argument("--json", default=None, metavar="FILE",
                   help=f"write {what} as JSON to FILE; '-' writes it to stdout (the text then goes to stderr) "
                        "(default: no JSON)")


def add_no_progress_arg(p: argparse.ArgumentParser) -> None:
    """--no-progress. Progress is a bar on a terminal and a line every few seconds otherwise."""
    p.add_argument("--no-progress", action="store_true",
                   help="no progress output (default: a bar when stderr is a terminal, else a line every 10 s)")


def progress_enabled(args: argparse.Namespace) -> bool:
    """False when the user passed --no-progress."""
    return not getattr(args, "no_progress", False)


def json_to_stdout(args: argparse.Namespace) -> bool:
    """True when the command was asked for ``--json -``."""
    return str(getattr(args, "json", None)) == JSON_STDOUT


def set_json_stream(stream: TextIO | None) -> None:
    """The CLI saves the real stdout here before it sends the human text to stderr (``--json -``)."""
    global _json_stream
    _json_stream = stream


def write_json(path: str | Path | None, data: object) -> None:
    """Write ``data`` as indented JSON to ``path``; ``'-'`` writes to stdout; ``None`` writes nothing.

    A "wrote FILE" note follows on stdout (which is stderr under ``--json -``, see ``jugglerl.cli``).
    """
    if path is None:
        return
    text = json.dumps(data, indent=2) + "\n"
    if str(path) == JSON_STDOUT:
        stream = _json_stream or sys.stdout
        stream.write(text)
        stream.flush()
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(f"wrote {path}")
