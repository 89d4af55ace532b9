"""Per-cycle runtime telemetry: one CSV row per control cycle (readable by pandas, numpy, the plots).

Columns (``COLUMNS``): cycle index; deadline and wake-up time (monotonic, s); period since the last
cycle and lateness after the deadline (s); state age (s, now - sender timestamp; empty when no
state yet) and its sequence number; failsafe flag and reason; the four actions in [-1, 1]; the
command sent (mode, thrust N, body rates rad/s); compute time of the cycle (s).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

COLUMNS = ("cycle", "deadline_s", "wake_s", "period_s", "late_s", "state_age_s", "state_seq", "failsafe",
           "reason", "a0", "a1", "a2", "a3", "mode", "thrust_n", "rate_x", "rate_y", "rate_z", "compute_s")
"""Telemetry CSV columns, in order."""


class TelemetryWriter:
    """Appends rows to ``path`` (created with its header); flushes every ``flush_every`` rows."""

    def __init__(self, path: Path, flush_every: int = 50) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(COLUMNS)
        self._flush_every = flush_every
        self._n = 0

    def write(self, row: dict) -> None:
        self._csv.writerow(["" if row.get(c) is None else row[c] for c in COLUMNS])
        self._n += 1
        if self._n % self._flush_every == 0:
            self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def read_telemetry(path: Path) -> dict[str, np.ndarray]:
    """Telemetry CSV -> column name -> array (float, NaN for empty cells; ``reason`` as strings)."""
    with Path(path).open(newline="") as f:
        rows = list(csv.DictReader(f))
    out: dict[str, np.ndarray] = {}
    for c in COLUMNS:
        vals = [r[c] for r in rows]
        if c == "reason":
            out[c] = np.array(vals, dtype=object)
        else:
            out[c] = np.array([float(v) if v != "" else np.nan for v in vals], dtype=float)
    return out


def percentiles(x: np.ndarray, qs: tuple[float, ...] = (50, 99)) -> dict[str, float]:
    """{'p50': ..., 'p99': ..., 'max': ...} of the finite values of ``x``."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {**{f"p{q:g}": float("nan") for q in qs}, "max": float("nan"), "n": 0}
    return {**{f"p{q:g}": float(np.percentile(x, q)) for q in qs}, "max": float(x.max()), "n": int(x.size)}
