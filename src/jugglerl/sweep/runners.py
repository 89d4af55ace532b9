"""Where the cells run: a local pool of subprocesses, or Ray tasks on a running cluster.

:func:`run_sweep` validates the whole grid first (:func:`jugglerl.sweep.grid.expand`), skips every
cached cell, then hands the rest, grouped by training run (:class:`jugglerl.sweep.cells.Job`), to

* the local pool (default): ``concurrent.futures`` threads, each running a job's commands as
  subprocesses, ``this machine's CPUs // cpus`` jobs at once (``--workers`` overrides);
* Ray (``--ray auto|ADDRESS``): one ``ray.remote(num_cpus=cpus, num_gpus=gpus)`` task per job on a
  running cluster (docs/sweep.md); each task returns its results to this process, which writes them
  into the cache too, so workers need not share its disk.

Progress over the grid goes to stderr (:mod:`jugglerl.progress`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from jugglerl.progress import progress
from jugglerl.sweep.cells import CellPlan, Job, cached_result, group_jobs, plan_cells, run_job, write_result
from jugglerl.sweep.grid import GridSpec, expand, load_grid
from jugglerl.sweep.table import results_table


@dataclass(frozen=True)
class SweepConfig:
    """How ``jugglerl sweep`` runs a grid."""

    grid: Path
    """The grid file."""
    out: Path = Path("runs/sweep")
    """Cache folder (cells/, runs/) and where the results table is written; share it between grids and
    machines to share finished cells."""
    workers: int | None = None
    """Jobs at once in the local pool; default: this machine's CPUs // the cell's cpus (at least 1)."""
    ray: str | None = None
    """Ray cluster address ('auto': the one ``ray start`` runs here); None: the local pool."""
    launcher: tuple[str, ...] = ()
    """argv that runs the jugglerl CLI in a cell (e.g. a container's ``apptainer exec IMG jugglerl``);
    empty: the running Python's ``-m jugglerl.cli``."""
    show_progress: bool = True
    """Progress over the grid on stderr."""
    cached_only: bool = False
    """Run nothing: the table of the cells already in the cache (a long grid's results so far; the others
    count as not done)."""


@dataclass
class SweepOutcome:
    """What a sweep did."""

    grid: GridSpec
    """The parsed grid."""
    plans: list[CellPlan]
    """Every cell."""
    results: dict[str, dict]
    """Cell key -> result (finished or failed)."""
    cached: int
    """Cells reused from the cache."""
    table: dict
    """The results table (:func:`jugglerl.sweep.table.results_table`)."""

    @property
    def not_run(self) -> int:
        """Cells with neither a result nor an error (with ``cached_only``: those not finished yet)."""
        return len(self.plans) - len(self.results)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.results.values() if "error" in r]


def prepare(cfg: SweepConfig, grid: GridSpec | None = None) -> tuple[GridSpec, list[CellPlan]]:
    """Read, validate and plan the grid (nothing runs; every error is one ValueError line); ``grid``: an
    already parsed grid to plan instead of reading ``cfg.grid`` (e.g. one derived from a grid file)."""
    grid = load_grid(cfg.grid) if grid is None else grid
    if cfg.workers is not None and cfg.workers < 1:
        raise ValueError(f"--workers must be >= 1 (got {cfg.workers})")
    return grid, plan_cells(grid, expand(grid), cfg.out)


def local_workers(cfg: SweepConfig, cpus: int) -> int:
    """Jobs at once in the local pool."""
    return cfg.workers if cfg.workers is not None else max(1, (os.cpu_count() or 1) // cpus)


def run_local(jobs: Sequence[Job], workers: int, launcher: Sequence[str],
              on_results: Callable[[Job, list[dict]], None]) -> None:
    """Run ``jobs`` in a pool of ``workers`` threads, each job's commands as subprocesses."""
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sweep") as pool:
        futures = {pool.submit(run_job, job, launcher): job for job in jobs}
        try:
            for fut in as_completed(futures):
                on_results(futures[fut], fut.result())
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _ray():
    try:
        import ray
    except ImportError:
        raise ValueError("--ray needs Ray: pip install 'jugglerl[ray]' (or pip install 'ray>=2.40')") from None
    return ray


def run_ray(jobs: Sequence[Job], address: str, launcher: Sequence[str],
            on_results: Callable[[Job, list[dict]], None]) -> None:
    """Run ``jobs`` as Ray tasks on the cluster at ``address`` (or the one this process already joined)."""
    ray = _ray()
    if not ray.is_initialized():
        try:
            ray.init(address=address, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"--ray {address}: cannot join a Ray cluster: {first} (start one with "
                             "'ray start --head', docs/sweep.md)") from None
    task = ray.remote(run_job)
    refs = {task.options(num_cpus=job.cpus, num_gpus=job.gpus).remote(job, tuple(launcher) or None): job
            for job in jobs}
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            on_results(refs[ref], ray.get(ref))


def run_sweep(cfg: SweepConfig, grid: GridSpec | None = None) -> SweepOutcome:
    """Run every unfinished cell of ``cfg.grid`` (or of ``grid``, already parsed) and aggregate all of them
    into the results table."""
    if cfg.ray is not None:
        _ray()  # a missing Ray is an error before anything runs
    grid, plans = prepare(cfg, grid)
    results: dict[str, dict] = {}
    todo = []
    for plan in plans:
        hit = cached_result(plan)
        if hit is not None:
            results[plan.key] = hit
        else:
            todo.append(plan)
    cached = len(results)
    jobs = [] if cfg.cached_only else group_jobs(todo)
    bar = progress(total=len(plans), desc=f"sweep {grid.name}", unit="cell", enabled=cfg.show_progress and bool(jobs),
                   file=sys.stderr)
    bar.update(cached)

    def on_results(job: Job, got: list[dict]) -> None:
        for plan, result in zip(job.cells, got, strict=True):
            if not (Path(plan.folder) / ("error.json" if "error" in result else "result.json")).is_file():
                write_result(plan, result)  # a Ray worker on another disk
            results[plan.key] = result
            bar.set_postfix(at=f"{plan.row} s{plan.seed}" + (" (failed)" if "error" in result else ""))
            bar.update(1)

    try:
        if jobs and cfg.ray is not None:
            run_ray(jobs, cfg.ray, cfg.launcher, on_results)
        elif jobs:
            run_local(jobs, local_workers(cfg, jobs[0].cpus), cfg.launcher, on_results)
    finally:
        bar.close()
    return SweepOutcome(grid=grid, plans=plans, results=results, cached=cached,
                        table=results_table(grid, plans, results))
