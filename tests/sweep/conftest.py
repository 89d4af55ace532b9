"""Shared pieces of the sweep tests: a stand-in jugglerl CLI and a small grid."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import pytest

FAKE = Path(__file__).with_name("fake_jugglerl.py")

TINY_GRID = """\
name: tiny
base:
  preset: real
  envs: 64
  iterations: 1
  task: [episode_length=250]
eval: {episodes: 2, seconds: 2}
experiment: {trials: 1, cap: 2}
seeds: [0, 1]
axes:
  ablation:
    - {name: full, paper: 311.0}
    - {name: w/o r_xy, task: [rewards.xy=0], paper: fail}
    - {name: w/o LCP, twin: {transport: {kind: baseline}}, paper: 200.2}
"""
"""3 rows x 2 seeds; 'w/o LCP' trains what 'full' trains."""


@pytest.fixture
def fake_launcher() -> str:
    """``--launcher`` text that runs the stand-in CLI."""
    return shlex.join([sys.executable, str(FAKE)])


@pytest.fixture
def fake_log(tmp_path, monkeypatch) -> Path:
    """File the stand-in CLI appends each call to (one 'COMMAND FOLDER' line)."""
    log = tmp_path / "calls.log"
    monkeypatch.setenv("FAKE_JUGGLERL_LOG", str(log))
    return log


def write_grid(folder: Path, text: str = TINY_GRID, name: str = "grid.yaml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def calls(log: Path) -> list[str]:
    return log.read_text().splitlines() if log.is_file() else []
