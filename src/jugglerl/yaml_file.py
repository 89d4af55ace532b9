"""The one reader of the YAML files a user hands in: ``--params``, ``train --config``, ``--twin``, sweep grids.

:func:`read_yaml_mapping` reads such a file with ``yaml.safe_load`` (plain data only, never Python
objects) and refuses, with a one-line ValueError naming the file (FileNotFoundError when it is absent):

* a directory or anything else that is not a regular file;
* a file over :data:`MAX_YAML_BYTES` (1 MiB; the files read here are a few kB);
* content that is not UTF-8 text;
* YAML aliases (``*name``, so also merge keys ``<<: *name``): a few hundred bytes of nested aliases
  expand to gigabytes once the data is walked ("billion laughs"); anchors alone are harmless;
* nesting deeper than :data:`MAX_YAML_DEPTH` levels;
* malformed YAML, e.g. a truncated file: the message gives the parser's line and column;
* a top level that is not a mapping.

An empty file (or one of comments only) reads as None; each caller says what that means for it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

MAX_YAML_BYTES = 1 << 20
"""Largest YAML file read, bytes (1 MiB)."""
MAX_YAML_DEPTH = 64
"""Deepest nesting of mappings and lists accepted."""


class _RefusedYaml(yaml.MarkedYAMLError):
    """A construct the loader refuses (alias, too deep), with the place it starts."""


class _SafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses aliases and deep nesting while composing (before any data is built)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _RefusedYaml(problem=f"YAML aliases (*{event.anchor}) are not allowed", problem_mark=event.start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _RefusedYaml(problem=f"nested more than {MAX_YAML_DEPTH} levels deep",
                                   problem_mark=self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _yaml_error(exc: yaml.YAMLError) -> str:
    """One line: where (line, column) and what the YAML error is."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or (str(exc).splitlines() or [type(exc).__name__])[0]
    context = getattr(exc, "context", None)
    return f"{where}: {context + ': ' if context else ''}{problem}"


def parse_yaml_mapping(text: str, where: str, expected: str = "a mapping of KEY: VALUE") -> dict | None:
    """The YAML ``text`` as a dict (None when it holds no document). ValueError starting with ``where``
    (e.g. ``"params file p.yaml"``) for anything refused (see the module docstring); ``expected`` says
    what the top level should be."""
    if len(text) > MAX_YAML_BYTES:
        raise ValueError(f"{where}: {len(text)} characters; at most {MAX_YAML_BYTES} are read")
    loader = _SafeLoader(text)
    try:
        data = loader.get_single_data()
    except _RefusedYaml as exc:
        raise ValueError(f"{where}{_yaml_error(exc)}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{where}: not valid YAML{_yaml_error(exc)}") from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer of more digits than Python converts
        raise ValueError(f"{where}: not readable YAML: {(str(exc).splitlines() or [type(exc).__name__])[0]}") from None
    finally:
        loader.dispose()
    if data is not None and not isinstance(data, dict):
        raise ValueError(f"{where}: expected {expected} at the top level, got a {type(data).__name__}")
    return data


def read_yaml_mapping(path: str | Path, what: str, expected: str = "a mapping of KEY: VALUE",
                      max_bytes: int = MAX_YAML_BYTES) -> dict | None:
    """Read the YAML file ``path`` as a dict (None when empty). ``what`` names the file in errors (e.g.
    ``"params file"``; "" starts them with the path): FileNotFoundError when absent, ValueError for
    anything refused (module docstring)."""
    path = Path(path)
    where = f"{what} {path}" if what else str(path)
    if not path.exists():
        raise FileNotFoundError(f"{what or 'file'} not found: {path}")
    if path.is_dir():
        raise ValueError(f"{where} is a directory; give a YAML file")
    if not path.is_file():
        raise ValueError(f"{where} is not a regular file; give a YAML file")
    size = path.stat().st_size
    if size > max_bytes:
        raise ValueError(f"{where}: {size} bytes; at most {max_bytes} are read")
    with path.open("rb") as f:
        raw = f.read(max_bytes + 1)
    if len(raw) > max_bytes:  # grew since stat
        raise ValueError(f"{where}: more than {max_bytes} bytes; at most {max_bytes} are read")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{where}: not UTF-8 text (byte {exc.start} is {raw[exc.start]:#04x})") from None
    return parse_yaml_mapping(text, where, expected)
