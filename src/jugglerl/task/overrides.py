"""Task overrides from text: ``"rewards.xy=0"``, ``"dr.ball_xy=-0.1,0.1"`` (``train --task``,
``TrainConfig.task_overrides``)."""

from __future__ import annotations

from dataclasses import fields, is_dataclass, replace

from jugglerl.task.config import TaskConfig


def _parse_value(text: str, current: object, item: str) -> object:
    """Parse ``text`` as the type of ``current`` (bool, tuple of floats, int, float/None, str)."""
    try:
        if isinstance(current, bool):
            if text.lower() not in ("1", "0", "true", "false", "yes", "no", "on", "off"):
                raise ValueError
            return text.lower() in ("1", "true", "yes", "on")
        if isinstance(current, tuple):
            return tuple(float(x) for x in text.split(",") if x)
        if isinstance(current, int):
            return int(text)
        if isinstance(current, float) or current is None:
            return None if text.lower() == "none" else float(text)
        if isinstance(current, str):
            return text
    except ValueError:
        raise ValueError(f"task override {item!r}: {text!r} is not a valid {type(current).__name__}") from None
    raise ValueError(f"task override {item!r}: this field cannot be set from the command line")


def apply_task_overrides(task: TaskConfig, items: list[str]) -> TaskConfig:
    """``["rewards.xy=0", "dr.ball_xy=-0.1,0.1", "episode_length=250"]`` -> a new TaskConfig.

    Dotted paths reach nested config dataclasses (``rewards``, ``dr``, ``sim.racket`` ...); a value takes
    the type of the current value; an empty value (``dr.ball_mass=``) gives an empty range. The
    TaskConfig's own validation runs on the result.
    """
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"task override {item!r}: expected FIELD=VALUE, e.g. rewards.xy=0")

        def set_path(obj: object, names: list[str], prefix: str, item: str = item, text: str = text) -> object:
            valid = [f.name for f in fields(obj)]
            if names[0] not in valid:
                raise ValueError(f"task override {item!r}: {prefix or 'TaskConfig.'}{names[0]} is not a field; "
                                 f"valid: {', '.join(valid)}")
            current = getattr(obj, names[0])
            if len(names) == 1:
                if is_dataclass(current):
                    raise ValueError(f"task override {item!r}: {prefix}{names[0]} is a group; set one of its fields "
                                     f"({', '.join(f.name for f in fields(current))})")
                return replace(obj, **{names[0]: _parse_value(text, current, item)})
            if not is_dataclass(current):
                raise ValueError(f"task override {item!r}: {prefix}{names[0]} has no sub-fields")
            return replace(obj, **{names[0]: set_path(current, names[1:], f"{prefix}{names[0]}.")})

        task = set_path(task, key.split("."), "")
    return task
