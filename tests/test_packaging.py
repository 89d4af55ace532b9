"""Package metadata is ready for an index, and every declared dependency is used.

(The wheel itself is built, installed alone into a fresh venv and run by ``.ci/wheel_check`` in CI.)
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

REPO = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]

IMPORT_NAME = {"rsl-rl-lib": "rsl_rl", "imageio-ffmpeg": "imageio_ffmpeg", "pillow": "PIL", "pyyaml": "yaml"}
"""Distribution name -> module name where they differ."""

INDIRECT = {"tensorboard": "rsl_rl's default logger writes through torch.utils.tensorboard"}
"""Dependencies jugglerl needs without importing them itself."""


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].strip().lower()


def test_metadata_for_an_index():
    for key in ("name", "description", "readme", "license", "requires-python", "classifiers", "keywords"):
        assert PROJECT.get(key), f"pyproject [project] lacks {key}"
    assert "version" in PROJECT["dynamic"]
    assert (REPO / "LICENSE").read_text().startswith("MIT License")
    assert PROJECT["scripts"]["jugglerl"] == "jugglerl.cli:main"


@pytest.mark.parametrize("requirement", PROJECT["dependencies"])
def test_every_dependency_is_imported(requirement):
    name = _name(requirement)
    if name in INDIRECT:
        return
    module = IMPORT_NAME.get(name, name.replace("-", "_"))
    pattern = re.compile(rf"^\s*(import|from)\s+{re.escape(module)}\b", re.M)
    used = [p for p in (REPO / "src").rglob("*.py") if pattern.search(p.read_text())]
    assert used, f"{name} is declared in pyproject.toml but never imported under src/"
