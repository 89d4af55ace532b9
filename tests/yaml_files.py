"""Hostile YAML files for the tests of every flag that reads one (``--params``, ``train --config``,
``--twin``), and a guard that turns a memory or time bomb into a test failure."""

from __future__ import annotations

import signal
import time
import tracemalloc
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def billion_laughs(parent: str, key: str) -> str:
    """``parent: {key: [...]}`` whose list ends in 9 nested levels of 9 aliases each: 9**9 "lol" strings
    (some GB) once walked, in a few hundred bytes."""
    levels = ['&a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    levels += [f"&{c} [{', '.join(['*' + p] * 9)}]" for p, c in zip("abcdefgh", "bcdefghi", strict=True)]
    return f"{parent}:\n  {key}: [{', '.join(levels)}]\n"


def bad_yaml_files(folder: Path, parent: str, key: str) -> dict[str, tuple[Path, str]]:
    """{case: (path, text the error must hold)}: a billion-laughs file (its bomb at ``parent.key``), a
    2 MB file, a directory and a file truncated inside a list."""
    folder.mkdir(parents=True, exist_ok=True)
    bomb, big, trunc, directory = (folder / n for n in ("bomb.yaml", "big.yaml", "truncated.yaml", "dir.yaml"))
    bomb.write_text(billion_laughs(parent, key))
    big.write_text(f"{parent}:\n  {key}: 1\n# " + "x" * (2 * 2**20) + "\n")
    trunc.write_text(f"{parent}:\n  {key}: 1\n  other: [1, 2")
    directory.mkdir(exist_ok=True)
    return {"billion-laughs": (bomb, "YAML aliases (*a) are not allowed"),
            "2MB": (big, "at most 1048576"),
            "directory": (directory, "is a directory"),
            "truncated": (trunc, "not valid YAML at line 3")}


class Bomb(Exception):
    """The guarded code ran too long."""


@contextmanager
def bounded(seconds: float = 10.0, megabytes: float = 100.0) -> Iterator[None]:
    """Fail (instead of eating the machine) when the block runs over ``seconds`` or allocates more than
    ``megabytes`` at its peak (Python allocations, tracemalloc)."""
    def alarm(*_):
        raise Bomb(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    tracemalloc.start()
    t0 = time.monotonic()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < megabytes * 2**20, f"peak {peak / 2**20:.0f} MB"
    assert time.monotonic() - t0 < seconds
