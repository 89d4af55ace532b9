"""Progress reporting that behaves on a terminal and in a log file.

On a terminal (stderr is a TTY) this is a tqdm bar. Anywhere else (CI, ``2> log``, nohup) a bar's
carriage-return redraws turn into megabytes of noise, so the same calls print one plain line at most
every ``interval_s`` seconds instead (and a last line on ``close``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TextIO

LINE_INTERVAL_S = 10.0
"""Seconds between two progress lines when stderr is not a terminal."""


class LineProgress:
    """tqdm's ``update``/``set_postfix``/``close``/iteration, printed as a plain line every ``interval_s``."""

    def __init__(self, iterable: Iterable | None = None, total: int | None = None, desc: str = "",
                 unit: str = "it", file: TextIO | None = None, interval_s: float = LINE_INTERVAL_S) -> None:
        self.iterable, self.desc, self.unit = iterable, desc, unit
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total, self.n, self.postfix = total, 0, ""
        self.file = file if file is not None else sys.stderr
        self.interval_s = interval_s
        self.t0 = self.last = time.monotonic()
        self.closed = False

    def __iter__(self) -> Iterator:
        for item in self.iterable or ():
            yield item
            self.update(1)
        self.close()

    def set_postfix(self, **kw: object) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in kw.items())

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self.last >= self.interval_s:
            self.last = now
            self._line()

    def _line(self) -> None:
        done = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        extra = f", {self.postfix}" if self.postfix else ""
        print(f"{self.desc}: {done} {self.unit} ({time.monotonic() - self.t0:.0f} s{extra})", file=self.file,
              flush=True)

    def close(self) -> None:
        if not self.closed and self.n and time.monotonic() - self.t0 >= self.interval_s:
            self._line()
        self.closed = True


class _Silent(LineProgress):
    def update(self, n: int = 1) -> None:
        self.n += n

    def close(self) -> None:
        self.closed = True


def progress(iterable: Iterable | None = None, total: int | None = None, desc: str = "", unit: str = "it",
             enabled: bool = True, file: TextIO | None = None, leave: bool = True):
    """A progress reporter: nothing when not ``enabled``; a tqdm bar when ``file`` (default stderr) is a
    terminal; else a :class:`LineProgress`. Wraps ``iterable`` when given (iterate over the result)."""
    stream = file if file is not None else sys.stderr
    if not enabled:
        return _Silent(iterable, total, desc, unit, stream)
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty():
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, unit=unit, file=stream, leave=leave, dynamic_ncols=True)
    return LineProgress(iterable, total, desc, unit, stream)
