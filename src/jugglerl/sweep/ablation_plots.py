"""Figures of ``jugglerl experiment ablations`` (matplotlib Agg, no display needed), drawn from the results
document alone (:mod:`jugglerl.sweep.ablations`).

* :func:`plot_curves`: a panel per row, mean successful hits per training episode vs PPO iteration, one
  line per seed (each cell's ``curve.csv``).
* :func:`plot_trials`: per row, the successful hits of every twin trial (dots, one colour per seed), our
  mean over seeds (bar) and the paper's real-world mean (diamond; 'fail' drawn as a cross at 0).
"""

from __future__ import annotations

import math
from pathlib import Path

SEED_COLOURS = ("#1f4e9c", "#e8731a", "#2a9d4b", "#b23a48", "#6a4c93", "#3a8ea8")
PAPER_C = "#555555"


def _fig(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def _colour(doc: dict, seed: int) -> str:
    seeds = list(doc.get("seeds") or [])
    k = seeds.index(seed) if seed in seeds else 0
    return SEED_COLOURS[k % len(SEED_COLOURS)]


def plot_curves(doc: dict, path: Path) -> Path:
    """Learning curves, a panel per row (rows: ``doc['rows']``), a line per seed."""
    rows = doc["rows"]
    ncols = min(5, max(1, len(rows)))
    nrows = math.ceil(len(rows) / ncols)
    fig = _fig(2.6 * ncols + 0.6, 2.2 * nrows + 0.6)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    for k, row in enumerate(rows):
        ax = axes[k // ncols][k % ncols]
        drawn = False
        for cell in row.get("cells", []):
            c = cell.get("curve") or {}
            pts = [(i, h) for i, h in zip(c.get("iteration", []), c.get("hits", []), strict=False) if h is not None]
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], color=_colour(doc, cell["seed"]), lw=1.0,
                        label=f"seed {cell['seed']}")
                drawn = True
        if not drawn:
            ax.text(0.5, 0.5, "no curve", ha="center", va="center", transform=ax.transAxes, color=PAPER_C)
        ax.set_title(row["row"], fontsize=9)
        ax.grid(alpha=0.3)
        if k % ncols == 0:
            ax.set_ylabel("hits / episode", fontsize=8)
        if k + ncols >= len(rows):  # the lowest panel of its column
            ax.xaxis.set_tick_params(labelbottom=True)
            ax.set_xlabel("PPO iteration", fontsize=8)
        if drawn and k == 0:
            ax.legend(fontsize=7, loc="upper left")
    for k in range(len(rows), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    fig.suptitle("Ablations: mean successful hits per training episode", fontsize=10)
    return _save(fig, path)


def plot_trials(doc: dict, path: Path) -> Path:
    """Every twin trial's hits per row (dots by seed), our mean (bar), the paper's mean (diamond)."""
    rows = doc["rows"]
    fig = _fig(max(7.0, 3.2 + 0.95 * len(rows)), 4.4)
    ax = fig.subplots()
    labelled: set[str] = set()

    def once(name: str) -> str | None:
        if name in labelled:
            return None
        labelled.add(name)
        return name

    for k, row in enumerate(rows):
        cells = row.get("cells", [])
        n = max(1, len(cells))
        for j, cell in enumerate(cells):
            hits = cell.get("trials", [])
            x = k - 0.25 + 0.5 * (j + 0.5) / n
            ax.scatter([x] * len(hits), hits, s=12, color=_colour(doc, cell["seed"]), zorder=3,
                       label=once(f"seed {cell['seed']}"))
        stat = row.get("twin_hits")
        if stat and stat.get("mean") is not None and math.isfinite(stat["mean"]):
            ax.bar(k, stat["mean"], 0.6, color="#1f4e9c", alpha=0.22, label=once("ours: mean over seeds"))
        paper = row.get("paper")
        if isinstance(paper, (int, float)):
            ax.scatter([k + 0.36], [paper], marker="D", s=30, color=PAPER_C, zorder=4,
                       label=once("paper (real world)"))
            if row.get("paper_std") is not None:
                ax.errorbar([k + 0.36], [paper], yerr=[[min(row["paper_std"], paper)], [row["paper_std"]]],
                            color=PAPER_C, lw=0.8, capsize=2, zorder=4)
        elif isinstance(paper, str):
            ax.scatter([k + 0.36], [0], marker="x", s=40, color=PAPER_C, zorder=4, label=once("paper: fail"))
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=-0.3)
    ax.set_xticks(range(len(rows)), [r["row"] for r in rows], rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("successful hits until failure (symlog)")
    ax.set_title(f"Ablations in the twin: jugglerl experiment {doc['experiment']}, {doc['setting']} release",
                 fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(fig, path)


def write_figures(doc: dict, out: Path) -> list[Path]:
    """Both figures into ``out`` (ablations_curves.png, ablations_trials.png)."""
    return [plot_curves(doc, out / "ablations_curves.png"), plot_trials(doc, out / "ablations_trials.png")]
