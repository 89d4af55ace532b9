"""Flags that mean the same thing in every sub-command, and the one ``--json`` writer.

Every sub-command builds its shared flags here so that a flag has one name, one default and one help
text everywhere (``tests/test_cli_conventions.py`` walks every parser and checks it). This module is
imported while ``jugglerl --help`` builds its parsers, so it imports nothing heavy (no torch).
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import re
import stat
import sys
import tempfile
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

SEED_MAX = 2**32 - 1
"""Largest --seed: seeds are 0 .. 2**32 - 1 (numpy's and torch's generators both take that range)."""

MAX_SECONDS = 3600.0
"""Longest episode or trial a command simulates, s (one hour of flight; the paper's episodes are 60 s)."""

MAX_EPISODES = 1_000_000
"""Most episodes (parallel envs) one evaluation runs; memory is checked as well (``jugglerl.devices``)."""

MAX_MOCAP_SIGMA = 1.0
"""Largest --mocap-sigma, m (noise larger than the workspace carries no position)."""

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
    p.add_argument("--params", type=path_arg, default=None, metavar="FILE",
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


def check_controller_args(args: argparse.Namespace) -> None:
    """ValueError for an MBPP flag outside its range (checked whichever controller runs): --mocap-sigma in
    [0, MAX_MOCAP_SIGMA] m, --mbpp-target-apex finite (:func:`check_target_apex` checks the window)."""
    check_range(args.mocap_sigma, "--mocap-sigma", 0.0, MAX_MOCAP_SIGMA, unit="m")
    check_range(args.mbpp_target_apex, "--mbpp-target-apex", -math.inf, math.inf, unit="m")


def check_target_apex(apex: float | None, task: object) -> None:
    """ValueError unless --mbpp-target-apex (if given) lies in ``task.apex_window``."""
    if apex is None:
        return
    lo, hi = task.apex_window
    if not lo <= apex <= hi:
        raise ValueError(f"--mbpp-target-apex must lie in the task's apex window [{lo:g}, {hi:g}] m (got {apex})")


def controller_options(args: argparse.Namespace) -> ControllerOptions:
    """The registry's controller options from the flags of :func:`add_policy_args` and :func:`add_mbpp_args`
    and --seed (eval and compare)."""
    from jugglerl.registry import ControllerOptions

    return ControllerOptions(checkpoint=args.checkpoint, preset=args.preset, mbpp_open_loop=args.mbpp_open_loop,
                             mocap_sigma=args.mocap_sigma, seed=args.seed,
                             mbpp_target_apex=args.mbpp_target_apex)


FAILSAFE_FLAGS = {"--failsafe-box-xy": ("box_xy", "M", 1.5, "soft box: |x| or |y| of the drone above this fires the "
                                                        "fail-safe, m"),
                  "--failsafe-ahead-xy": ("ahead_xy", "M", 1.8,
                                          "a horizontal stopping point (the drone braking from its velocity) "
                                          "beyond this fires the fail-safe, m"),
                  "--failsafe-brake-acc": ("brake_acc", "M/S2", 3.0,
                                           "the deceleration the box's look-ahead counts on: a drone that could not "
                                           "stop short of --failsafe-ahead-xy at it fires the fail-safe, m/s^2"),
                  "--failsafe-max-tilt": ("max_tilt_deg", "DEG", 60.0, "a tilt above this fires the fail-safe, deg"),
                  "--failsafe-max-speed": ("max_speed", "M/S", 4.0,
                                           "a drone speed above this fires the fail-safe, m/s"),
                  "--failsafe-ball-below": ("ball_below_m", "M", 0.3, "the ball this far below the racket fires "
                                                                      "the fail-safe, m"),
                  "--failsafe-hold-z": ("hold_z", "M", 1.0, "the fail-safe's hold height, m"),
                  "--failsafe-hold-s": ("hold_s", "S", 2.0, "the fail-safe's hold before it lands, s"),
                  "--failsafe-land-speed": ("land_speed", "M/S", 0.3, "the fail-safe's descent rate, m/s")}
"""Fail-safe flag -> (``deploy.safety.SafetyConfig`` field, metavar, its default, help); a test keeps the
defaults equal to the dataclass's (not imported here: --help stays light)."""
FAILSAFE_BOX_Z = (0.5, 2.6)
"""= ``SafetyConfig.box_z``, the default of ``--failsafe-box-z``."""


def add_failsafe_args(p: argparse.ArgumentParser) -> None:
    """--no-failsafe and the fail-safe's tuning flags (docs/deploy.md, "Fail-safe")."""
    p.add_argument("--no-failsafe", action="store_true",
                   help="disable the fail-safe (soft box and its look-ahead, tilt, speed, ball lost -> hold, then "
                        "land; default: on)")
    p.add_argument("--failsafe-box-z", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="soft box: drone height outside [LO, HI] m fires the fail-safe (default "
                        f"{FAILSAFE_BOX_Z[0]:g} {FAILSAFE_BOX_Z[1]:g}); the box must lie inside the task's drone_out "
                        "bounds")
    for flag, (_, metavar, default, what) in FAILSAFE_FLAGS.items():
        p.add_argument(flag, type=float, default=None, metavar=metavar, help=f"{what} (default {default:g})")


def failsafe_config(args: argparse.Namespace, base, task=None):
    """``base`` (a ``deploy.safety.SafetyConfig``) with the fail-safe flags given in ``args``; ValueError naming
    the flag for a bad value. With ``task`` (a ``TaskConfig``) the box is also checked against the task's
    ``drone_out`` bounds here, before anything is built or flown."""
    from dataclasses import replace

    changes: dict = {}
    flags: dict[str, str] = {}
    for flag, (name, *_) in FAILSAFE_FLAGS.items():
        value = getattr(args, flag[2:].replace("-", "_"), None)
        if value is not None:
            check_range(value, flag, 0.0, 1e3, low_open=True)
            changes[name], flags[name] = value, flag
    if getattr(args, "failsafe_box_z", None) is not None:
        lo, hi = args.failsafe_box_z
        check_range(lo, "--failsafe-box-z", 0.0, 1e3)
        check_range(hi, "--failsafe-box-z", 0.0, 1e3)
        changes["box_z"], flags["box_z"] = (lo, hi), "--failsafe-box-z"
    if getattr(args, "no_failsafe", False):
        changes["enabled"] = False
    try:
        cfg = replace(base, **changes)
        if task is not None and cfg.enabled:
            cfg.check_task(task)
    except ValueError as exc:
        msg = str(exc)
        for name, flag in flags.items():  # "SafetyConfig.ahead_xy must ..." -> "--failsafe-ahead-xy must ..."
            msg = msg.replace(f"SafetyConfig.{name} ", f"{flag} ")
        raise ValueError(msg if msg.startswith("--") else f"fail-safe flags: {msg}") from None
    return cfg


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

    The text is valid JSON: a NaN or infinity (a metric with no sample, such as the apex error of an
    evaluation without a hit) is written as ``null`` (:func:`json_safe`). A "wrote FILE" note follows on
    stdout (which is stderr under ``--json -``, see ``jugglerl.cli``).
    """
    if path is None:
        return
    text = json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n"
    if str(path) == JSON_STDOUT:
        stream = _json_stream or sys.stdout
        stream.write(text)
        stream.flush()
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(f"wrote {path}")


# --- argument checks: every command runs them at the top of run(), before any work -----------------
# Output paths are checked the way they will be written: a non-existent folder above an output file (or an
# output folder) is created when the command writes, so the nearest existing folder above it must take a
# new file (a temporary probe file is created there and removed at once: mode bits alone miss a read-only
# mount, an immutable folder and root's rights). No check leaves anything behind.
def path_arg(text: str) -> Path:
    """argparse ``type=`` of every path flag: a :class:`Path`, but not from '' (``Path('')`` is the current
    folder, so an empty ``--out ''`` would otherwise write there)."""
    if not text:
        raise argparse.ArgumentTypeError("the path must not be empty")
    return Path(text)


def show_path(path: str | Path, limit: int = 300) -> str:
    """``path`` for an error message: escapes for bytes that are not UTF-8; a real path is shown whole, a
    name longer than ``limit`` characters (a paste gone wrong) shortened to its ends and its length."""
    text = str(path).encode("utf-8", "backslashreplace").decode("utf-8")
    return text if len(text) <= limit else f"{text[:limit // 2]}...{text[-limit // 4:]} ({len(text)} characters)"


def _show_number(value: object) -> str:
    """``value`` for an error message: 50.0 as 50, 1e9 as 1e+09, a float ``%g`` would round as its repr."""
    if isinstance(value, float) and math.isfinite(value):
        short = f"{value:g}"
        return short if float(short) == value else repr(value)
    return str(value)


def check_range(value: float | None, flag: str, low: float, high: float, *, low_open: bool = False,
                unit: str = "") -> float | None:
    """``value`` as a float if it is a finite number in [low, high] ((low, high] with ``low_open``; infinite
    bounds: any finite number); ValueError naming ``flag``, the interval and ``unit`` otherwise. None (flag
    not given) passes and is returned."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{flag} must be a number (got {value!r})") from None
    inside = low < v <= high if low_open else low <= v <= high  # False for NaN
    if not (math.isfinite(v) and inside):
        bounds = "" if math.isinf(low) and math.isinf(high) else f" in {'(' if low_open else '['}{low:g}, {high:g}]"
        raise ValueError(f"{flag} must be a finite number{bounds}{' ' + unit if unit else ''} "
                         f"(got {_show_number(value)})")
    return v


def check_count(value: int | None, flag: str, low: int, high: int) -> int | None:
    """``value`` if ``low <= value <= high`` (counts, sizes, seeds, priorities); ValueError naming ``flag`` and
    the range otherwise. None (flag not given) passes."""
    if value is not None and not low <= value <= high:
        raise ValueError(f"{flag} must be in [{low}, {high}] (got {value})")
    return value


def check_seed(seed: int | None, flag: str = "--seed") -> None:
    """ValueError unless ``0 <= seed <= SEED_MAX``."""
    check_count(seed, flag, 0, SEED_MAX)


def check_checkpoint(spec: str | Path, flag: str = "--checkpoint") -> None:
    """ValueError unless ``spec`` is 'default' or an existing file (a policy or checkpoint; the loader checks
    its contents)."""
    check_text(str(spec), flag)
    if str(spec) == "default":
        return
    path = Path(spec)
    if not path.is_file():
        what = "is a folder, not a policy file" if path.is_dir() else "checkpoint not found"
        raise ValueError(f"{flag} {show_path(path)}: {what} (give 'default' or a policy file)")


def check_text(value: str | None, flag: str) -> None:
    """ValueError for an empty name (a checkpoint, preset or project name); None (not given) passes."""
    if value is not None and not value.strip():
        raise ValueError(f"{flag} must not be empty")


def _check_path_name(path: str | Path, flag: str) -> Path:
    """``path`` as a Path, unless it is '', a name that is not UTF-8 (the commands print and embed their
    paths), or one longer than the file system takes (NAME_MAX per component, PATH_MAX in all)."""
    text = os.fspath(path)
    if not text:
        raise ValueError(f"{flag} must not be empty")
    path = Path(text)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{flag} {show_path(path)}: the name is not valid UTF-8; give a UTF-8 name") from None
    anchor = _existing_ancestor(path)
    name_max = _pathconf(anchor, "PC_NAME_MAX", 255)
    path_max = _pathconf(anchor, "PC_PATH_MAX", 4096)
    if any(len(os.fsencode(part)) > name_max for part in path.parts):
        raise ValueError(f"{flag} {show_path(path)}: a file or folder name is longer than {name_max} bytes")
    if len(os.fsencode(os.path.abspath(path))) >= path_max:
        raise ValueError(f"{flag} {show_path(path)}: the path is longer than {path_max - 1} bytes")
    return path


def _pathconf(path: Path, name: str, default: int) -> int:
    try:
        return int(os.pathconf(path, name))
    except (OSError, ValueError):
        return default


def _exists(path: Path) -> bool:
    """``path.exists()``, False where even asking fails (a name too long)."""
    try:
        return path.exists()
    except OSError:
        return False


def _existing_ancestor(path: Path) -> Path:
    """The nearest folder above ``path`` (or ``path`` itself) that exists."""
    p = Path(os.path.abspath(path))
    while not _exists(p) and p != p.parent:
        p = p.parent
    return p


def _stat(path: Path, flag: str, follow: bool = True) -> os.stat_result | None:
    """``path``'s stat (``lstat`` unless ``follow``); None where nothing is there (also below a file);
    ValueError naming ``flag`` for any other reason it cannot be asked (a loop of links, no permission)."""
    try:
        return path.stat() if follow else path.lstat()
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        raise ValueError(f"{flag} {show_path(path)}: {exc.strerror or exc}") from None


def _probe_folder(folder: Path, flag: str, path: Path) -> None:
    """ValueError unless a file can be created in the existing folder ``folder`` (a temporary file, removed)."""
    if not folder.is_dir():
        raise ValueError(f"{flag} {show_path(path)}: {show_path(folder)} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".jugglerl-probe-", dir=folder)
    except OSError as exc:
        raise ValueError(f"{flag} {show_path(path)}: cannot write in {show_path(folder)} "
                         f"({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: str | Path | None, flag: str, stdout_ok: bool = False,
                      symlink_ok: bool = True) -> Path | None:
    """``path`` as a Path if it can be written as a file; ValueError naming ``flag`` otherwise.

    Refused: '', a name that is not UTF-8 or longer than the file system takes, a folder, something other
    than a regular file (a FIFO, a device), an existing file that cannot be opened for writing, a symbolic
    link unless ``symlink_ok``, and a path whose folder (or, when that does not exist yet and will be
    created, the nearest existing folder above it) takes no new file. Creates nothing (the probe file is
    removed). None passes; '-' passes when ``stdout_ok`` (``--json -``); both return None.
    """
    if path is None or (stdout_ok and str(path) == JSON_STDOUT):
        return None
    path = _check_path_name(path, flag)
    st = _stat(path, flag, follow=symlink_ok)
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise ValueError(f"{flag} {show_path(path)} is a symbolic link; refusing to follow it (give the real "
                             "path)")
        if stat.S_ISDIR(st.st_mode):
            raise ValueError(f"{flag} {show_path(path)} is a folder; give a file name")
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"{flag} {show_path(path)} exists and is not a regular file")
        try:  # opens for appending and writes nothing: fails on a read-only or immutable file
            os.close(os.open(path, os.O_WRONLY | os.O_APPEND))
        except OSError as exc:
            raise ValueError(f"{flag} {show_path(path)}: cannot write it ({exc.strerror or exc})") from None
    _probe_folder(_existing_ancestor(path.parent), flag, path)
    return path


def check_output_dir(path: str | Path | None, flag: str) -> Path | None:
    """``path`` as a Path if it can be used as an output folder: not '', not an existing file, a UTF-8 name
    within the length limits, and it (or, when it will be created, the nearest existing folder above it)
    takes a new file; ValueError naming ``flag`` otherwise. Creates nothing. None passes."""
    if path is None:
        return None
    path = _check_path_name(path, flag)
    st = _stat(path, flag)
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{flag} {show_path(path)} exists and is not a folder")
    _probe_folder(_existing_ancestor(path), flag, path)
    return path


def check_input_file(path: str | Path | None, flag: str, what: str = "file", folder_ok: bool = False) -> Path | None:
    """``path`` as a Path if it names a readable regular file (or, with ``folder_ok``, a folder: a ROS 2 bag).

    ValueError naming ``flag`` for '', a name that is not UTF-8 or too long, a folder, something other than a
    regular file, a file that cannot be read, or a path below a file; FileNotFoundError
    (``"FLAG PATH: WHAT not found"``) when nothing is there. None passes.
    """
    if path is None:
        return None
    path = _check_path_name(path, flag)
    st = _stat(path, flag)
    if st is None:
        anchor = _existing_ancestor(path.parent)
        if not anchor.is_dir():
            raise ValueError(f"{flag} {show_path(path)}: {show_path(anchor)} is not a folder")
        raise FileNotFoundError(f"{flag} {show_path(path)}: {what} not found")
    if stat.S_ISDIR(st.st_mode):
        if folder_ok:
            return path
        raise ValueError(f"{flag} {show_path(path)} is a folder; give a file")
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{flag} {show_path(path)} is not a regular file")
    try:
        with path.open("rb"):
            pass
    except OSError as exc:
        raise ValueError(f"{flag} {show_path(path)}: cannot read it ({exc.strerror or exc})") from None
    return path


def describe_os_error(exc: OSError) -> str:
    """One line for an OSError: its reason and the path it names, if any (shortened, escaped)."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.errno == errno.ENAMETOOLONG:
        reason = "file name too long"
    names = [show_path(f) for f in (exc.filename, exc.filename2) if f is not None]
    return f"{' -> '.join(names)}: {reason}" if names else reason


def json_safe(data: object) -> object:
    """``data`` with every NaN and infinity (float, also inside lists, tuples and dicts) replaced by None,
    so that it is valid JSON (``null``)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: json_safe(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_safe(v) for v in data]
    return data


RAY_ADDRESS = re.compile(r"(ray://)?[A-Za-z0-9][A-Za-z0-9.-]*:[0-9]{1,5}")
"""What ``--ray`` takes besides 'auto': a cluster's HOST:PORT (``ray start --head`` prints it) or ray://HOST:PORT."""
