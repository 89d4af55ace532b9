"""``jugglerl bench --sweep``: the grid one job at a time, then in the pool, in fresh caches, and the ratio."""

from __future__ import annotations

import json

import pytest

from jugglerl.cli import main
from jugglerl.sweep.bench import bench_sweep
from tests.sweep.conftest import calls, write_grid

FOUR_CELLS = """\
name: four
base: {preset: real, envs: 64, iterations: 1, threads: 1, cpus: 1}
eval: {episodes: 2, seconds: 2}
experiment: {trials: 1, cap: 2}
seeds: [0, 1, 2, 3]
axes:
  recipe:
    - {name: shipped}
"""


def test_the_pool_of_two_takes_about_half_the_summed_seconds(tmp_path, fake_launcher, fake_log, monkeypatch):
    monkeypatch.setenv("FAKE_JUGGLERL_SLEEP", "1.0")  # a training run waits, off the CPU: the ratio is the pool's
    grid = write_grid(tmp_path, FOUR_CELLS)
    logs: list[str] = []
    rec = bench_sweep(grid, workers=2, launcher=fake_launcher.split(), root=tmp_path, log=logs.append)
    assert rec["cells"] == 4 and rec["workers"] == 2 and rec["cpus_per_cell"] == 1 and rec["tables_agree"]
    assert rec["summed_cell_s"] >= 4 * 1.0 and rec["sequential_wall_s"] >= rec["summed_cell_s"] - 0.1
    assert 0.4 < rec["pool_over_summed"] < 0.95 and rec["pool_wall_s"] < rec["sequential_wall_s"]
    # the two walls are rounded to 0.1 s, the ratio is not
    assert rec["pool_over_summed"] == pytest.approx(rec["pool_wall_s"] / rec["summed_cell_s"], rel=0.03)
    trains = [c for c in calls(fake_log) if c.startswith("train")]
    assert len(trains) == 1 + 4 + 4  # the warm-up trains the first seed only, then every cell twice
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith("jugglerl-bench-sweep-")] == []
    assert [line.split("]")[0] for line in logs[::2]] == ["[warm-up", "[sequential", "[pool"]


def test_cli_prints_the_ratio_and_writes_json_and_rejects_bad_input(tmp_path, capsys):
    assert main(["bench", "--sweep", str(tmp_path / "missing.yaml")]) == 2
    assert "grid file not found" in capsys.readouterr().err
    grid = write_grid(tmp_path, FOUR_CELLS)
    assert main(["bench", "--sweep", str(grid), "--workers", "0"]) == 2
    assert "--workers must be 1 to 1024" in capsys.readouterr().err
    assert main(["bench", "--sweep", str(grid), "--train"]) == 2
    assert "different benchmarks" in capsys.readouterr().err
    assert main(["bench", "--workers", "2"]) == 2
    assert "give --sweep too" in capsys.readouterr().err


def test_cli_runs_the_benchmark(tmp_path, capsys, monkeypatch):
    import jugglerl.sweep.bench as bench

    seen = {}

    def fake(grid, workers=None, log=print, **_):
        seen.update(grid=grid, workers=workers)
        return {"grid": "four", "cells": 4, "workers": 2, "cpus_per_cell": 1, "machine_cpus": 2,
                "sequential_wall_s": 10.0, "summed_cell_s": 10.0, "pool_wall_s": 5.5, "pool_over_summed": 0.55,
                "warmup_s": 3.0, "tables_agree": True, "platform": "x"}

    monkeypatch.setattr(bench, "bench_sweep", fake)
    grid = write_grid(tmp_path, FOUR_CELLS)
    out = tmp_path / "b.json"
    assert main(["bench", "--sweep", str(grid), "--workers", "2", "--json", str(out), "--no-progress"]) == 0
    assert seen == {"grid": grid, "workers": 2}
    assert "0.55 x the summed seconds" in capsys.readouterr().out
    assert json.loads(out.read_text())["pool_over_summed"] == 0.55
