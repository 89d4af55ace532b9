"""Release-height comparison (the paper's Fig. 3): controllers x release heights, same metric.

Each (controller, height) cell is one :func:`~jugglerl.evaluation.evaluate.evaluate` call with the
release height fixed (its randomisation off; restitution still randomised as in the preset). The
result is plain data (``HeightsComparison.to_dict`` is the JSON), a Markdown table and a PNG.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI reads DEFAULT_HEIGHTS while building --help: no torch import here
    from jugglerl.evaluation.evaluate import EvalResult

DEFAULT_HEIGHTS = (1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)
"""Release heights of the paper's Fig. 3, m."""


@dataclass
class HeightsComparison:
    """Results of a sweep: ``cells[controller][i]`` is the result at ``heights[i]``."""

    preset: str
    heights: list[float]
    episodes: int
    seconds: float
    seed: int
    cells: dict[str, list[EvalResult]] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)
    """controller -> description (checkpoint path or MBPP variant)."""

    def to_dict(self) -> dict:
        out = {k: v for k, v in asdict(self).items() if k != "cells"}
        out["cells"] = {c: [r.to_dict() for r in rs] for c, rs in self.cells.items()}
        return out


def load_comparison(data: dict) -> HeightsComparison:
    """Rebuild a :class:`HeightsComparison` from its ``to_dict()`` JSON."""
    from jugglerl.evaluation.evaluate import EvalResult

    cells = {c: [EvalResult(**r) for r in rs] for c, rs in data["cells"].items()}
    return HeightsComparison(preset=data["preset"], heights=list(data["heights"]), episodes=data["episodes"],
                             seconds=data["seconds"], seed=data["seed"], cells=cells, labels=data.get("labels", {}))


def compare_heights(make_controller: Callable[[str, object, int], tuple[object, str]], controllers: Sequence[str],
                    task_for_height: Callable[[float], object], heights: Sequence[float], episodes: int,
                    seconds: float, seed: int, evaluate_fn: Callable[..., EvalResult],
                    progress: Callable[[str], None] | None = None) -> HeightsComparison:
    """Evaluate every controller at every height.

    make_controller(name, task, num_envs) -> (controller, description); task_for_height(h) -> TaskConfig;
    evaluate_fn(controller, task, episodes=, seconds=, seed=) -> EvalResult.
    """
    if not heights:
        raise ValueError("heights must not be empty")
    first = task_for_height(heights[0])
    out = HeightsComparison(preset=first.name, heights=list(heights), episodes=episodes, seconds=seconds, seed=seed)
    for name in controllers:
        out.cells[name] = []
        for h in heights:
            task = task_for_height(h)
            ctrl, label = make_controller(name, task, episodes)
            out.labels[name] = label
            res = evaluate_fn(ctrl, task, episodes=episodes, seconds=seconds, seed=seed)
            out.cells[name].append(res)
            if progress is not None:
                progress(f"{name} @ {h:g} m: {res.mean_successful_hits:.1f} +- {res.std_successful_hits:.1f} "
                         f"successful hits ({res.wall_s:.0f} s)")
    return out


def heights_table(cmp: HeightsComparison) -> str:
    """Markdown table: one row per height; per controller mean +- std successful hits, survival and the
    mean longest run of consecutive successful hits."""
    names = list(cmp.cells)
    head = "| release height (m) | " + " | ".join(
        f"{n}: hits (mean ± std) | {n}: survival | {n}: longest run" for n in names) + " |"
    sep = "|---|" + "---|---|---|" * len(names)
    rows = [head, sep]
    for i, h in enumerate(cmp.heights):
        cells = []
        for n in names:
            r = cmp.cells[n][i]
            cells += [f"{r.mean_successful_hits:.1f} ± {r.std_successful_hits:.1f}", f"{100 * r.survival_rate:.0f}%",
                      f"{r.mean_longest_streak:.1f}"]
        rows.append(f"| {h:g} | " + " | ".join(cells) + " |")
    limit = next(iter(cmp.cells.values()))[0].cycle_limited_max_hits if cmp.cells else float("nan")
    rows.append("")
    rows.append(f"{cmp.episodes} episodes x {cmp.seconds:g} s per cell, preset {cmp.preset}, seed {cmp.seed}; "
                f"cycle-limited maximum {limit:.1f} successful hits per episode.")
    return "\n".join(rows) + "\n"
