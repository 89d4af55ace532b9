"""The SysID log format: one CSV table of time-stamped mocap and throttle samples.

Columns (header row required; any order; extra columns are kept and ignored by the tools):

=============================================  ====  ====================================================
column                                         unit  meaning
=============================================  ====  ====================================================
``t``                                          s     sample time, strictly increasing
``quad_x, quad_y, quad_z``                     m     drone CoG position (mocap rigid body), world, z up
``quad_qw, quad_qx, quad_qy, quad_qz``         --    drone attitude, unit quaternion body -> world
``ball_x, ball_y, ball_z``                     m     ball centre (mocap marker), world
``throttle``                                   --    collective thrust command, 0..1 of 4 f_max (holds
                                                     from its row until the next throttle value)
=============================================  ====  ====================================================

An empty cell (or ``nan``) is a missing sample: a mocap dropout, or a row that belongs to another
stream (e.g. a command-only row). Lines starting with ``#`` are comments (metadata). Each tool needs a
subset of the columns (see :data:`REQUIRED`); a missing one is a ``ValueError`` saying what it is for.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

QUAD_POS = ("quad_x", "quad_y", "quad_z")
"""Drone position columns, m."""
QUAD_QUAT = ("quad_qw", "quad_qx", "quad_qy", "quad_qz")
"""Drone attitude quaternion columns (w, x, y, z), body -> world."""
BALL_POS = ("ball_x", "ball_y", "ball_z")
"""Ball centre columns, m."""
THROTTLE = "throttle"
"""Collective thrust command column, fraction of 4 f_max."""
COLUMNS = ("t", *QUAD_POS, *QUAD_QUAT, *BALL_POS, THROTTLE)
"""Every documented column, in the order :func:`write_log` uses."""

REQUIRED: dict[str, tuple[tuple[str, ...], str]] = {
    "thrust": (("t", THROTTLE, "quad_z", *QUAD_QUAT), "hover throttle, drone height and attitude"),
    "restitution": (("t", *BALL_POS, *QUAD_POS, *QUAD_QUAT), "ball marker track and the racket (drone) pose"),
    "drag": (("t", *BALL_POS), "ball marker track"),
}
"""Tool -> (columns it needs, what they are for)."""


@dataclass(frozen=True)
class Log:
    """A parsed log: time and named columns, NaN where a sample is missing."""

    t: np.ndarray
    """(T,) sample times, s, strictly increasing."""
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    """Column name -> (T,) float64 values (NaN = missing)."""
    source: str = "<memory>"
    """Where the log came from (file path), for error messages."""
    comments: tuple[str, ...] = ()
    """Comment lines of the file (without the leading '#')."""

    def __len__(self) -> int:
        return len(self.t)

    def get(self, *names: str) -> np.ndarray:
        """(T, len(names)) array of the named columns."""
        return np.stack([self.columns[n] for n in names], axis=1)

    def require(self, tool: str) -> None:
        """Raise ValueError naming the missing columns (and their purpose) that ``tool`` needs."""
        needed, purpose = REQUIRED[tool]
        missing = [c for c in needed if c != "t" and c not in self.columns]
        if missing:
            raise ValueError(f"log {self.source} lacks column(s) {', '.join(missing)} needed by sysid {tool} "
                             f"({purpose}); found: {', '.join(sorted(self.columns)) or 'none'}")
        empty = [c for c in needed if c != "t" and not np.isfinite(self.columns[c]).any()]
        if empty:
            raise ValueError(f"log {self.source}: column(s) {', '.join(empty)} needed by sysid {tool} hold no "
                             "samples (all cells empty)")

    def valid(self, *names: str) -> np.ndarray:
        """(T,) bool: rows where every named column has a sample."""
        return np.all(np.isfinite(self.get(*names)), axis=1)


def _validate_time(t: np.ndarray, source: str) -> None:
    if t.size == 0:
        raise ValueError(f"log {source} has no data rows")
    bad = ~np.isfinite(t)
    if bad.any():
        raise ValueError(f"log {source}: column t has a missing or non-numeric time at data row "
                         f"{int(bad.argmax()) + 1}")
    step = np.diff(t)
    if (step <= 0).any():
        i = int((step <= 0).argmax())
        raise ValueError(f"log {source}: time is not strictly increasing at data row {i + 2} "
                         f"(t = {float(t[i + 1]):g} after {float(t[i]):g})")


def make_log(t: np.ndarray, columns: dict[str, np.ndarray], source: str = "<memory>",
             comments: tuple[str, ...] = ()) -> Log:
    """Build and validate a :class:`Log` from arrays (time checks as for files)."""
    t = np.asarray(t, dtype=np.float64)
    _validate_time(t, source)
    cols = {}
    for name, col in columns.items():
        col = np.asarray(col, dtype=np.float64)
        if col.shape != t.shape:
            raise ValueError(f"log {source}: column {name} has {col.shape} values, t has {t.shape}")
        cols[name] = col
    return Log(t, cols, source, tuple(comments))


def read_log(path: str | Path) -> Log:
    """Parse a CSV log (see the module docstring). FileNotFoundError / ValueError with the row at fault."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"log {path} not found")
    comments: list[str] = []
    rows: list[list[str]] = []
    header: list[str] | None = None
    with path.open(newline="") as f:
        for line_no, row in enumerate(csv.reader(f), start=1):
            if not row or (len(row) == 1 and not row[0].strip()):
                continue
            if row[0].lstrip().startswith("#"):
                comments.append(",".join(row).lstrip()[1:].strip())
                continue
            if header is None:
                header = [h.strip() for h in row]
                if "t" not in header:
                    raise ValueError(f"log {path}: the header (line {line_no}) has no time column 't' "
                                     f"(found: {', '.join(header)})")
                dup = sorted({h for h in header if header.count(h) > 1})
                if dup:
                    raise ValueError(f"log {path}: duplicate column(s) {', '.join(dup)} in the header")
                continue
            if len(row) != len(header):
                raise ValueError(f"log {path}: line {line_no} has {len(row)} cells, the header has {len(header)}")
            rows.append(row)
    if header is None:
        raise ValueError(f"log {path} has no header row")
    data = np.full((len(rows), len(header)), np.nan)
    for i, row in enumerate(rows):
        for j, cell in enumerate(row):
            cell = cell.strip()
            if cell:
                try:
                    data[i, j] = float(cell)
                except ValueError:
                    raise ValueError(f"log {path}: column {header[j]} has a non-numeric value {cell!r} "
                                     f"in data row {i + 1}") from None
    cols = {h: data[:, j] for j, h in enumerate(header)}
    t = cols.pop("t")
    return make_log(t, cols, str(path), tuple(comments))


def concat_logs(logs: list[Log], gap_s: float = 1.0) -> Log:
    """One log from several: each is shifted to start ``gap_s`` after the previous one ends (so the
    tools see separate segments); columns are the union, NaN where a log lacks one."""
    if not logs:
        raise ValueError("no logs given")
    if len(logs) == 1:
        return logs[0]
    names = sorted(set().union(*(lg.columns for lg in logs)))
    times, cols = [], {n: [] for n in names}
    offset = 0.0
    for lg in logs:
        shift = offset - lg.t[0]
        times.append(lg.t + shift)
        for n in names:
            cols[n].append(lg.columns.get(n, np.full(len(lg), np.nan)))
        offset = lg.t[-1] + shift + gap_s
    return make_log(np.concatenate(times), {n: np.concatenate(v) for n, v in cols.items()},
                    " + ".join(lg.source for lg in logs), tuple(c for lg in logs for c in lg.comments))


def _cell(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.6f}"


def write_log(path: str | Path, log: Log) -> Path:
    """Write ``log`` as CSV: documented columns first (in :data:`COLUMNS` order), then any others."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = [c for c in COLUMNS[1:] if c in log.columns] + sorted(set(log.columns) - set(COLUMNS))
    with path.open("w", newline="") as f:
        for line in log.comments:
            f.write(f"# {line}\n")
        w = csv.writer(f)
        w.writerow(["t", *names])
        cols = [log.columns[n] for n in names]
        for i, t in enumerate(log.t):
            w.writerow([f"{t:.6f}", *(_cell(c[i]) for c in cols)])
    return path
