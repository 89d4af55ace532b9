"""Learning curves from training runs: successful hits per episode vs env-steps and vs wall-clock minutes.

Each run folder written by ``jugglerl train`` holds ``curve.csv`` with the columns
``iteration, env_steps, wall_s, env_steps_per_s, mean_successful_hits, smoothed_successful_hits,
action_std`` (one row per PPO iteration). :func:`plot_curves` draws one thin line per run (seed)
and the mean across runs in bold (runs are interpolated onto a common axis over the range they all
cover).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REQUIRED = ("env_steps", "wall_s", "mean_successful_hits")
COLUMNS = ("smoothed_successful_hits", "mean_successful_hits")


@dataclass
class Curve:
    """One run's learning curve; all arrays (K,) for K logged iterations."""

    name: str
    env_steps: np.ndarray
    minutes: np.ndarray
    hits: np.ndarray
    """Successful hits per (training) episode; nan before the first episode ended."""


def _float(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _as_one_run(rows: list[dict]) -> list[dict]:
    """A resumed run's rows as one run. Current runs continue iteration, env steps and wall time
    across a resume; curves written before that repeat the iterations logged after the last
    checkpoint and restart ``wall_s`` at 0: the later segment replaces the repeated rows and its
    wall time is shifted to continue from the row it resumed after."""
    out: list[dict] = []
    offset, prev_it, prev_wall = 0.0, -math.inf, -math.inf
    for r in rows:
        it, wall = _float(r.get("iteration")), _float(r["wall_s"])
        if it <= prev_it or wall < prev_wall:  # a new segment (a resume): drop the rows it repeats
            out = [o for o in out if _float(o.get("iteration")) < it]
            kept = _float(out[-1]["wall_s"]) if out else 0.0
            offset = kept if wall < kept else 0.0
        prev_it, prev_wall = it, wall
        out.append({**r, "wall_s": str(wall + offset)} if offset else r)
    return out


def read_curve(run_dir: Path | str, column: str = "smoothed_successful_hits") -> Curve:
    """Read ``run_dir/curve.csv`` (or a CSV path). Raises FileNotFoundError / ValueError clearly."""
    if column not in COLUMNS:
        raise ValueError(f"column must be one of {', '.join(COLUMNS)} (got {column!r})")
    path = Path(run_dir)
    csv_path = path if path.suffix == ".csv" else path / "curve.csv"
    if not csv_path.exists():
        raise FileNotFoundError(f"no learning curve at {csv_path} (is {path} a jugglerl train run folder?)")
    with csv_path.open(newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in (*REQUIRED, column) if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{csv_path} lacks column(s) {', '.join(missing)}")
        rows = list(reader)
    if not rows:
        raise ValueError(f"{csv_path} has no rows yet")
    rows = _as_one_run(rows)
    steps = np.array([_float(r["env_steps"]) for r in rows])
    wall = np.array([_float(r["wall_s"]) for r in rows])
    hits = np.array([_float(r[column]) for r in rows])
    name = csv_path.parent.name if csv_path.name == "curve.csv" else csv_path.stem
    return Curve(name=name, env_steps=steps, minutes=wall / 60.0, hits=hits)


def mean_curve(xs: list[np.ndarray], ys: list[np.ndarray], points: int = 200
               ) -> tuple[np.ndarray, np.ndarray]:
    """Mean of several (x, y) curves on a common grid over the x range all of them cover.

    xs, ys: lists of (K_i,) arrays (x increasing). NaN y values are skipped per curve.
    Returns (grid (P,), mean (P,)); empty arrays if the curves share no range.
    """
    clean = []
    for x, y in zip(xs, ys, strict=True):
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.sum() >= 2:
            clean.append((x[ok], y[ok]))
    if not clean:
        return np.zeros(0), np.zeros(0)
    lo = max(x[0] for x, _ in clean)
    hi = min(x[-1] for x, _ in clean)
    if not hi > lo:
        return np.zeros(0), np.zeros(0)
    grid = np.linspace(lo, hi, points)
    return grid, np.mean([np.interp(grid, x, y) for x, y in clean], axis=0)


def plot_curves(run_dirs: list[Path | str], out: Path | str, column: str = "smoothed_successful_hits",
                title: str | None = None, dpi: int = 120) -> Path:
    """Two-panel PNG (hits vs env-steps, hits vs minutes) of the runs' learning curves; returns ``out``."""
    if not run_dirs:
        raise ValueError("give at least one run folder")
    curves = [read_curve(d, column) for d in run_dirs]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # here: the CLI imports COLUMNS for --help
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 4.2), dpi=dpi)
    FigureCanvasAgg(fig)
    ax_steps, ax_min = fig.subplots(1, 2, sharey=True)
    colors = [f"C{i % 10}" for i in range(len(curves))]
    for c, color in zip(curves, colors, strict=True):
        ax_steps.plot(c.env_steps / 1e6, c.hits, color=color, lw=1.0, alpha=0.7, label=c.name)
        ax_min.plot(c.minutes, c.hits, color=color, lw=1.0, alpha=0.7, label=c.name)
    if len(curves) > 1:
        for ax, key in ((ax_steps, "env_steps"), (ax_min, "minutes")):
            xs = [getattr(c, key) / (1e6 if key == "env_steps" else 1.0) for c in curves]
            grid, mean = mean_curve(xs, [c.hits for c in curves])
            if len(grid):
                ax.plot(grid, mean, color="black", lw=2.6, label=f"mean of {len(curves)} runs")
    label = "successful hits / episode" + (" (smoothed)" if column.startswith("smoothed") else "")
    ax_steps.set(xlabel="env steps [M]", ylabel=label)
    ax_min.set(xlabel="wall-clock [min]")
    for ax in (ax_steps, ax_min):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(left=0)
    ax_min.legend(fontsize=8, loc="lower right")
    fig.suptitle(title or "Learning curve (training episodes, stochastic policy)", fontsize=11)
    fig.tight_layout()
    fig.savefig(out)
    return out
