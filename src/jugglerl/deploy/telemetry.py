"""Per-cycle runtime telemetry: one CSV row per control cycle (readable by pandas, numpy, the plots).

Columns (``COLUMNS``): cycle index; deadline and wake-up time (monotonic, s); period since the last
cycle and lateness after the deadline (s); state age (s, now - arrival time on the receiver's
clock; empty when no state yet), link delay (s, arrival - sender timestamp: latency plus the clock
offset between the hosts) and its sequence number; failsafe flag and reason; the four actions in [-1, 1]; the
command sent (mode, thrust N, body rates rad/s); compute time of the cycle (s); the fail-safe trigger the
runtime is latched on (``deploy.safety``; empty while the policy flies) and its phase (hold, land, landed).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

COLUMNS = ("cycle", "deadline_s", "wake_s", "period_s", "late_s", "state_age_s", "link_delay_s", "state_seq",
           "failsafe", "reason", "a0", "a1", "a2", "a3", "mode", "thrust_n", "rate_x", "rate_y", "rate_z", "compute_s",
           "safety", "safety_phase")
"""Telemetry CSV columns, in order."""
TEXT_COLUMNS = ("reason", "safety", "safety_phase")
"""Columns read back as strings."""
OPTIONAL_COLUMNS = ("safety", "safety_phase")
"""Columns a CSV written before the fail-safe existed lacks (read back as empty strings)."""


class TelemetryWriter:
    """Appends rows to ``path`` (created with its header); flushes every ``flush_every`` rows."""

    def __init__(self, path: Path, flush_every: int = 50) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"telemetry path {self.path} is a directory; give a CSV file name")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("w", newline="")
        except OSError as exc:
            raise ValueError(f"telemetry path {self.path}: {exc.strerror or exc}") from None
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
    """Telemetry CSV -> column name -> array (float, NaN for empty cells; ``TEXT_COLUMNS`` as strings); ValueError if
    ``path`` is not a telemetry CSV (missing columns, non-numbers, not UTF-8 text)."""
    try:
        with Path(path).open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            have = reader.fieldnames or ()
            missing = [c for c in COLUMNS if c not in have and c not in OPTIONAL_COLUMNS]
            if missing:
                raise ValueError(f"no column {missing[0]!r}")
            rows = list(reader)
        out: dict[str, np.ndarray] = {}
        for c in COLUMNS:
            vals = [r.get(c) or "" for r in rows]
            if c in TEXT_COLUMNS:
                out[c] = np.array(vals, dtype=object)
            else:
                out[c] = np.array([float(v) if v not in ("", None) else np.nan for v in vals], dtype=float)
    except (UnicodeDecodeError, csv.Error, TypeError) as exc:
        raise ValueError(f"{path}: not a telemetry CSV ({type(exc).__name__})") from None
    except ValueError as exc:
        raise ValueError(f"{path}: not a telemetry CSV ({exc})") from None
    return out


def percentiles(x: np.ndarray, qs: tuple[float, ...] = (50, 99)) -> dict[str, float]:
    """{'p50': ..., 'p99': ..., 'max': ...} of the finite values of ``x``."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {**{f"p{q:g}": float("nan") for q in qs}, "max": float("nan"), "n": 0}
    return {**{f"p{q:g}": float(np.percentile(x, q)) for q in qs}, "max": float(x.max()), "n": int(x.size)}


def plot_telemetry(path: Path, out: Path, nominal_period: float = 0.02) -> Path:
    """Four panels from a telemetry CSV: period deviation and lateness, state age with the failsafe
    cycles marked, the actions, and the command (thrust, body rates). Writes a PNG to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = read_telemetry(path)
    if t["wake_s"].size == 0:
        raise ValueError(f"{path}: telemetry CSV has no rows")
    time_s = t["wake_s"] - t["wake_s"][0]
    fig, ax = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(time_s, (t["period_s"] - nominal_period) * 1e3, lw=0.8, label="period - nominal")
    ax[0].plot(time_s, t["late_s"] * 1e3, lw=0.8, label="lateness")
    ax[0].set_ylabel("ms")
    ax[0].legend(fontsize=8, loc="upper right")
    ax[1].plot(time_s, t["state_age_s"] * 1e3, lw=0.8, color="C2", label="state age")
    fs = t["failsafe"] > 0
    if fs.any():
        ax[1].plot(time_s[fs], np.zeros(fs.sum()), "|", color="C3", ms=8, label="failsafe")
    ax[1].set_ylabel("ms")
    ax[1].legend(fontsize=8, loc="upper right")
    for i in range(4):
        ax[2].plot(time_s, t[f"a{i}"], lw=0.8, label=f"a{i}")
    ax[2].set_ylabel("action")
    ax[2].legend(fontsize=8, ncol=4, loc="upper right")
    ax[3].plot(time_s, t["thrust_n"], lw=0.8, color="k", label="thrust (N)")
    for i, name in enumerate(("rate_x", "rate_y", "rate_z")):
        ax[3].plot(time_s, t[name], lw=0.8, color=f"C{i}", label=f"{name} (rad/s)")
    ax[3].legend(fontsize=8, ncol=4, loc="upper right")
    ax[3].set_xlabel("time (s)")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
