"""``jugglerl train --config FILE.yaml``: a YAML file of the same fields as ``--set`` and ``--task``.

The file is turned into ``FIELD=VALUE`` text items, which go through the same parsers as the command
line (``--set`` for ``train:``, ``--task`` for ``task:``), so a config file can say nothing the
command line cannot, and both are validated the same way::

    train:                       # TrainConfig fields (jugglerl/training/config.py), like --set
      entropy_coef: 0.01
      hidden_dims: [128, 128]
    task:                        # task fields, nested or dotted, like --task
      rewards: {xy: 0.0}
      dr.ball_xy: [-0.1, 0.1]

A run's saved ``config.yaml`` is itself a valid config file: its ``train:`` and ``task:`` sections are the
resolved configs (the task after the parameter file and the overrides, all physics included), and its
record-keeping keys (``command``, ``machine``, ``started`` ...) are ignored. The file is read by
:func:`jugglerl.yaml_file.read_yaml_mapping` (at most 1 MiB, UTF-8, no YAML aliases). This module imports
no torch.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from jugglerl.yaml_file import read_yaml_mapping

SECTIONS = ("train", "task")
"""Config sections that set something."""

RECORD_KEYS = ("command", "seed", "device", "world_size", "machine", "started")
"""Keys a run's config.yaml also carries, for the record; a config file may have them, they set nothing
(the seed is in ``train:``)."""


@dataclass(frozen=True)
class ConfigItems:
    """A config file as command-line override items."""

    train: tuple[str, ...]
    """``FIELD=VALUE`` items for TrainConfig, as ``--set`` takes them."""
    task: tuple[str, ...]
    """``dotted.FIELD=VALUE`` items for the task, as ``--task`` takes them."""


def _text(value: object, key: str, path: Path) -> str:
    """One YAML value as the command line writes it."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return repr(value) if isinstance(value, float) else str(value)
    if isinstance(value, (list, tuple)):
        if value and all(isinstance(v, str) for v in value):  # text items (may hold commas): ';'-separated
            return ";".join(value)
        return ",".join(_text(v, key, path) for v in value)
    raise ValueError(f"{path}: {key}: a {type(value).__name__} cannot be a value (give a number, text or list)")


def _flatten(data: dict, prefix: str, path: Path) -> list[str]:
    items: list[str] = []
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            items.extend(_flatten(value, f"{name}.", path))
        else:
            items.append(f"{name}={_text(value, name, path)}")
    return items


def read_config_file(path: Path | str) -> ConfigItems:
    """Read a train config YAML file into override items. Raises FileNotFoundError / ValueError naming
    the file and the key."""
    path = Path(path)
    data = read_yaml_mapping(path, "--config file", f"a mapping with sections {', '.join(SECTIONS)}") or {}
    unknown = sorted(set(data) - set(SECTIONS) - set(RECORD_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {', '.join(map(str, unknown))}; valid sections: "
                         f"{', '.join(SECTIONS)}")
    for section in SECTIONS:
        if not isinstance(data.get(section) or {}, dict):
            raise ValueError(f"{path}: '{section}' must be a mapping of FIELD: VALUE")
    train = _flatten(data.get("train") or {}, "", path)
    nested = [item for item in train if "." in item.partition("=")[0]]
    if nested:
        raise ValueError(f"{path}: train: {nested[0]!r}: TrainConfig has no nested fields")
    return ConfigItems(train=tuple(train), task=tuple(_flatten(data.get("task") or {}, "", path)))
