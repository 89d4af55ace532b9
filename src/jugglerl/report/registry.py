"""The experiment registry behind ``jugglerl report``: name -> function(config) -> result dict.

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
     "missing": "why it could not run"}                            # set instead of numbers

Tables put the paper's number in a ``paper`` column beside ours.

Plugging in more experiments (the twin experiments of ``jugglerl experiment``, issue 13): either call
:func:`register` at import time of a module listed in :data:`PLUGIN_MODULES`, or give that module a
function ``report_experiments() -> list[Experiment]``; or expose such a function under the
``jugglerl.report`` entry-point group of an installed package. :func:`experiments` collects them all.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

PLUGIN_MODULES = ("jugglerl.experiments",)
"""Modules imported (when they exist) to collect more experiments; see the module docstring."""

ENTRY_POINT_GROUP = "jugglerl.report"
"""Entry-point group of installed packages that add experiments (each: () -> list[Experiment])."""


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


_REGISTRY: dict[str, Experiment] = {}


def register(exp: Experiment, replace: bool = False) -> Experiment:
    """Add an experiment (a name already taken is an error unless ``replace``)."""
    if exp.name in _REGISTRY and not replace and _REGISTRY[exp.name] is not exp:
        raise ValueError(f"experiment {exp.name!r} is already registered")
    _REGISTRY[exp.name] = exp
    return exp


def _load_plugins() -> None:
    for mod in PLUGIN_MODULES:
        try:
            module = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise
            continue
        fn = getattr(module, "report_experiments", None)
        if callable(fn):
            for exp in fn():
                register(exp, replace=True)
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        for exp in ep.load()():
            register(exp, replace=True)


def experiments() -> dict[str, Experiment]:
    """Every registered experiment in report order: the built-in ones, then plug-ins."""
    from jugglerl.report import builtin  # noqa: F401  (registers the built-in experiments)

    _load_plugins()
    return dict(_REGISTRY)
