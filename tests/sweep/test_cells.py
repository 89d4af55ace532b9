"""Cells: their commands, the cache (a finished cell is never run again), failures, shared cells."""

from __future__ import annotations

import json

from jugglerl.cli import main
from jugglerl.sweep.runners import SweepConfig, run_sweep
from tests.sweep.conftest import TINY_GRID, calls, write_grid


def _sweep(grid, out, launcher) -> int:
    return main(["sweep", str(grid), "--out", str(out), "--launcher", launcher, "--workers", "2", "--no-progress"])


def test_cells_run_once_and_a_rerun_hits_the_cache(tmp_path, fake_launcher, fake_log, capsys):
    grid, out = write_grid(tmp_path), tmp_path / "out"
    assert _sweep(grid, out, fake_launcher) == 0
    first = calls(fake_log)
    # 6 cells; 'w/o LCP' reuses the training of 'full' (same seed): 4 training runs, 6 evals, 6 experiments
    assert sorted(c.split()[0] for c in first).count("train") == 4
    assert [c.split()[0] for c in first].count("eval") == 6 and [c.split()[0] for c in first].count("experiment") == 6
    text = capsys.readouterr().out
    assert "6 cells: 0 cached, 6 run, 0 failed" in text
    table = json.loads((out / "tiny.json").read_text())
    assert [r["row"] for r in table["rows"]] == ["full", "w/o r_xy", "w/o LCP"]
    assert all(r["done"] == 2 for r in table["rows"])
    assert (out / "tiny.md").read_text() in text

    fake_log.unlink()
    assert _sweep(grid, out, fake_launcher) == 0
    assert calls(fake_log) == []  # nothing ran again
    assert "6 cells: 6 cached, 0 run, 0 failed" in capsys.readouterr().out
    assert json.loads((out / "tiny.json").read_text()) == table


def test_a_cell_records_its_exact_commands(tmp_path, fake_launcher, fake_log):
    out = tmp_path / "out"
    outcome = run_sweep(SweepConfig(grid=write_grid(tmp_path), out=out, workers=1,
                                    launcher=tuple(fake_launcher.split()), show_progress=False))
    plan = next(p for p in outcome.plans if p.row == "w/o LCP" and p.seed == 1)
    result = json.loads((out / "cells" / plan.key / "result.json").read_text())
    train, ev, exp = result["commands"]
    assert train.startswith("jugglerl train --preset real --envs 64 --seed 1 --threads 1 --device cpu --iterations 1 "
                            "--task episode_length=250 --out ")
    assert ev.startswith(f"jugglerl eval --checkpoint {out.resolve()}/runs/{plan.train_key}/policy.pt --preset real "
                         "--episodes 2 --seconds 2.0 --seed 0 --threads 1")
    assert exp.startswith("jugglerl experiment real-world")
    assert f"--twin {out.resolve()}/cells/{plan.key}/twin.yaml" in exp
    assert "kind: baseline" in (out / "cells" / plan.key / "twin.yaml").read_text()
    assert result["train_reused"] in (True, False) and result["experiment"]["fixed"]["mean"] > 0


def test_identical_cells_of_two_grids_share_results(tmp_path, fake_launcher, fake_log):
    out = tmp_path / "out"
    assert _sweep(write_grid(tmp_path), out, fake_launcher) == 0
    fake_log.unlink()
    other = TINY_GRID.replace("name: tiny", "name: other").replace("{name: full, paper: 311.0}", "{name: base}")
    other = other.replace("seeds: [0, 1]", "seeds: [1, 2]")
    assert _sweep(write_grid(tmp_path, other, "other.yaml"), out, fake_launcher) == 0
    ran = calls(fake_log)
    assert len([c for c in ran if c.startswith("eval")]) == 3  # only seed 2's three cells are new


def test_a_failed_cell_is_reported_and_run_again(tmp_path, fake_launcher, fake_log, capsys):
    grid, out = write_grid(tmp_path), tmp_path / "out"
    broken = fake_launcher + " --no-such-command"  # every command fails
    assert _sweep(grid, out, broken) == 1
    captured = capsys.readouterr()
    assert "6 cells: 0 cached, 6 run, 6 failed" in captured.out and "'jugglerl" in captured.err
    assert list((out / "cells").glob("*/error.json")) and not list((out / "cells").glob("*/result.json"))
    assert _sweep(grid, out, fake_launcher) == 0
    assert len(list((out / "cells").glob("*/result.json"))) == 6


def test_cached_writes_the_table_so_far_and_runs_nothing(tmp_path, fake_launcher, fake_log, capsys):
    grid, out = write_grid(tmp_path), tmp_path / "out"
    assert _sweep(grid, out, fake_launcher) == 0
    full = json.loads((out / "tiny.json").read_text())
    plans = run_sweep(SweepConfig(grid=grid, out=out, cached_only=True, show_progress=False)).plans
    lost = [p for p in plans if p.row == "w/o r_xy" and p.seed == 1][0]
    (out / "cells" / lost.key / "result.json").unlink()  # as if the grid had not got there yet
    fake_log.unlink()
    argv = ["sweep", str(grid), "--out", str(out), "--launcher", fake_launcher, "--cached", "--no-progress"]
    assert main(argv) == 0
    assert calls(fake_log) == []
    assert "6 cells: 5 cached, 0 run, 0 failed, 1 not run (--cached)" in capsys.readouterr().out
    rows = {r["row"]: r for r in json.loads((out / "tiny.json").read_text())["rows"]}
    assert rows["w/o r_xy"]["done"] == 1 and rows["full"] == full["rows"][0]
    assert "| w/o r_xy | 1/2 |" in (out / "tiny.md").read_text()
