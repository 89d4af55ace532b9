"""Controller sweeps with the paper's metric: release height (the paper's Fig. 3) and restitution.

Each (controller, value) cell is one :func:`~jugglerl.evaluation.evaluate.evaluate` call with the
swept quantity fixed (its randomisation off; everything else randomised as in the preset). The
result is plain data (``Comparison.to_dict`` is the JSON), a Markdown table and a PNG.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI reads DEFAULT_HEIGHTS while building --help: no torch import here
    from jugglerl.evaluation.evaluate import EvalResult

DEFAULT_HEIGHTS = (1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)
"""Release heights of the paper's Fig. 3, m."""
DEFAULT_RESTITUTIONS = (0.70, 0.75, 0.80, 0.85, 0.90, 0.95)
"""Sweet-spot restitutions (drop-test meaning) of ``compare restitution``: the paper's DR range
[0.75, 0.90] in steps of 0.05 and one step outside on each side."""

RESTITUTION_RELEASE_HEIGHTS = {"paper-sim": 3.5}
"""Fixed release height (m) of ``compare restitution`` per preset: 3.5 m in ``paper-sim`` (the height of
the recorded comparison, docs/compare_restitution.json); other presets use their nominal release height."""


def restitution_release_height(preset: str) -> float:
    """Default fixed release height (m) of a restitution sweep in ``preset`` (see
    RESTITUTION_RELEASE_HEIGHTS): 3.5 for ``paper-sim``, 1.75 for ``real`` and ``twin``."""
    if preset in RESTITUTION_RELEASE_HEIGHTS:
        return RESTITUTION_RELEASE_HEIGHTS[preset]
    from jugglerl.task.config import TaskConfig

    return TaskConfig.preset(preset).release_height


VARIABLES = {
    "release_height": ("release height", "m"),
    "restitution": ("sweet-spot restitution (drop test)", ""),
}
"""Swept quantity -> (axis label, unit)."""


@dataclass
class Comparison:
    """Results of a sweep: ``cells[controller][i]`` is the result at ``values[i]`` of ``variable``."""

    preset: str
    values: list[float]
    episodes: int
    seconds: float
    seed: int
    cells: dict[str, list[EvalResult]] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)
    """controller -> description (checkpoint path or MBPP variant)."""
    variable: str = "release_height"
    """The swept quantity (a key of VARIABLES)."""
    fixed: dict[str, float] = field(default_factory=dict)
    """Other quantities held fixed in every cell (e.g. the release height of a restitution sweep)."""
    limits: dict[str, float | list[float]] = field(default_factory=dict)
    """Physical limits of the sweep (restitution sweeps: ``restitution_floor``, the lowest restitution a
    steady juggle can reach under the thrust cap, and ``racket_speed_share``, per value the racket speed
    a steady juggle needs as a share of what the cap allows; evaluation/feasibility.py)."""

    @property
    def speed_shares(self) -> list[float] | None:
        """``limits['racket_speed_share']``, one per value, or None (not a restitution sweep, or malformed)."""
        share = self.limits.get("racket_speed_share")
        return share if isinstance(share, list) and len(share) == len(self.values) else None

    @property
    def heights(self) -> list[float]:
        """The swept values (name kept for release-height sweeps)."""
        return self.values

    def to_dict(self) -> dict:
        out = {k: v for k, v in asdict(self).items() if k != "cells"}
        out["cells"] = {c: [r.to_dict() for r in rs] for c, rs in self.cells.items()}
        return out


HeightsComparison = Comparison
"""Alias of :class:`Comparison` (release-height sweeps)."""


def load_comparison(data: dict) -> Comparison:
    """Rebuild a :class:`Comparison` from its ``to_dict()`` JSON (also files that name the swept values 'heights')."""
    from jugglerl.evaluation.evaluate import EvalResult

    cells = {c: [EvalResult(**r) for r in rs] for c, rs in data["cells"].items()}
    values = data["values"] if "values" in data else data["heights"]
    return Comparison(preset=data["preset"], values=list(values), episodes=data["episodes"], seconds=data["seconds"],
                      seed=data["seed"], cells=cells, labels=data.get("labels", {}),
                      variable=data.get("variable", "release_height"), fixed=data.get("fixed", {}),
                      limits=data.get("limits", {}))


def compare_sweep(make_controller: Callable[[str, object, int], tuple[object, str]], controllers: Sequence[str],
                  task_for_value: Callable[[float], object], values: Sequence[float], episodes: int,
                  seconds: float, seed: int, evaluate_fn: Callable[..., EvalResult],
                  progress: Callable[[str], None] | None = None, variable: str = "release_height",
                  fixed: dict[str, float] | None = None) -> Comparison:
    """Evaluate every controller at every value of ``variable``.

    make_controller(name, task, num_envs) -> (controller, description); task_for_value(v) -> TaskConfig;
    evaluate_fn(controller, task, episodes=, seconds=, seed=) -> EvalResult.
    """
    if variable not in VARIABLES:
        raise ValueError(f"unknown sweep variable {variable!r}; valid: {', '.join(VARIABLES)}")
    if not values:
        raise ValueError(f"the {VARIABLES[variable][0]} values (heights, restitutions) must not be empty")
    first = task_for_value(values[0])
    out = Comparison(preset=first.name, values=list(values), episodes=episodes, seconds=seconds, seed=seed,
                     variable=variable, fixed=dict(fixed or {}))
    label, unit = VARIABLES[variable]
    for name in controllers:
        out.cells[name] = []
        for v in values:
            task = task_for_value(v)
            ctrl, desc = make_controller(name, task, episodes)
            out.labels[name] = desc
            res = evaluate_fn(ctrl, task, episodes=episodes, seconds=seconds, seed=seed)
            out.cells[name].append(res)
            if progress is not None:
                progress(f"{name} @ {label} {v:g}{(' ' + unit) if unit else ''}: {res.mean_successful_hits:.1f} +- "
                         f"{res.std_successful_hits:.1f} successful hits ({res.wall_s:.0f} s)")
    return out


def compare_heights(make_controller: Callable[[str, object, int], tuple[object, str]], controllers: Sequence[str],
                    task_for_height: Callable[[float], object], heights: Sequence[float], episodes: int,
                    seconds: float, seed: int, evaluate_fn: Callable[..., EvalResult],
                    progress: Callable[[str], None] | None = None) -> Comparison:
    """:func:`compare_sweep` over release heights (the paper's Fig. 3)."""
    return compare_sweep(make_controller, controllers, task_for_height, heights, episodes, seconds, seed,
                         evaluate_fn, progress, variable="release_height")


def _apex_cell(r: EvalResult) -> str:
    """Mean apex height, and which side of the window the apexes miss on (when any do)."""
    z = r.mean_apex_z_m
    if z != z:  # nan: no hit, or a result file without this field
        return "n/a"
    below, above = r.apex_below_window, r.apex_above_window
    side = "".join((f", {100 * below:.0f}% below" if below >= 0.005 else "",
                    f", {100 * above:.0f}% above" if above >= 0.005 else ""))
    return f"{z:.3f}{side}"


def sweep_table(cmp: Comparison) -> str:
    """Markdown table: one row per value; per controller mean +- std successful hits (Eq. 4), survival,
    the mean longest run of consecutive successful hits (the paper's wording of its metric) and the mean
    apex height with the shares of apexes below / above the window."""
    names = list(cmp.cells)
    label, unit = VARIABLES.get(cmp.variable, (cmp.variable, ""))
    share = cmp.speed_shares
    head = f"| {label}{f' ({unit})' if unit else ''} | " + ("racket speed needed | " if share else "") + " | ".join(
        f"{n}: hits (mean ± std) | {n}: survival | {n}: longest run | {n}: mean apex (m)" for n in names) + " |"
    sep = "|---|" + ("---|" if share else "") + "---|---|---|---|" * len(names)
    rows = [head, sep]
    for i, v in enumerate(cmp.values):
        cells = [f"{100 * share[i]:.0f}%"] if share else []
        for n in names:
            r = cmp.cells[n][i]
            cells += [f"{r.mean_successful_hits:.1f} ± {r.std_successful_hits:.1f}", f"{100 * r.survival_rate:.0f}%",
                      f"{r.mean_longest_streak:.1f}", _apex_cell(r)]
        rows.append(f"| {v:g} | " + " | ".join(cells) + " |")
    limit = next(iter(cmp.cells.values()))[0].cycle_limited_max_hits if cmp.cells else float("nan")
    window = next(iter(cmp.cells.values()))[0].apex_window_m if cmp.cells else []
    fixed = "".join(f", {k.replace('_', ' ')} {v:g}" for k, v in cmp.fixed.items())
    rows.append("")
    rows.append(f"{cmp.episodes} episodes x {cmp.seconds:g} s per cell, preset {cmp.preset}, seed {cmp.seed}{fixed}; "
                f"cycle-limited maximum {limit:.1f} successful hits per episode"
                + (f"; apex window {window[0]:g}-{window[1]:g} m." if len(window) == 2 else "."))
    if "restitution_floor" in cmp.limits:
        rows.append("")
        rows.append(f"Steady juggling is impossible below restitution {cmp.limits['restitution_floor']:.3f} in this "
                    "preset: the racket would have to move up faster than the thrust cap allows every cycle "
                    "(racket speed needed > 100% of that limit; docs/baseline.md).")
    return "\n".join(rows) + "\n"


heights_table = sweep_table
"""Alias of :func:`sweep_table`."""
