"""The YAML parameter file: every physical parameter of the simulator, with units, validated on load.

The file mirrors :class:`jugglerl.params.SimParams`: top-level sections ``quad``, ``ball``, ``racket``,
``controller`` (one key per dataclass field) plus the integration settings ``dt``, ``control_dt``,
``ball_drag`` and ``ball_reaction``. Units are SI (m, s, kg, N, rad); :func:`dump_params` writes each
field's unit and meaning as a comment (taken from the field docstrings in ``params.py``). A field that
is missing from a file takes the paper's default (the dataclass default), not a preset's value.

``jugglerl train/eval/play --params FILE`` replace the preset's physical parameters (``TaskConfig.sim``)
by the file's. The package ships the defaults as ``jugglerl/data/params_default.yaml``. The file is
read by :func:`jugglerl.yaml_file.read_yaml_mapping` (at most 1 MiB, UTF-8, no YAML aliases).
"""

from __future__ import annotations

import ast
import inspect
from dataclasses import fields, is_dataclass, replace
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from jugglerl import params as params_module
from jugglerl.overrides import OverrideError, convert, field_types
from jugglerl.params import SimParams
from jugglerl.yaml_file import parse_yaml_mapping, read_yaml_mapping

DEFAULT_PARAMS_FILE = "params_default.yaml"
"""Name of the shipped default parameter file inside ``jugglerl/data``."""


def default_params_path() -> Path:
    """Path of the shipped parameter file with the paper's values."""
    return Path(str(resources.files("jugglerl") / "data" / DEFAULT_PARAMS_FILE))


@lru_cache(maxsize=1)
def field_docs() -> dict[str, dict[str, str]]:
    """{dataclass name: {field: first docstring line}} parsed from ``params.py`` (empty if no source)."""
    try:
        tree = ast.parse(inspect.getsource(params_module))
    except (OSError, TypeError):
        return {}
    out: dict[str, dict[str, str]] = {}
    for node in tree.body:
        if not isinstance(node, ast.ClassDef):
            continue
        docs: dict[str, str] = {}
        body = node.body
        for a, b in zip(body, body[1:], strict=False):
            if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                    and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
                docs[a.target.id] = " ".join(b.value.value.split())
        out[node.name] = docs
    return out


def _fmt(value: Any) -> str:
    """One YAML scalar/flow value that ``yaml.safe_load`` reads back exactly."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        mant, e, exp = text.partition("e")
        if "." not in mant:
            mant += ".0"
        if e and exp[0] not in "+-":
            exp = "+" + exp
        return mant + (("e" + exp) if e else "")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, str):
        return value
    raise TypeError(f"cannot write {value!r} to a params file")


def _section_lines(obj: Any, indent: str) -> list[str]:
    docs = field_docs().get(type(obj).__name__, {})
    lines = []
    for f in fields(obj):
        value = getattr(obj, f.name)
        doc = docs.get(f.name, "")
        if is_dataclass(value):
            lines.append(f"{indent}{f.name}:" + (f"  # {doc}" if doc else ""))
            lines.extend(_section_lines(value, indent + "  "))
        else:
            lines.append(f"{indent}{f.name}: {_fmt(value)}" + (f"  # {doc}" if doc else ""))
    return lines


def dump_params(sim: SimParams, header: str | None = None) -> str:
    """YAML text of ``sim`` with a unit/meaning comment on every field (round-trips exactly)."""
    lines = ["# jugglerl parameter file: every physical parameter of the simulator.",
             "# Units are SI (m, s, kg, N, rad); the comment after each field gives its meaning and unit.",
             "# Missing fields take the paper's defaults. Load with: jugglerl train/eval/play --params FILE"]
    if header:
        lines += [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += _section_lines(sim, "")
    return "\n".join(lines) + "\n"


def save_params(path: str | Path, sim: SimParams, header: str | None = None) -> Path:
    """Write :func:`dump_params` to ``path`` (parent folders are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dump_params(sim, header))
    return path


_EXPECTED = "a mapping of sections (quad, ball, racket, controller) and fields"


def _build(cls: type, data: Any, where: str, source: str) -> Any:
    """Typed construction of the dataclass ``cls`` from ``data``; errors name the field and the file."""
    if not isinstance(data, dict):
        raise ValueError(f"params file {source}: {where or 'the file'} must be a mapping of fields "
                         f"(got {type(data).__name__})")
    default = cls()
    valid = [f.name for f in fields(cls)]
    unknown = sorted(set(map(str, data)) - set(valid))
    if unknown:
        names = ", ".join(f"{where}.{k}" if where else k for k in unknown)
        raise ValueError(f"params file {source}: unknown field(s) {names}; valid "
                         f"{where + ' ' if where else ''}fields: {', '.join(valid)}")
    kwargs: dict[str, Any] = {}
    hints = field_types(cls)
    for name, value in data.items():
        key = f"{where}.{name}" if where else name
        ref = getattr(default, name)
        if is_dataclass(ref):
            kwargs[name] = _build(type(ref), value, key, source)
            continue
        try:  # YAML values are already typed: strings are not parsed as numbers
            kwargs[name] = convert(value, hints[name], key, parse_text=False)
        except OverrideError as exc:
            raise ValueError(f"params file {source}: {exc}") from None
    try:
        return replace(default, **kwargs)
    except ValueError as exc:
        raise ValueError(f"params file {source}: {exc}") from None


def parse_params(text: str, source: str = "<text>") -> SimParams:
    """SimParams from YAML text (see the module docstring); ValueError names the bad field and ``source``."""
    return _from_data(parse_yaml_mapping(text, f"params file {source}", _EXPECTED), source)


def _from_data(data: dict | None, source: str) -> SimParams:
    if data is None:
        raise ValueError(f"params file {source} is empty; write the parameters to change (see "
                         "`jugglerl sysid params` for a full file)")
    return _build(SimParams, data, "", source)


def load_params(path: str | Path) -> SimParams:
    """Read and validate a parameter file. FileNotFoundError if absent, ValueError if invalid."""
    return _from_data(read_yaml_mapping(path, "params file", _EXPECTED), str(path))
