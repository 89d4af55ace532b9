"""Up-front checks of what ``jugglerl deploy`` is given: numbers, input files and output paths.

Every check raises ``ValueError`` (``FileNotFoundError`` for a missing input) whose message starts with
the flag's name, before any work starts (no socket bound, nothing written), so a bad argument is one
line and exit status 2 (``jugglerl.cli``). Output paths are checked the way they will be written: the
name (not empty, valid UTF-8, each component at most ``NAME_MAX`` bytes), not a folder, and the
nearest existing folder writable (a file is created there and removed at once: mode bits alone do not
show a read-only mount, an immutable folder, or root's rights).
"""

from __future__ import annotations

import math
import os
import stat
import tempfile
from pathlib import Path

NAME_MAX = 255
"""Longest file name component, bytes (Linux)."""
PATH_MAX = 4095
"""Longest path, bytes (Linux)."""


def check_number(value: float, flag: str, lo: float, hi: float, lo_open: bool = True, unit: str = "") -> float:
    """``value`` if it is a finite number in (``lo``, ``hi``] (``[lo, hi]`` when not ``lo_open``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{flag} must be a number (got {value!r})") from None
    ok = math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi
    if not ok:
        interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise ValueError(f"{flag} must be a finite number in {interval}{' ' + unit if unit else ''} (got {value})")
    return v


def check_int(value: int, flag: str, lo: int, hi: int) -> int:
    """``value`` if it is an integer in [``lo``, ``hi``]."""
    if not lo <= value <= hi:
        raise ValueError(f"{flag} must be an integer in [{lo}, {hi}] (got {value})")
    return value


def _check_name(path: str | os.PathLike, flag: str) -> Path:
    s = os.fspath(path)
    if s == "":
        raise ValueError(f"{flag}: empty path; give a file name")
    try:
        raw = s.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{flag}: path {s!r} is not valid UTF-8") from None
    if len(raw) > PATH_MAX:
        raise ValueError(f"{flag}: path is {len(raw)} bytes long (at most {PATH_MAX})")
    p = Path(s)
    for part in p.parts:
        if len(part.encode("utf-8")) > NAME_MAX:
            raise ValueError(f"{flag}: a file or folder name in the path is {len(part.encode('utf-8'))} bytes long "
                             f"(at most {NAME_MAX})")
    return p


def _stat(p: Path, flag: str, follow: bool = True) -> os.stat_result | None:
    try:
        return p.stat() if follow else p.lstat()
    except FileNotFoundError:
        return None
    except OSError as exc:  # ENOTDIR, ELOOP, EACCES...
        raise ValueError(f"{flag} {str(p)!r}: {exc.strerror or exc}") from None


def check_input_file(path: str | os.PathLike, flag: str, what: str = "file") -> Path:
    """``path`` if it names a readable regular file; FileNotFoundError (``"{flag}: {what} not found"``) if it
    does not exist."""
    p = _check_name(path, flag)
    st = _stat(p, flag)
    if st is None:
        raise FileNotFoundError(f"{flag}: {what} not found: {p}")
    if stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{flag} {p} is a directory; give a file")
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{flag} {p} is not a regular file")
    try:
        with p.open("rb"):
            pass
    except OSError as exc:
        raise ValueError(f"{flag} {p}: cannot read: {exc.strerror or exc}") from None
    return p


def check_output_file(path: str | os.PathLike, flag: str) -> Path:
    """``path`` if a file can be written there (see the module docstring); nothing is left behind."""
    p = _check_name(path, flag)
    st = _stat(p, flag)
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{flag} {p} is a directory; give a file name")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{flag} {p} exists and is not a regular file")
    folder = p.parent
    while _stat(folder, flag) is None:  # the nearest existing folder (the rest is created when writing)
        folder = folder.parent
    if not folder.is_dir():
        raise ValueError(f"{flag} {p}: {folder} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".jugglerl-write-check-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{flag} {p}: cannot write in {folder}: {exc.strerror or exc}") from None
    if st is not None:
        try:
            os.close(os.open(p, os.O_WRONLY | os.O_APPEND))  # opens without changing it
        except OSError as exc:
            raise ValueError(f"{flag} {p}: cannot write: {exc.strerror or exc}") from None
    return p
