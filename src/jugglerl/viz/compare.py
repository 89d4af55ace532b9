"""Bar plot of a controller sweep (release height or restitution): successful hits, mean ± std."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jugglerl.evaluation.compare import VARIABLES, Comparison

COLORS = {"policy": "#1f4e9c", "mbpp": "#e8731a"}


def plot_heights(cmp: Comparison, path: Path | str, dpi: int = 120) -> Path:
    """Grouped bars (one group per swept value, one bar per controller) with std error bars (clipped at
    0 below)."""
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
    floor = cmp.limits.get("restitution_floor")
    values = list(cmp.values)
    if isinstance(floor, float) and values == sorted(values) and values[0] <= floor <= values[-1]:
        at = float(np.interp(floor, values, x))  # between the bars of the neighbouring values
        ax.axvline(at, color="#a01010", ls=":", lw=1.5, label=f"steady juggling impossible below e = {floor:.2f}")
    label, unit = VARIABLES.get(cmp.variable, (cmp.variable, ""))
    ax.set_xticks(x, [f"{h:g}" for h in cmp.values])
    ax.set_xlabel((f"ball {label}" if cmp.variable == "release_height" else label) + (f" [{unit}]" if unit else ""))
    ax.set_ylabel(f"successful hits per {cmp.seconds:g} s episode")
    fixed = "".join(f", {k.replace('_', ' ')} {v:g}" for k, v in cmp.fixed.items())
    ax.set_title(f"RL vs MBPP across {label.split(' (')[0]}s ({cmp.preset}{fixed}, {cmp.episodes} episodes per bar)",
                 fontsize=10)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    return path
