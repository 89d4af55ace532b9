"""One cell of the real CLI end to end: train 1 iteration of 64 envs, eval 2 x 2 s, the twin 1 trial x 2 s."""

from __future__ import annotations

import json
import shlex

import pytest

from jugglerl.cli import main
from tests.sweep.conftest import write_grid

REAL_GRID = """\
name: real-tiny
base:
  preset: real
  envs: 64
  iterations: 1
  set: [compile_update=false, compile_act=false, compiled_physics=false, compiled_task=false]
eval: {episodes: 2, seconds: 2}
experiment: {trials: 1, cap: 2}
seeds: [0]
"""


@pytest.mark.slow
def test_one_real_cell_and_its_recorded_eval_command(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(write_grid(tmp_path, REAL_GRID)), "--out", str(out), "--no-progress"]) == 0
    (cell,) = (out / "cells").iterdir()
    result = json.loads((cell / "result.json").read_text())
    assert result["row"] == "base" and result["eval"]["episodes"] == 2
    assert result["experiment"]["fixed"]["trials"] == [result["experiment"]["fixed"]["mean"]]
    assert (out / "runs" / result["train_key"] / "sweep-train.json").is_file()
    recorded = json.loads((cell / "eval.json").read_text())
    # the recorded command, run again, gives the same numbers
    argv = shlex.split(result["commands"][1])[1:]
    argv[argv.index("--json") + 1] = str(tmp_path / "again.json")
    assert main(argv) == 0
    again = json.loads((tmp_path / "again.json").read_text())
    assert {k: v for k, v in again.items() if k != "wall_s"} == {k: v for k, v in recorded.items() if k != "wall_s"}
    capsys.readouterr()
    assert main(["sweep", str(tmp_path / "grid.yaml"), "--out", str(out), "--no-progress"]) == 0
    assert "1 cell: 1 cached, 0 run, 0 failed" in capsys.readouterr().out
