"""Bar plot of the release-height comparison (successful hits per episode, mean ± std)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jugglerl.evaluation.compare import HeightsComparison

COLORS = {"policy": "#1f4e9c", "mbpp": "#e8731a"}


def plot_heights(cmp: HeightsComparison, path: Path | str, dpi: int = 120) -> Path:
    """Grouped bars (one group per release height, one bar per controller) with std error bars
    (clipped at 0 below)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(8.0, 4.2), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    names = list(cmp.cells)
    x = np.arange(len(cmp.heights))
    width = 0.8 / max(len(names), 1)
    for j, name in enumerate(names):
        mean = [r.mean_successful_hits for r in cmp.cells[name]]
        std = [r.std_successful_hits for r in cmp.cells[name]]
        label = "RL policy" if name == "policy" else ("MBPP" if name == "mbpp" else name)
        lower = [min(m, s) for m, s in zip(mean, std, strict=True)]  # hits cannot go below 0
        ax.bar(x + (j - (len(names) - 1) / 2) * width, mean, width, yerr=[lower, std], capsize=3,
               color=COLORS.get(name), label=label)
    if cmp.cells:
        limit = next(iter(cmp.cells.values()))[0].cycle_limited_max_hits
        ax.axhline(limit, color="grey", ls="--", lw=1, label=f"cycle limit ({limit:.0f})")
    ax.set_xticks(x, [f"{h:g}" for h in cmp.heights])
    ax.set_xlabel("ball release height [m]")
    ax.set_ylabel(f"successful hits per {cmp.seconds:g} s episode")
    ax.set_title(f"RL vs MBPP across release heights ({cmp.preset}, {cmp.episodes} episodes per bar)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    return path
