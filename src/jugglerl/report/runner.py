"""Run the report's experiments with a result cache keyed by a hash of their config, and show progress.

Cache layout: ``OUT/cache/<experiment>/<key>/`` holds the files the experiment wrote and, written
last, ``result.json`` (the result dict plus ``_meta``: key, config, date, seconds); a folder without
it (an interrupted or failed run, whose error is in ``error.json``) is recomputed, and so is one whose
``result.json`` cannot be read (with a note naming it); both files are written atomically
(:func:`write_atomic`). ``key`` is the first 16 hex digits of the SHA-256 of the JSON of (name,
version, jugglerl version, config, input fingerprint), so a rerun recomputes only experiments whose
config, version or inputs changed; other keys of the same experiment stay, so switching between
``--quick`` and a full run reuses both.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from jugglerl.progress import progress
from jugglerl.report.experiment import Experiment, RunContext


@dataclass
class ExperimentOutcome:
    """One experiment's part of the report: its result, computed now or read from the cache."""

    experiment: Experiment
    result: dict
    folder: Path
    """Folder holding the result's files (figures, viewer)."""
    cached: bool
    seconds: float
    """Wall time of the run that made the result (from the cache when cached)."""


def cache_key(name: str, version: int, config: dict, inputs: object = None) -> str:
    """Cache key of the work ``name`` (at ``version``) run with ``config`` and ``inputs`` (what else its result
    depends on): a hash with the package version; the report's experiments and the sweep's cells use it."""
    from jugglerl import __version__

    blob = json.dumps({"experiment": name, "version": version, "jugglerl": __version__, "config": config,
                       "inputs": inputs}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def config_key(exp: Experiment, config: dict) -> str:
    """Cache key of ``exp`` run with ``config`` (see module docstring)."""
    return cache_key(exp.name, exp.version, config, exp.fingerprint(config))


class _LineTap(io.StringIO):
    """A text stream that also hands every complete line to ``on_line``."""

    def __init__(self, on_line: Callable[[str], None] | None) -> None:
        super().__init__()
        self._on_line, self._part = on_line, ""

    def write(self, text: str) -> int:
        if self._on_line is not None:
            self._part += text
            *lines, self._part = self._part.split("\n")
            for line in lines:
                self._on_line(line.rsplit("\r", 1)[-1])
        return super().write(text)


def run_cli(argv: Sequence[str], on_stderr_line: Callable[[str], None] | None = None) -> str:
    """Run ``jugglerl ARGV`` in this process; returns its stdout. ``on_stderr_line`` sees each line the
    command writes to stderr (its progress messages). Raises RuntimeError on a non-zero exit (with the
    command's last stderr line), so an experiment built on a command reports the command's own error."""
    from jugglerl.cli import main

    out, err = io.StringIO(), _LineTap(on_stderr_line)
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse errors
            code = exc.code if isinstance(exc.code, int) else 2
    if code != 0:
        tail = (err.getvalue().strip().splitlines() or ["(no message)"])[-1]
        raise RuntimeError(f"'jugglerl {' '.join(argv)}' exited {code}: {tail}")
    return out.getvalue()


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temp file in the same folder, fsynced, then ``os.replace``: a
    kill at any moment leaves the old file or the whole new one, never part of it (an interrupted write
    leaves no temp file behind either, except after a hard kill: the next run clears the folder)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    with contextlib.suppress(OSError):  # the rename itself survives a power loss (POSIX; no-op elsewhere)
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def read_cached_result(path: Path) -> dict | None:
    """A cache entry's ``result.json`` as a dict; None, with a one-line note on stderr naming the file,
    when it cannot be read or is not a JSON object (the entry is then recomputed)."""
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(result, dict):
            raise ValueError(f"a JSON {type(result).__name__}, not an object")
    except (OSError, ValueError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        why = (str(exc).splitlines() or [type(exc).__name__])[0]
        print(f"jugglerl report: note: cache entry {path} is unreadable ({why}); recomputing it", file=sys.stderr)
        return None
    return result


def run_experiments(exps: Sequence[Experiment], out: Path, quick: bool, rerun: Sequence[str] = (),
                    device: str = "cpu", threads: int = 1, show_progress: bool = True) -> list[ExperimentOutcome]:
    """Run (or reuse) every experiment; ``rerun`` names experiments to recompute even if cached
    ('all' for every one). Progress over the whole report goes to stderr."""
    configs = [e.config(quick) for e in exps]
    total = sum(max(1, e.units(c)) for e, c in zip(exps, configs, strict=True))
    outcomes: list[ExperimentOutcome] = []
    bar = progress(total=total, desc="report", unit="step", enabled=show_progress, file=sys.stderr)
    try:
        for exp, cfg in zip(exps, configs, strict=True):
            units = max(1, exp.units(cfg))
            key = config_key(exp, cfg)
            folder = out / "cache" / exp.name / key
            result_file = folder / "result.json"
            bar.set_postfix(at=exp.name)
            reason = exp.available()
            if reason is not None:
                outcomes.append(ExperimentOutcome(exp, {"missing": reason}, folder, False, 0.0))
                bar.update(units)
                continue
            result = None
            if result_file.exists() and exp.name not in rerun and "all" not in rerun:
                result = read_cached_result(result_file)
            if result is not None:
                seconds = float(result.get("_meta", {}).get("seconds", 0.0))
                outcomes.append(ExperimentOutcome(exp, result, folder, True, seconds))
                bar.set_postfix(at=f"{exp.name} (cached)")
                bar.update(units)
                continue
            if folder.exists():  # a stale, failed or forced entry
                shutil.rmtree(folder)
            folder.mkdir(parents=True)
            done = 0

            def tick(msg: str, _exp: Experiment = exp, _units: int = units) -> None:
                nonlocal done
                if done < _units:
                    done += 1
                    bar.update(1)
                bar.set_postfix(at=f"{_exp.name}: {msg}")

            ctx = RunContext(folder=folder, quick=quick, device=device, threads=threads, tick=tick)
            t0 = time.perf_counter()
            try:
                result = exp.run(dict(cfg), ctx)
            except Exception as exc:  # one failing experiment must not lose the rest of the report
                result = {"error": f"{type(exc).__name__}: {exc}"}
            seconds = time.perf_counter() - t0
            bar.update(units - done)
            result["_meta"] = {"key": key, "config": cfg, "seconds": round(seconds, 2),
                               "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}
            # result.json is written last: its presence marks a finished entry. A failure is kept as
            # error.json and not reused: the next run tries again.
            name = "error.json" if "error" in result else "result.json"
            write_atomic(folder / name, json.dumps(result, indent=2, default=float) + "\n")
            outcomes.append(ExperimentOutcome(exp, result, folder, False, seconds))
    finally:
        bar.close()
    return outcomes
