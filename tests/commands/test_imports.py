"""A command module imports no other command module: what they share is in ``jugglerl.commands.options``."""

from __future__ import annotations

import ast
from pathlib import Path

import jugglerl.commands

FOLDER = Path(jugglerl.commands.__file__).parent
SHARED = {"jugglerl.commands.options"}
"""The one module of jugglerl.commands that command modules may import."""


def command_imports(path: Path) -> set[str]:
    """Every ``jugglerl.commands`` module (or the package itself) the file imports, at any depth."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative imports resolve inside jugglerl.commands
                base = "jugglerl.commands" if node.level == 1 else "jugglerl"
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            found.add(module)
            if module == "jugglerl.commands":
                found.update(f"{module}.{a.name}" for a in node.names if (FOLDER / f"{a.name}.py").is_file())
    return {m for m in found if m == "jugglerl.commands" or m.startswith("jugglerl.commands.")}


def test_no_command_module_imports_another():
    modules = sorted(p for p in FOLDER.glob("*.py") if p.stem != "__init__")
    assert {p.stem for p in modules} >= {"train", "eval", "compare", "deploy", "experiment", "options"}
    bad = {p.stem: sorted(command_imports(p) - SHARED - {f"jugglerl.commands.{p.stem}"}) for p in modules}
    assert {k: v for k, v in bad.items() if v} == {}


def test_the_check_sees_such_an_import(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("def run():\n    from jugglerl.commands.eval import run\n    from jugglerl.commands import play\n"
                 "    from jugglerl.commands import options\n    from . import view\n")
    assert command_imports(f) == {"jugglerl.commands", "jugglerl.commands.eval", "jugglerl.commands.play",
                                  "jugglerl.commands.options", "jugglerl.commands.view"}
