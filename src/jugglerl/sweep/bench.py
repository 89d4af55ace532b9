"""How much of the machine the local pool uses: a grid run twice in fresh caches, one job at a time and then
in the default pool (``jugglerl bench --sweep GRID``).

One job at a time, each cell's own wall time is what a single run of it costs; their sum is the work. The
pool's wall time over that sum is the number the sweep's speed is judged by (1.0: no gain; 1 / CPUs: every
core busy all the time). An untimed warm-up runs the grid's first seed alone before both, so that neither
timed run pays the one-off ``torch.compile`` of a new shape (Inductor's on-disk cache keeps it). Every run
starts from an empty sweep cache under a temporary folder, so no cell is reused and nothing stays behind.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from jugglerl.sweep.runners import SweepConfig, local_workers, prepare, run_sweep


def bench_sweep(grid: Path, workers: int | None = None, launcher: Sequence[str] = (), root: Path | None = None,
                log: Callable[[str], None] = print) -> dict:
    """Run ``grid`` one job at a time, then in the local pool (``workers`` jobs at once; default: this
    machine's CPUs // the grid's cpus per cell); returns the walls, the cells' summed seconds and their ratio.

    Keys: ``grid``, ``cells``, ``workers``, ``cpus_per_cell``, ``machine_cpus``, ``sequential_wall_s``,
    ``summed_cell_s`` (the cells' own seconds, one at a time), ``pool_wall_s``, ``pool_over_summed``, ``warmup_s``,
    ``tables_agree`` (the two results tables are equal), ``platform``. ValueError if a cell fails.
    """
    cfg = SweepConfig(grid=Path(grid), workers=workers, launcher=tuple(launcher), show_progress=False)
    spec, plans = prepare(cfg)
    cpus = plans[0].cpus if plans else 1
    pool = local_workers(cfg, cpus)
    with tempfile.TemporaryDirectory(prefix="jugglerl-bench-sweep-", dir=root) as tmp:
        runs = {}
        warm = replace(spec, name=f"{spec.name}-warmup", seeds=spec.seeds[:1])
        for name, n, one in (("warm-up", 1, warm), ("sequential", 1, None), ("pool", pool, None)):
            what = f"{len(plans)} cells" if one is None else "the first seed's cells (untimed)"
            log(f"[{name}] {what}, {n} at once ...")
            t0 = time.perf_counter()
            outcome = run_sweep(replace(cfg, out=Path(tmp) / name, workers=n), grid=one)
            wall = time.perf_counter() - t0
            if outcome.failed:
                first = outcome.failed[0]
                raise ValueError(f"{grid}: cell {first['row']}, seed {first['seed']} failed: {first['error']}")
            runs[name] = (wall, outcome)
            log(f"[{name}] {wall:.1f} s")
    warm_wall, _ = runs["warm-up"]
    seq_wall, seq = runs["sequential"]
    pool_wall, par = runs["pool"]
    summed = sum(r["seconds"] for r in seq.results.values())
    return {"grid": spec.name, "cells": len(plans), "workers": pool, "cpus_per_cell": cpus,
            "machine_cpus": os.cpu_count(), "sequential_wall_s": round(seq_wall, 1),
            "summed_cell_s": round(summed, 1), "pool_wall_s": round(pool_wall, 1),
            "pool_over_summed": round(pool_wall / summed, 3) if summed > 0 else None,
            "warmup_s": round(warm_wall, 1),
            "tables_agree": json.dumps(seq.table, sort_keys=True) == json.dumps(par.table, sort_keys=True),
            "platform": platform.processor() or platform.machine()}
