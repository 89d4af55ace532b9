"""The report's modules import one another one way only (no circle among ``jugglerl.report.*``)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import jugglerl.report

PACKAGE = "jugglerl.report"
FOLDER = Path(jugglerl.report.__file__).parent


def imported_modules(path: Path, package: str) -> set[str]:
    """Modules of ``package`` that the file imports anywhere (top level or inside functions)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            if node.module == package:  # ``from jugglerl.report import paper`` imports a module
                found.update(f"{package}.{a.name}" for a in node.names if (FOLDER / f"{a.name}.py").is_file())
    return {m for m in found if m.startswith(package + ".")}


def test_report_modules_form_no_import_cycle():
    graph = {f"{PACKAGE}.{p.stem}": imported_modules(p, PACKAGE) for p in FOLDER.glob("*.py") if p.stem != "__init__"}
    assert graph[f"{PACKAGE}.registry"] >= {f"{PACKAGE}.builtin", f"{PACKAGE}.experiment"}  # the walk sees imports
    state: dict[str, str] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            assert state.get(nxt) != "open", f"import cycle: {' -> '.join([*path, node, nxt])}"
            if nxt not in state:
                visit(nxt, [*path, node])
        state[node] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [])


def test_each_report_module_imports_fresh():
    """Each module imports on its own in a fresh interpreter (no module needs another imported first)."""
    for p in sorted(FOLDER.glob("*.py")):
        name = PACKAGE if p.stem == "__init__" else f"{PACKAGE}.{p.stem}"
        run = subprocess.run([sys.executable, "-c", f"import {name}"], capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, f"import {name}: {run.stderr.strip().splitlines()[-1:]}"
