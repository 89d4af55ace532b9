"""Task overrides from text: ``"rewards.xy=0"``, ``"dr.ball_xy=-0.1,0.1"`` (``train --task``,
``TrainConfig.task_overrides``), through the one typed parser in :mod:`jugglerl.overrides`."""

from __future__ import annotations

from collections.abc import Iterable

from jugglerl.overrides import apply_overrides
from jugglerl.task.config import TaskConfig


def apply_task_overrides(task: TaskConfig, items: Iterable[str]) -> TaskConfig:
    """``["rewards.xy=0", "dr.ball_xy=-0.1,0.1", "episode_length=250"]`` -> a new TaskConfig.

    Dotted paths reach nested config dataclasses (``rewards``, ``dr``, ``sim.racket`` ...); a value takes
    the declared type of its field (``jugglerl.overrides``: booleans must be true/false/on/off/1/0/yes/no);
    an empty value (``dr.ball_mass=``) gives an empty range. The TaskConfig's own validation runs on the
    result.
    """
    return apply_overrides(task, items, "task override")


def unchanged_overrides(task: TaskConfig, applied: Iterable[str], extra: Iterable[str]) -> list[str]:
    """The items of ``extra`` that change nothing when applied, in order, after ``applied`` to ``task``
    (e.g. ``train --task dr.ball_xy=-0.12,0.12`` on a recipe that already sets it): worth a note."""
    current = apply_task_overrides(task, applied)
    same = []
    for item in extra:
        after = apply_task_overrides(current, [item])
        if after == current:
            same.append(item)
        current = after
    return same
