"""The experiments of ``jugglerl report``, in report order: the built-in ones
(:data:`jugglerl.report.builtin.EXPERIMENTS`, listed there explicitly), then those of installed plug-in
packages.

A package adds experiments by exposing a function ``() -> list[Experiment]`` under the
:data:`ENTRY_POINT_GROUP` entry-point group (``[project.entry-points."jugglerl.report"]`` in its
``pyproject.toml``); an experiment with a built-in's name takes its place.
"""

from __future__ import annotations

from collections.abc import Iterable
from importlib import metadata

from jugglerl.report import builtin
from jugglerl.report.experiment import Experiment

ENTRY_POINT_GROUP = "jugglerl.report"
"""Entry-point group of installed packages that add experiments (each: () -> list[Experiment])."""


def by_name(exps: Iterable[Experiment]) -> dict[str, Experiment]:
    """name -> experiment, in order; a name given twice is a ValueError."""
    out: dict[str, Experiment] = {}
    for exp in exps:
        if exp.name in out and out[exp.name] is not exp:
            raise ValueError(f"experiment {exp.name!r} is already registered")
        out[exp.name] = exp
    return out


def plugin_experiments() -> list[Experiment]:
    """The experiments of every installed plug-in package (see the module docstring), in entry-point order."""
    return [exp for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) for exp in ep.load()()]


def experiments() -> dict[str, Experiment]:
    """Every experiment in report order: the built-in ones, then plug-ins."""
    out = by_name(builtin.EXPERIMENTS)
    for exp in plugin_experiments():
        out[exp.name] = exp
    return out
