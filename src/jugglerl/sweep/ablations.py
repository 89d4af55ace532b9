"""``jugglerl experiment ablations``: the paper's ablation table (Sec. IV-F) from the shipped grid.

The shipped grid (``sweep/grids/ablations.yaml``) runs through the sweep library (:func:`run_sweep`: its
cache, local pool or Ray); :func:`ablation_results` turns the outcome into one self-contained results
document (it also holds every cell's per-trial hits and learning curve, so that :func:`markdown` and the
figures render from the JSON alone, e.g. a committed one, without the cache)::

    {"format": "jugglerl-ablations", "version": 1, "grid": "ablations", "quick": false,
     "experiment": "real-world", "setting": "fixed", "iterations": 840, "seeds": [21, 22, 23],
     "trials": 10, "rows": [
       {"row": "w/o r_smooth", "kind": "reward", "overrides": ["rewards.smooth=0"], "seeds": [21, 22, 23],
        "done": 3, "failed": 0, "paper": 21.3, "paper_std": 19.6,
        "twin_hits": {"mean": .., "std": .., "values": [..]},   # per seed: its mean over trials
        "sim_hits": {..}, "sim_survival": {..},
        "cells": [{"seed": 21, "trials": [hits, ...], "curve": {"iteration": [..], "hits": [..]}}]}],
     "ordering": {...}}                                            # :func:`ordering`, recomputed on render

A row's ``kind`` comes from its overrides: ``full`` (none), ``reward`` (only ``rewards.*`` items),
``dr`` (only ``dr.*`` items), ``twin`` (only twin fields), else ``other``. :func:`quick_grid` derives the
``--quick`` grid from the same file: the full recipe and its first reward ablation, one seed, a few
iterations, a tiny evaluation and twin experiment.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

from jugglerl.sweep.cells import read_curve_points
from jugglerl.sweep.grid import AxisValue, EvalSpec, ExperimentSpec, GridSpec, rows
from jugglerl.sweep.table import paper_text, results_table

FORMAT = "jugglerl-ablations"
"""``format`` of an ablations results document (a plain sweep table has none)."""
VERSION = 1
"""``version`` of the document's layout."""

FAIL_HITS = 1.0
"""A row 'fails' (the paper's 'fail': the policy does not juggle) when its mean successful hits per trial in
the twin are below this."""
COLLAPSE_FRACTION = 0.1
"""A row 'collapses' when its mean hits are below this fraction of the full recipe's."""

KINDS = ("full", "reward", "dr", "twin", "other")
"""Row kinds (see the module docstring)."""


def shipped_grid_path() -> Path:
    """The shipped ablation grid file."""
    return Path(str(resources.files("jugglerl") / "sweep" / "grids" / "ablations.yaml"))


@dataclass(frozen=True)
class QuickSpec:
    """The ``--quick`` grid's budgets (what it keeps of the shipped grid: its base, the two rows' overrides,
    the twin, the experiment's name and setting)."""

    iterations: int = 3
    """PPO iterations per cell."""
    envs: int = 64
    """Parallel envs of its training."""
    seeds: int = 1
    """The first this many seeds of the grid."""
    episodes: int = 2
    """Evaluation episodes."""
    seconds: float = 3.0
    """Evaluation episode length, s."""
    trials: int = 1
    """Twin trials per setting."""
    cap: float = 3.0
    """Twin trial cap, s of simulated flight."""


def value_kind(value: AxisValue) -> str:
    """A grid value's kind from its overrides (one of :data:`KINDS`)."""
    if value.set or (value.task and value.twin):
        return "other"
    if value.task:
        for prefix, kind in (("rewards.", "reward"), ("dr.", "dr")):
            if all(item.startswith(prefix) for item in value.task):
                return kind
        return "other"
    return "twin" if value.twin else "full"


def _values(grid: GridSpec) -> tuple[AxisValue, ...]:
    if len(grid.axes) != 1:
        raise ValueError(f"{grid.path}: an ablation grid has one axis (got {len(grid.axes)})")
    return grid.axes[0][1]


def quick_grid(grid: GridSpec, spec: QuickSpec = QuickSpec()) -> GridSpec:
    """The tiny grid of ``--quick``: ``grid``'s full-recipe row and its first reward ablation, the same
    overrides, with ``spec``'s budgets; ValueError if ``grid`` has no such rows."""
    values = _values(grid)
    full = next((v for v in values if value_kind(v) == "full"), None)
    reward = next((v for v in values if value_kind(v) == "reward"), None)
    if full is None or reward is None:
        raise ValueError(f"{grid.path}: --quick needs a row without overrides and a reward ablation row")
    base = replace(grid.base, iterations=spec.iterations, minutes=None, envs=spec.envs, cpus=None)
    return replace(grid, name=f"{grid.name}-quick", base=base, seeds=grid.seeds[:spec.seeds],
                   eval=EvalSpec(episodes=spec.episodes, seconds=spec.seconds, seed=grid.eval.seed),
                   experiment=ExperimentSpec(name=grid.experiment.name, trials=spec.trials, cap=spec.cap,
                                             seed=grid.experiment.seed, setting=grid.experiment.setting),
                   axes=((grid.axes[0][0], (full, reward)),))


def _twin_items(twin: object, prefix: str = "twin.") -> list[str]:
    """A value's twin override as 'twin.transport.kind=baseline' items (a file or preset: 'twin=NAME')."""
    if twin is None:
        return []
    if not isinstance(twin, dict):
        return [f"{prefix[:-1]}={twin}"]
    out = []
    for k, v in twin.items():
        out += _twin_items(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}={v}"]
    return out


def ablation_results(outcome, quick: bool = False) -> dict:
    """A :class:`jugglerl.sweep.runners.SweepOutcome` of an ablation grid -> the results document."""
    grid = outcome.grid
    table = results_table(grid, outcome.plans, outcome.results)
    values = {v.name: v for v in _values(grid)}
    setting = grid.experiment.setting
    out_rows = []
    for r, row in zip(table["rows"], rows(grid), strict=True):
        value = values[row.name]
        cells = []
        for plan in (p for p in outcome.plans if p.row == row.name):
            res = outcome.results.get(plan.key)
            if res is None or "error" in res:
                continue
            trials = res.get("experiment", {}).get(setting, {}).get("trials", [])
            cells.append({"seed": plan.seed, "trials": [int(h) for h in trials],
                          "curve": res.get("curve") or read_curve_points(Path(plan.run_folder))})
        overrides = [*value.task, *value.set, *_twin_items(value.twin)]
        out_rows.append({"row": r["row"], "kind": value_kind(value), "overrides": overrides, "seeds": r["seeds"],
                         "done": r["done"], "failed": r["failed"], "paper": r["paper"], "paper_std": r["paper_std"],
                         "twin_hits": r["twin_hits"], "sim_hits": r["sim_hits"], "sim_survival": r["sim_survival"],
                         "cells": cells})
    doc = {"format": FORMAT, "version": VERSION, "grid": grid.name, "quick": quick,
           "experiment": grid.experiment.name, "setting": setting, "iterations": grid.base.iterations,
           "seeds": list(grid.seeds), "trials": grid.experiment.trials, "rows": out_rows}
    doc["ordering"] = ordering(doc)
    return doc


def check_results(doc: object, where: str) -> dict:
    """``doc`` if it is an ablations results document, else ValueError naming ``where``."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        hint = " (a plain 'jugglerl sweep' table?)" if isinstance(doc, dict) and "rows" in doc else ""
        raise ValueError(f"{where}: not an ablations results file{hint}; make one with 'jugglerl experiment "
                         "ablations'")
    if doc.get("version") != VERSION:
        raise ValueError(f"{where}: results version {doc.get('version')!r}, this jugglerl reads {VERSION}")
    bad = [i for i, r in enumerate(doc.get("rows") or [None]) if not isinstance(r, dict) or "row" not in r]
    if not isinstance(doc.get("rows"), list) or bad:
        raise ValueError(f"{where}: 'rows' must be a list of rows, each with a 'row' name")
    return doc


# ---------------------------------------------------------------- ordering

def _mean(row: dict) -> float | None:
    s = row.get("twin_hits")
    return None if not s or s.get("mean") is None or not math.isfinite(s["mean"]) else float(s["mean"])


def _paper(row: dict) -> float | None:
    """The paper's number as hits ('fail': 0), None if it gives none."""
    p = row.get("paper")
    if isinstance(p, (int, float)):
        return float(p)
    return 0.0 if isinstance(p, str) and p.lower() == "fail" else None


def _ranks(xs: list[float]) -> list[float]:
    order = sorted(range(len(xs)), key=lambda i: xs[i])
    ranks = [0.0] * len(xs)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and xs[order[j + 1]] == xs[order[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def spearman(xs: list[float], ys: list[float]) -> float | None:
    """Spearman's rank correlation (average ranks for ties); None for fewer than 3 points or a constant."""
    if len(xs) < 3:
        return None
    rx, ry = _ranks(xs), _ranks(ys)
    if len(set(rx)) < 2 or len(set(ry)) < 2:
        return None
    return statistics.correlation(rx, ry)


def _names(rows_: list[dict]) -> str:
    return ", ".join(r["row"] for r in rows_) or "none"


def ordering(doc: dict) -> dict:
    """The paper's claims about its table, checked on our numbers and on the paper's: which rows fall below
    the full recipe, whether the reward rows the paper marks 'fail' fail (< FAIL_HITS), whether the DR
    rows collapse (< COLLAPSE_FRACTION of the full recipe), and the rank correlation of ours and the
    paper's. {"claims": [{"claim", "ours", "paper", "agrees"}], "spearman", "line"}."""
    rs = doc["rows"]
    full = next((r for r in rs if r.get("kind") == "full"), None)
    f_ours, f_paper = (_mean(full), _paper(full)) if full else (None, None)
    others = [r for r in rs if r is not full and _mean(r) is not None]
    claims = []
    if full is not None and f_ours is not None and others:
        below = [r for r in others if _mean(r) < f_ours]
        pb = [r for r in others if _paper(r) is not None and f_paper is not None and _paper(r) < f_paper]
        with_paper = [r for r in others if _paper(r) is not None]
        claims.append({"claim": "rows below the full recipe",
                       "ours": f"{len(below)}/{len(others)}" + (
                           f" (not: {_names([r for r in others if r not in below])})" if len(below) < len(others)
                           else ""),
                       "paper": f"{len(pb)}/{len(with_paper)}" if f_paper is not None else "n/a",
                       "agrees": [r["row"] for r in below] == [r["row"] for r in pb]})
    fails = [r for r in rs if r.get("kind") == "reward" and isinstance(r.get("paper"), str)
             and _mean(r) is not None]
    if fails:
        ours_fail = [r for r in fails if _mean(r) < FAIL_HITS]
        claims.append({"claim": f"the paper's failing reward rows ({_names(fails)}) fail (< {FAIL_HITS:g} hit)",
                       "ours": f"{len(ours_fail)}/{len(fails)}" + (f" ({_names(ours_fail)})" if ours_fail else ""),
                       "paper": f"{len(fails)}/{len(fails)}", "agrees": len(ours_fail) == len(fails)})
    drs = [r for r in rs if r.get("kind") == "dr" and _mean(r) is not None]
    if drs and f_ours:
        pct = COLLAPSE_FRACTION * 100
        ours_c = [r for r in drs if _mean(r) < COLLAPSE_FRACTION * f_ours]
        paper_c = [r for r in drs if f_paper and _paper(r) is not None and _paper(r) < COLLAPSE_FRACTION * f_paper]
        shares = ", ".join(f"{r['row']} {100 * _mean(r) / f_ours:.0f} %" for r in drs)
        claims.append({"claim": f"the DR rows collapse (< {pct:g} % of the full recipe's hits)",
                       "ours": f"{len(ours_c)}/{len(drs)} ({shares})",
                       "paper": f"{len(paper_c)}/{len(drs)}" if f_paper else "n/a",
                       "agrees": [r["row"] for r in ours_c] == [r["row"] for r in paper_c]})
    pairs = [(_mean(r), _paper(r)) for r in rs if _mean(r) is not None and _paper(r) is not None]
    rho = spearman([a for a, _ in pairs], [b for _, b in pairs])
    parts = [f"{c['claim']}: ours {c['ours']}, paper {c['paper']} ({'as' if c['agrees'] else 'unlike'} the paper)"
             for c in claims]
    if rho is not None:
        parts.append(f"rank correlation with the paper's numbers (Spearman, 'fail' = 0, {len(pairs)} rows): "
                     f"{rho:.2f}")
    line = "; ".join(parts) + "." if parts else "no finished rows to order yet."
    return {"claims": claims, "spearman": rho, "line": line[0].upper() + line[1:]}


# ---------------------------------------------------------------- the table

def _stat_text(stat: dict | None, digits: int = 1, scale: float = 1.0, unit: str = "") -> str:
    if not stat or stat.get("mean") is None or not math.isfinite(stat["mean"]):
        return "–"
    return f"{stat['mean'] * scale:.{digits}f} ± {stat['std'] * scale:.{digits}f}{unit}"


def table_rows(doc: dict) -> list[list[str]]:
    """The table's rows as text: row, what is off, seeds, twin hits (ours), paper, sim hits, sim survival."""
    out = []
    for r in doc["rows"]:
        n = len(r["seeds"])
        seeds = f"{r['done']}/{n}" + (f" ({r['failed']} failed)" if r["failed"] else "")
        ours = _stat_text(r["twin_hits"])
        m = _mean(r)
        if m is not None and m < FAIL_HITS:
            ours += " (fail)"
        off = ", ".join(f"`{o}`" for o in r.get("overrides", [])) or "nothing"
        out.append([r["row"], off, seeds, ours, paper_text(r["paper"], r.get("paper_std")) or "–",
                    _stat_text(r["sim_hits"]), _stat_text(r["sim_survival"], 0, 100.0, " %")])
    return out


COLUMNS = ("row", "turned off", "seeds", "twin hits (ours)", "paper (real world)", "sim hits", "sim survival")
"""Columns of the Markdown table."""


def markdown(doc: dict) -> str:
    """The ablation table, its ordering line and what the columns mean, as Markdown."""
    order = ordering(doc)
    seeds = ", ".join(map(str, doc["seeds"]))
    what = (f"the quick grid, {doc['iterations']} iterations, seed{'s' * (len(doc['seeds']) != 1)} {seeds} (a "
            "pipeline check, not a result)" if doc.get("quick") else
            f"the shipped grid, {doc['iterations']} iterations, seeds {seeds}")
    head = [f"# Ablations: {what}", "",
            "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines = head + ["| " + " | ".join(cells) + " |" for cells in table_rows(doc)]
    lines += ["", f"**Ordering (computed from the numbers).** {order['line']}", "",
              f"`twin hits`: each seed's mean successful hits per trial in the twin (`jugglerl experiment "
              f"{doc['experiment']}`, setting {doc['setting']}, {doc['trials']} trial{'s' * (doc['trials'] != 1)}), "
              "mean ± std over the "
              f"seeds; '(fail)' below {FAIL_HITS:g}. `paper`: the paper's mean real-world hits ± its std over "
              f"trials ('fail': did not juggle). `sim hits`, `sim survival`: `jugglerl eval`'s mean successful "
              "hits per episode and survival rate, mean ± std over the seeds. Figures: ablations_curves.png "
              "(learning curves), ablations_trials.png (twin trials)."]
    return "\n".join(lines) + "\n"
