"""The one typed override parser for frozen config dataclasses.

Used by ``train --set`` (TrainConfig), ``train --task`` / ``TrainConfig.task_overrides`` (TaskConfig,
dotted paths into nested configs) and the YAML parameter files (``params_file``: SimParams). A value
takes the declared type of its field (from the dataclass annotations):

=================  ============================================================================
field type         accepted text (CLI) / YAML value
=================  ============================================================================
bool               true/false, 1/0, yes/no, on/off (anything else is an error) / a YAML bool
int                an integer literal / a YAML int
float              a finite number literal / a finite YAML number
float | None       as float, or ``none`` / null
str                the text as given / a YAML string
tuple[float, ...]  comma-separated numbers (empty text: empty tuple) / a YAML list of numbers
tuple[int, ...]    comma-separated integers / a YAML list of ints
tuple[str, ...]    ``;``-separated items (they may contain commas) / a YAML list of strings
=================  ============================================================================

Fixed-length tuples (``tuple[float, float, float]``) must have that many entries. Errors are
:class:`OverrideError` (a ValueError) naming the dotted field path.
"""

from __future__ import annotations

import contextlib
import math
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import fields, is_dataclass, replace
from functools import cache
from typing import Any

TRUE_WORDS = ("1", "true", "yes", "on")
FALSE_WORDS = ("0", "false", "no", "off")


class OverrideError(ValueError):
    """A config override names an unknown field or has a value of the wrong type."""


@cache
def field_types(cls: type) -> dict[str, Any]:
    """Declared (resolved) type of every field of the dataclass ``cls``."""
    return typing.get_type_hints(cls)


def _optional(hint: Any) -> tuple[Any, bool]:
    """(inner type, True) for ``X | None`` / ``Optional[X]``, else (hint, False)."""
    origin = typing.get_origin(hint)
    if origin is typing.Union or (hasattr(types, "UnionType") and origin is types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0], True
    return hint, False


def _scalar(value: Any, kind: type, where: str, parse_text: bool) -> Any:
    """One bool/int/float/str value (text if ``parse_text``, or YAML-native) converted to ``kind``."""
    text = value if isinstance(value, str) and parse_text else None
    if kind is bool:
        if isinstance(value, bool):
            return value
        if text is not None and text.strip().lower() in TRUE_WORDS + FALSE_WORDS:
            return text.strip().lower() in TRUE_WORDS
        raise OverrideError(f"{where} must be true or false (got {value!r})")
    if kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if text is not None:
            with contextlib.suppress(ValueError):
                return int(text)
        raise OverrideError(f"{where}: {value!r} is not a valid int")
    if kind is float:
        number: float | None = None
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            number = float(value)
        elif text is not None:
            with contextlib.suppress(ValueError):
                number = float(text)
        if number is None or not math.isfinite(number):
            raise OverrideError(f"{where} must be a finite number (got {value!r})")
        return number
    if kind is str:
        if isinstance(value, str):
            return value
        raise OverrideError(f"{where} must be a string (got {value!r})")
    raise OverrideError(f"{where}: fields of type {getattr(kind, '__name__', kind)} cannot be overridden")


def convert(value: Any, hint: Any, where: str, parse_text: bool = True) -> Any:
    """``value`` as the declared type ``hint`` of field ``where``.

    ``parse_text``: strings are CLI text to parse (``"0.5"``, ``"-0.1,0.1"``, ``"off"``); False for
    already-typed values (YAML), where a string is only accepted by a ``str`` field.
    """
    inner, optional = _optional(hint)
    if optional and (value is None or (parse_text and isinstance(value, str) and value.strip().lower() == "none")):
        return None
    if typing.get_origin(inner) is tuple:
        args = typing.get_args(inner)
        variadic = len(args) == 2 and args[1] is Ellipsis
        elem = args[0] if args else float
        if isinstance(value, str) and parse_text:
            sep = ";" if elem is str else ","
            items: list[Any] = [x.strip() if elem is not str else x for x in value.split(sep)]
            items = [x for x in items if x != ""]
        elif isinstance(value, (list, tuple)):
            items = list(value)
        else:
            raise OverrideError(f"{where} must be a list (got {value!r})")
        if not variadic and len(items) != len(args):
            raise OverrideError(f"{where} must be a list of {len(args)} numbers (got {value!r})")
        kinds = [elem] * len(items) if variadic else list(args)
        pairs = enumerate(zip(items, kinds, strict=True))
        return tuple(_scalar(x, k, f"{where}[{i}]", parse_text) for i, (x, k) in pairs)
    if isinstance(inner, type):
        return _scalar(value, inner, where, parse_text)
    raise OverrideError(f"{where}: fields of type {inner} cannot be overridden")


def _split(item: str, what: str) -> tuple[str, str]:
    key, sep, text = item.partition("=")
    if not sep or not key:
        raise OverrideError(f"{what} {item!r}: expected FIELD=VALUE, e.g. {_example(what)}")
    return key.strip(), text


def _example(what: str) -> str:
    return "rewards.xy=0" if "task" in what else "entropy_coef=0.01"


def set_field(obj: Any, path: str, value: Any, what: str = "override") -> Any:
    """A copy of the dataclass ``obj`` with the dotted field ``path`` set to ``value`` (converted to the
    field's type; validation of the rebuilt dataclasses runs)."""
    names = path.split(".")
    return _set(obj, names, value, "", what, path)


def _set(obj: Any, names: list[str], value: Any, prefix: str, what: str, path: str) -> Any:
    cls = type(obj)
    valid = [f.name for f in fields(obj)]
    name = names[0]
    label = f"{what} {path!r}"
    if name not in valid:
        raise OverrideError(f"{label}: {prefix or cls.__name__ + '.'}{name} is not a field; valid: {', '.join(valid)}")
    current = getattr(obj, name)
    if len(names) == 1:
        if is_dataclass(current):
            raise OverrideError(f"{label}: {prefix}{name} is a group; set one of its fields "
                                f"({', '.join(f.name for f in fields(current))})")
        new = convert(value, field_types(cls)[name], f"{label}: {prefix}{name}")
        return replace(obj, **{name: new})
    if not is_dataclass(current):
        raise OverrideError(f"{label}: {prefix}{name} has no sub-fields")
    return replace(obj, **{name: _set(current, names[1:], value, f"{prefix}{name}.", what, path)})


def apply_overrides(obj: Any, items: Iterable[str] | Mapping[str, Any], what: str = "override") -> Any:
    """Apply ``["a.b=1", ...]`` (CLI text) or ``{"a.b": 1, ...}`` to the dataclass ``obj`` in order.

    ``what`` names the source in errors (``"--set"``, ``"task override"``).
    """
    pairs = items.items() if isinstance(items, Mapping) else (_split(item, what) for item in items)
    for key, value in pairs:
        obj = set_field(obj, key, value, what)
    return obj


def parse_fields(cls: type, items: Iterable[str], what: str = "--set") -> dict[str, Any]:
    """``["entropy_coef=0.01", ...]`` -> ``{"entropy_coef": 0.01, ...}`` typed by the top-level fields of
    the dataclass ``cls`` (for configs built later with ``replace``/``from_profile``)."""
    hints = field_types(cls)
    names = [f.name for f in fields(cls)]
    out: dict[str, Any] = {}
    for item in items:
        key, text = _split(item, what)
        if key not in names:
            raise OverrideError(f"{what} {item!r}: expected FIELD=VALUE with FIELD one of {', '.join(sorted(names))}")
        out[key] = convert(text, hints[key], f"{what} {key}")
    return out
