"""The results table of a sweep: one row per grid row, mean ± std over its seeds, the paper's number beside.

JSON (``OUT/NAME.json``)::

    {"grid": NAME, "experiment": "real-world", "setting": "fixed",
     "columns": ["row", "seeds", "sim hits", "sim survival", "twin hits", "paper"],
     "rows": [{"row": "w/o r_smooth", "seeds": [0, 1, 2], "done": 3, "failed": 0,
               "sim_hits": {"mean": .., "std": .., "values": [..]}, "sim_survival": {..},
               "twin_hits": {..}, "paper": 21.3, "paper_std": 19.6}]}

``sim hits``: ``jugglerl eval``'s mean successful hits per episode; ``sim survival``: its survival rate;
``twin hits``: the experiment setting's mean successful hits per trial. std is the sample std (ddof 1)
over the seeds that finished (0 with one). Nothing in it depends on where or when a cell ran.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence

from jugglerl.sweep.cells import CellPlan
from jugglerl.sweep.grid import GridSpec, rows

COLUMNS = ("row", "seeds", "sim hits", "sim survival", "twin hits", "paper")
"""Columns of the Markdown table."""


def _stat(values: list[float]) -> dict | None:
    if not values:
        return None
    std = statistics.stdev(values) if len(values) > 1 else 0.0
    return {"mean": statistics.fmean(values), "std": std, "values": values}


def results_table(grid: GridSpec, plans: Sequence[CellPlan], results: Mapping[str, dict]) -> dict:
    """Aggregate the cells' results per row (rows in grid order; cells without a result are left out)."""
    setting = grid.experiment.setting
    order: dict[str, list[CellPlan]] = {}
    for p in plans:
        order.setdefault(p.row, []).append(p)
    papers = {r.name: (r.paper, r.paper_std) for r in rows(grid)}
    out_rows = []
    for name, cells in order.items():
        done = [results[p.key] for p in cells if p.key in results and "error" not in results[p.key]]
        failed = sum(1 for p in cells if p.key in results and "error" in results[p.key])
        out_rows.append({
            "row": name, "seeds": [p.seed for p in cells], "done": len(done), "failed": failed,
            "sim_hits": _stat([float(r["eval"]["mean_successful_hits"]) for r in done]),
            "sim_survival": _stat([float(r["eval"]["survival_rate"]) for r in done]),
            "twin_hits": _stat([float(r["experiment"][setting]["mean"]) for r in done
                                if setting in r.get("experiment", {})]),
            "paper": papers.get(name, (None, None))[0], "paper_std": papers.get(name, (None, None))[1]})
    return {"grid": grid.name, "experiment": grid.experiment.name, "setting": setting, "columns": list(COLUMNS),
            "rows": out_rows}


def _fmt(stat: dict | None, digits: int = 1, scale: float = 1.0) -> str:
    if stat is None:
        return "–"
    mean, std = stat["mean"] * scale, stat["std"] * scale
    if math.isnan(mean):
        return "nan"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def paper_text(paper: float | str | None, std: float | None = None) -> str:
    """The paper's number as the tables print it: '311 ± 86.7', 'fail', '' for none."""
    if paper is None:
        return ""
    if not isinstance(paper, (int, float)):
        return str(paper)
    return f"{paper:g}" + ("" if std is None else f" ± {std:g}")


def markdown(table: dict) -> str:
    """The table as Markdown (survival in %)."""
    head = list(table["columns"])
    head[COLUMNS.index("twin hits")] = f"twin hits ({table['experiment']}, {table['setting']})"
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table["rows"]:
        n = len(r["seeds"])
        seeds = f"{r['done']}/{n}" + (f" ({r['failed']} failed)" if r["failed"] else "")
        paper = paper_text(r["paper"], r.get("paper_std"))
        cells = [r["row"], seeds, _fmt(r["sim_hits"]), _fmt(r["sim_survival"], 0, 100.0) + (" %" * bool(r["done"])),
                 _fmt(r["twin_hits"]), paper]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
