"""The commands of a cell, its cache keys, and running it.

A cell is three commands of the project's own CLI, run as subprocesses so that the exact command is
recorded and a killed sweep loses only the cells that were running::

    jugglerl train --preset P --seed S ... --out OUT/runs/<train key> --force --no-progress
    jugglerl eval --checkpoint OUT/runs/<train key>/policy.pt ... --json OUT/cells/<key>/eval.json
    jugglerl experiment NAME --checkpoint OUT/runs/<train key>/policy.pt ... --out OUT/cells/<key>/experiment

Cache layout (as ``jugglerl report``'s, :mod:`jugglerl.report.runner`, whose key function it uses):
``OUT/cells/<key>/`` holds a cell's files and, written last, ``result.json`` (metrics, commands, config);
a folder without it (a killed or failed cell; a failure's message is in ``error.json``) is run again.
``key`` hashes the resolved TrainConfig and training task, the budget and device, the eval and
experiment settings, the resolved twin config and the jugglerl version: identical cells of two grids
share one entry. Cells whose training is the same (rows that differ only in the twin) share one
training run, ``OUT/runs/<train key>/``, finished when ``sweep-train.json`` is in it.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
import os
import shlex
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from jugglerl.report.runner import cache_key
from jugglerl.sweep.grid import CellSpec, GridSpec

CELL_VERSION = 1
"""Bump when what a cell runs for the same config changes (invalidates cached cells)."""


TRAIN_STAGE = "sweep-train"
"""Cache name of a cell's training run (its key: ``cache_key(TRAIN_STAGE, CELL_VERSION, training config)``)."""
CELL_STAGE = "sweep-cell"
"""Cache name of a whole cell (train, eval, experiment)."""

EVAL_KEYS = ("mean_successful_hits", "std_successful_hits", "survival_rate", "mean_longest_streak",
             "fraction_of_cycle_limit", "episodes", "seconds", "seed", "preset")
"""Keys of ``jugglerl eval --json`` a cell's result keeps."""
SETTING_KEYS = ("mean", "std", "max", "min", "trials", "transport")
"""Keys of each setting of ``jugglerl experiment``'s JSON a cell's result keeps."""


class CellFailed(RuntimeError):
    """A command of a cell exited non-zero."""


@dataclass(frozen=True)
class CellPlan:
    """One cell as it runs: its commands (argv after ``jugglerl``), folders and cache keys."""

    row: str
    """Row name."""
    seed: int
    """Training seed."""
    key: str
    """Cache key of the cell."""
    train_key: str
    """Cache key of its training run."""
    config: dict
    """What the key hashes (JSON data)."""
    train: tuple[str, ...]
    """``jugglerl train`` argv."""
    eval: tuple[str, ...]
    """``jugglerl eval`` argv."""
    experiment: tuple[str, ...]
    """``jugglerl experiment`` argv."""
    folder: str
    """The cell's folder, ``OUT/cells/<key>`` (absolute)."""
    run_folder: str
    """Its training run's folder, ``OUT/runs/<train key>`` (absolute)."""
    experiment_name: str
    """``jugglerl experiment`` NAME (its JSON is ``folder/experiment/NAME.json``)."""
    twin_yaml: str | None = None
    """Twin config file text written to ``folder/twin.yaml`` before the experiment (None: a preset)."""
    cpus: int = 1
    """CPUs it reserves."""
    gpus: float = 0.0
    """GPUs it reserves (Ray)."""

    def commands(self) -> list[str]:
        """The three commands as a shell runs them."""
        return [command_text(a) for a in (self.train, self.eval, self.experiment)]


@dataclass(frozen=True)
class Job:
    """The cells that share one training run: trained once, then each evaluated (one unit of work)."""

    cells: tuple[CellPlan, ...]
    """Its cells (at least one, all with the same ``train_key``)."""

    @property
    def cpus(self) -> int:
        return self.cells[0].cpus

    @property
    def gpus(self) -> float:
        return self.cells[0].gpus


def command_text(argv: Sequence[str]) -> str:
    """``jugglerl ARGV`` quoted as a shell takes it."""
    return "jugglerl " + shlex.join(argv)


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def plan_cells(grid: GridSpec, specs: Sequence[CellSpec], out: Path) -> list[CellPlan]:
    """The commands, folders and keys of every cell (``out``: the sweep's cache folder)."""
    from jugglerl.params import to_dict
    from jugglerl.twin.config import dump_twin_config

    out = out.resolve()
    base, ev, ex = grid.base, grid.eval, grid.experiment
    params = (grid.folder / base.params).resolve() if base.params else None
    plans = []
    for spec in specs:
        tr = spec.training
        training = {"train": to_dict(tr.train), "task": to_dict(tr.task), "iterations": base.iterations,
                    "minutes": base.minutes, "device": base.device}
        train_key = cache_key(TRAIN_STAGE, CELL_VERSION, training)
        twin_is_preset = set(spec.row.twin) <= {"preset"}
        config = {"training": training, "eval": dataclasses.asdict(ev), "eval_preset": base.preset,
                  "eval_params": _file_digest(params) if params else None,
                  "experiment": {k: v for k, v in dataclasses.asdict(ex).items() if k != "setting"},
                  "twin": to_dict(spec.twin)}
        key = cache_key(CELL_STAGE, CELL_VERSION, config)
        run, folder = out / "runs" / train_key, out / "cells" / key
        policy = str(run / "policy.pt")
        p_args = ("--params", str(params)) if params else ()
        budget = ("--iterations", str(base.iterations)) if base.iterations is not None else (
            "--minutes", repr(base.minutes))
        train = ("train", "--preset", base.preset, *p_args,
                 *(("--profile", base.profile) if base.profile else ()),
                 *(("--recipe", base.recipe) if base.recipe else ()),
                 *(("--envs", str(base.envs)) if base.envs is not None else ()),
                 "--seed", str(spec.seed), "--threads", str(base.threads), "--device", base.device, *budget,
                 *(a for item in spec.row.task for a in ("--task", item)),
                 *(a for item in spec.row.set for a in ("--set", item)),
                 "--out", str(run), "--force", "--no-progress")
        evaluate = ("eval", "--checkpoint", policy, "--preset", base.preset, *p_args,
                    "--episodes", str(ev.episodes), "--seconds", repr(ev.seconds), "--seed", str(ev.seed),
                    "--threads", str(base.threads), "--device", base.device,
                    "--json", str(folder / "eval.json"), "--no-progress")
        twin = spec.row.twin.get("preset", "paper") if twin_is_preset else str(folder / "twin.yaml")
        experiment = ("experiment", ex.name, "--checkpoint", policy, "--trials", str(ex.trials),
                      "--seed", str(ex.seed), "--twin", twin, *(("--cap", repr(ex.cap)) if ex.cap else ()),
                      "--out", str(folder / "experiment"), "--no-progress")
        plans.append(CellPlan(row=spec.row.name, seed=spec.seed, key=key, train_key=train_key, config=config,
                              train=train, eval=evaluate, experiment=experiment, folder=str(folder),
                              run_folder=str(run), experiment_name=ex.name,
                              twin_yaml=None if twin_is_preset else dump_twin_config(spec.twin),
                              cpus=base.cell_cpus, gpus=base.gpus))
    return plans


def group_jobs(plans: Sequence[CellPlan]) -> list[Job]:
    """Cells grouped by training run, in the order of their first cell."""
    groups: dict[str, list[CellPlan]] = {}
    for p in plans:
        groups.setdefault(p.train_key, []).append(p)
    return [Job(tuple(cells)) for cells in groups.values()]


def cached_result(plan: CellPlan) -> dict | None:
    """The finished cell's result, or None."""
    path = Path(plan.folder) / "result.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):  # unreadable: run it again
        return None


def write_json_atomic(path: Path, data: object) -> None:
    """Write ``data`` as JSON with the report cache's atomic write (temp file, fsync, rename): a reader
    never sees half a file."""
    from jugglerl.report.runner import write_atomic

    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(data, indent=2, default=float) + "\n")


_DIE_WITH_PARENT = ("import ctypes, os, signal, sys\n"
                    "ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)\n"  # PR_SET_PDEATHSIG
                    "os.getppid() == int(sys.argv[1]) or os._exit(137)\n"
                    "os.execvp(sys.argv[2], sys.argv[2:])")
"""Linux: the command gets SIGKILL when the thread that started it dies (a killed sweep, a killed Ray
worker), so no orphan keeps writing into the cache."""


def default_launcher() -> tuple[str, ...]:
    """The argv that runs ``jugglerl`` here: this Python's ``-m jugglerl.cli``."""
    return (sys.executable, "-m", "jugglerl.cli")


def _call(launcher: Sequence[str], argv: Sequence[str], log: Path) -> None:
    cmd = [*launcher, *argv]
    if sys.platform.startswith("linux"):
        cmd = [sys.executable, "-c", _DIE_WITH_PARENT, str(os.getpid()), *cmd]
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("w") as f:
        code = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL).returncode
    if code != 0:
        lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
        raise CellFailed(f"'jugglerl {argv[0]}' exited {code}: {lines[-1] if lines else '(no output)'} (log: {log})")


def _train(job: Job, launcher: Sequence[str]) -> bool:
    """Train the job's run unless it is finished; True when it was reused."""
    first = job.cells[0]
    run = Path(first.run_folder)
    marker = run / "sweep-train.json"
    if marker.is_file() and (run / "policy.pt").is_file():
        return True
    _call(launcher, first.train, run.parent / f"{run.name}.train.log")
    write_json_atomic(marker, {"train_key": first.train_key, "command": command_text(first.train)})
    return False


def read_curve_points(run_folder: Path) -> dict:
    """``run_folder/curve.csv`` -> {"iteration": [..], "hits": [..]} (mean successful hits per training
    episode, None before the first episode ended); empty lists when there is no curve."""
    path = Path(run_folder) / "curve.csv"
    its: list[int] = []
    hits: list[float | None] = []
    if path.is_file():
        with path.open(newline="") as f:
            for r in csv.DictReader(f):
                try:
                    it, h = int(float(r["iteration"])), float(r["mean_successful_hits"])
                except (KeyError, TypeError, ValueError):
                    continue
                its.append(it)
                hits.append(round(h, 3) if math.isfinite(h) else None)
    return {"iteration": its, "hits": hits}


def _metrics(plan: CellPlan) -> tuple[dict, dict]:
    folder = Path(plan.folder)
    ev = json.loads((folder / "eval.json").read_text())
    ex = json.loads((folder / "experiment" / f"{plan.experiment_name}.json").read_text())
    settings = {name: {k: s[k] for k in SETTING_KEYS if k in s} for name, s in ex.get("settings", {}).items()}
    return {k: ev[k] for k in EVAL_KEYS if k in ev}, settings


def run_job(job: Job, launcher: Sequence[str] | None = None) -> list[dict]:
    """Train the job's run (or reuse it), then evaluate and fly each of its cells; every cell's result (or
    error) is written to its folder and returned. Runs where it is called: a pool thread or a Ray worker."""
    launcher = tuple(launcher) if launcher else default_launcher()
    host = socket.gethostname()
    results = []
    t0 = time.perf_counter()
    try:
        reused = _train(job, launcher)
        train_error = None
    except (CellFailed, OSError) as exc:
        reused, train_error = False, str(exc)
    for plan in job.cells:
        folder = Path(plan.folder)
        result: dict = {"key": plan.key, "train_key": plan.train_key, "row": plan.row, "seed": plan.seed,
                        "commands": plan.commands()}
        if folder.exists():  # a stale entry of a killed or failed cell
            import shutil

            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        try:
            if train_error is not None:
                raise CellFailed(train_error)
            if plan.twin_yaml is not None:
                (folder / "twin.yaml").write_text(plan.twin_yaml)
            _call(launcher, plan.eval, folder / "eval.log")
            _call(launcher, plan.experiment, folder / "experiment.log")
            result["eval"], result["experiment"] = _metrics(plan)
            result["curve"] = read_curve_points(Path(plan.run_folder))
        except (CellFailed, OSError, ValueError, KeyError) as exc:
            result["error"] = f"{type(exc).__name__}: {exc}" if not isinstance(exc, CellFailed) else str(exc)
        result.update(train_reused=reused, config=plan.config, host=host,
                      seconds=round(time.perf_counter() - t0, 2),
                      date=datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"))
        t0 = time.perf_counter()
        write_result(plan, result)
        results.append(result)
    return results


def write_result(plan: CellPlan, result: dict) -> None:
    """``result.json`` (written last: it marks a finished cell) or, for a failure, ``error.json``."""
    name = "error.json" if "error" in result else "result.json"
    write_json_atomic(Path(plan.folder) / name, result)
