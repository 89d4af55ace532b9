"""What an experiment of ``jugglerl report`` is: :class:`Experiment` (name -> function(config) -> result
dict) and the :class:`RunContext` its function gets.

An :class:`Experiment` has a full and a quick config (plain JSON data) and a function
``run(config, ctx) -> dict`` that returns a result in the shape below; ``ctx`` (:class:`RunContext`)
gives it a folder for its files and a progress callback. Results are cached by a hash of
(experiment name, version, config, input fingerprint) — see :mod:`jugglerl.report.runner`.

Result dict (all keys but ``command`` optional)::

    {"command": "jugglerl compare heights --episodes 100 ...",   # reproduces the numbers
     "seed": 0,                                                    # or None
     "summary": "one paragraph",
     "tables": [{"title": str, "columns": [str, ...], "rows": [[str|float, ...], ...], "note": str}],
     "figures": [{"title": str, "file": "heights.png"}],           # files in ctx.folder
     "viewer": {"title": str, "file": "viewer.html"},              # a 3-D replay page in ctx.folder
     "markdown": "a command's own Markdown table",                 # rendered as HTML too
     "missing": "why it could not run"}                            # set instead of numbers

Tables put the paper's number in a ``paper`` column beside ours.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class RunContext:
    """What an experiment's function gets besides its config."""

    folder: Path
    """Where it writes its files (figures, viewer pages); the cache entry's folder."""
    quick: bool
    """The --quick run (tiny budgets)."""
    device: str = "cpu"
    """torch device for simulation and policies."""
    threads: int = 1
    """torch CPU threads."""
    tick: Callable[[str], None] = field(default=lambda msg: None)
    """Call once per unit of work (the experiment's ``units(config)``) with a short message."""


@dataclass(frozen=True)
class Experiment:
    """One entry of the report."""

    name: str
    """Registry key (letters, digits, '-' and '_'); also the cache folder's name."""
    title: str
    """Section heading in the report."""
    run: Callable[[dict, RunContext], dict]
    """config, ctx -> result dict (see the module docstring)."""
    full: Mapping[str, Any]
    """Config of a full run (JSON data)."""
    quick: Mapping[str, Any]
    """Config of a --quick run: tiny budgets, seconds on a laptop."""
    description: str = ""
    """What it measures and how it compares with the paper (shown under the heading)."""
    version: int = 1
    """Bump when the code changes what the same config produces (invalidates cached results)."""
    units: Callable[[dict], int] = field(default=lambda cfg: 1)
    """Progress units the run reports through ``ctx.tick`` for a config."""
    fingerprint: Callable[[dict], Any] = field(default=lambda cfg: None)
    """Inputs outside the config the result depends on (e.g. run-folder file sizes and times), hashed too."""
    available: Callable[[], str | None] = field(default=lambda: None)
    """None if it can run here, else the reason it cannot (the report says so and moves on)."""

    def __post_init__(self) -> None:
        if not self.name or not all(c.isalnum() or c in "-_" for c in self.name):
            raise ValueError(f"Experiment.name must be letters, digits, '-' or '_' (got {self.name!r})")
        if self.version < 1:
            raise ValueError(f"Experiment.version must be >= 1 (got {self.version})")

    def config(self, quick: bool) -> dict:
        return dict(self.quick if quick else self.full)
