"""``jugglerl experiment ablations``: the quick grid derived from the shipped one, the results document, the
table, its computed ordering and figures from a synthetic document, --results rendering only, CLI errors."""

from __future__ import annotations

import json
import shutil
import statistics
from dataclasses import replace

import pytest

from jugglerl.cli import main
from jugglerl.sweep import ablations
from jugglerl.sweep.ablations import (
    FORMAT,
    VERSION,
    ablation_results,
    markdown,
    ordering,
    quick_grid,
    shipped_grid_path,
    spearman,
    value_kind,
)
from jugglerl.sweep.grid import expand, load_grid, rows

ROWS = [  # name, kind, overrides, paper, paper_std, per-seed mean hits
    ("full recipe", "full", [], 311.0, 86.7, [400.0, 350.0, 380.0]),
    ("w/o r_xy", "reward", ["rewards.xy=0"], "fail", None, [0.0, 0.2, 0.0]),
    ("w/o r_yaw", "reward", ["rewards.spin=0"], "fail", None, [3.0, 0.0, 0.0]),
    ("w/o r_rpos", "reward", ["rewards.rpos=0"], 58.7, 52.2, [80.0, 60.0, 40.0]),
    ("w/o H-Pos DR", "dr", ["dr.ball_xy=", "dr.quad_xy="], 0.5, 0.6, [2.0, 1.0, 0.0]),
    ("w/o Rest. DR", "dr", ["dr.restitution="], 6.8, 5.2, [50.0, 30.0, 10.0]),
    ("w/o LCP", "twin", ["twin.transport.kind=baseline"], 200.2, 186.8, [300.0, 250.0, 200.0]),
]


def _stat(values: list[float]) -> dict:
    return {"mean": statistics.fmean(values), "std": statistics.stdev(values), "values": values}


def synthetic(rows_=ROWS) -> dict:
    """An ablations results document with made-up numbers (no training)."""
    out = []
    for name, kind, overrides, paper, std, means in rows_:
        cells = [{"seed": s, "trials": [int(m), int(m) + 1],
                  "curve": {"iteration": [1, 2, 3], "hits": [None, m / 2, m]}}
                 for s, m in zip((21, 22, 23), means, strict=True)]
        out.append({"row": name, "kind": kind, "overrides": overrides, "seeds": [21, 22, 23], "done": 3, "failed": 0,
                    "paper": paper, "paper_std": std, "twin_hits": _stat(means),
                    "sim_hits": _stat([m / 3 for m in means]), "sim_survival": _stat([0.9, 0.95, 1.0]),
                    "cells": cells})
    return {"format": FORMAT, "version": VERSION, "grid": "ablations", "quick": False, "experiment": "real-world",
            "setting": "fixed", "iterations": 840, "seeds": [21, 22, 23], "trials": 10, "rows": out}


def test_quick_grid_is_derived_from_the_shipped_file():
    shipped = load_grid(shipped_grid_path())
    quick = quick_grid(shipped)
    full, reward = quick.axes[0][1]
    original = {v.name: v for v in shipped.axes[0][1]}
    assert value_kind(full) == "full" and value_kind(reward) == "reward"
    assert full == original[full.name] and reward == original[reward.name]  # the same rows, the same overrides
    assert (full.name, reward.name) == ("full recipe", "w/o r_xy")
    assert quick.seeds == shipped.seeds[:1] and quick.base.iterations <= 5 and quick.base.envs == 64
    assert quick.base.preset == shipped.base.preset and quick.base.set == shipped.base.set
    assert quick.base.task == shipped.base.task and quick.base.twin == shipped.base.twin
    assert quick.experiment.name == shipped.experiment.name and quick.experiment.setting == shipped.experiment.setting
    assert quick.experiment.trials == 1 and quick.eval.episodes <= 2 and quick.name == "ablations-quick"
    assert quick.base.cell_cpus == 1  # both cells at once on a 2-core machine
    cells = expand(quick)
    assert [c.row.name for c in cells] == ["full recipe", "w/o r_xy"]
    assert cells[1].training.task.rewards.xy == 0 and cells[0].training.train.recipe == "tilt"


def test_value_kinds_of_the_shipped_rows():
    kinds = {v.name: value_kind(v) for v in load_grid(shipped_grid_path()).axes[0][1]}
    assert kinds == {"full recipe": "full", "w/o r_xy": "reward", "w/o r_yaw": "reward", "w/o r_rpos": "reward",
                     "w/o r_contact": "reward", "w/o r_smooth": "reward", "w/o H-Pos DR": "dr", "w/o Rest. DR": "dr",
                     "w/o Hgt. DR": "dr", "w/o LCP": "twin"}


def test_table_and_ordering_from_a_synthetic_document():
    doc = synthetic()
    md = markdown(doc)
    lines = md.splitlines()
    assert "| full recipe | nothing | 3/3 | 376.7 ± 25.2 | 311 ± 86.7 | 125.6 ± 8.4 | 95 ± 5 % |" in lines
    assert "| w/o r_xy | `rewards.xy=0` | 3/3 | 0.1 ± 0.1 (fail) | fail |" in md  # below FAIL_HITS, the paper's 'fail'
    assert "| w/o LCP | `twin.transport.kind=baseline` | 3/3 | 250.0 ± 50.0 | 200.2 ± 186.8 |" in md
    claims = {c["claim"].split(" (")[0]: c for c in ordering(doc)["claims"]}
    assert claims["rows below the full recipe"]["ours"] == "6/6" and claims["rows below the full recipe"]["agrees"]
    fail = claims["the paper's failing reward rows"]
    assert fail["ours"] == "1/2 (w/o r_xy)" and fail["paper"] == "2/2" and not fail["agrees"]  # r_yaw: 1.0 hit
    dr = claims["the DR rows collapse"]
    assert dr["ours"].startswith("2/2") and dr["paper"] == "2/2" and dr["agrees"]
    assert "**Ordering (computed from the numbers).** Rows below the full recipe: ours 6/6, paper 6/6" in md


def test_ordering_follows_the_numbers():
    """A DR row that keeps most of the full recipe's hits, a row above the full recipe: the line says so."""
    changed = [r if r[0] != "w/o Rest. DR" else (*r[:5], [300.0, 310.0, 320.0]) for r in ROWS]
    changed = [r if r[0] != "w/o r_rpos" else (*r[:5], [500.0, 500.0, 500.0]) for r in changed]
    order = ordering(synthetic(changed))
    claims = {c["claim"].split(" (")[0]: c for c in order["claims"]}
    assert claims["rows below the full recipe"]["ours"] == "5/6 (not: w/o r_rpos)"
    assert not claims["rows below the full recipe"]["agrees"]
    assert claims["the DR rows collapse"]["ours"].startswith("1/2") and not claims["the DR rows collapse"]["agrees"]
    assert "unlike the paper" in order["line"]
    empty = synthetic()
    empty["rows"] = [dict(r, twin_hits=None, done=0) for r in empty["rows"]]
    assert ordering(empty)["line"] == "No finished rows to order yet."
    assert "| full recipe | nothing | 0/3 | – | 311 ± 86.7 |" in markdown(empty)


def test_spearman():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert spearman([1, 2, 2, 3], [1, 2, 3, 4]) == pytest.approx(0.9486832980505138)  # ties: average ranks
    assert spearman([1, 2], [1, 2]) is None and spearman([1, 1, 1], [1, 2, 3]) is None


def test_figures_from_a_synthetic_document(tmp_path):
    from jugglerl.sweep.ablation_plots import write_figures

    doc = synthetic()
    doc["rows"][1]["cells"] = []  # a row without finished cells still gets its panel
    files = write_figures(doc, tmp_path)
    assert [f.name for f in files] == ["ablations_curves.png", "ablations_trials.png"]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000


def test_results_renders_only(tmp_path, monkeypatch, capsys):
    import jugglerl.sweep.cells
    import jugglerl.sweep.runners

    def tripwire(*args, **kwargs):
        raise AssertionError("--results launched the sweep")

    monkeypatch.setattr(jugglerl.sweep.runners, "run_sweep", tripwire)
    monkeypatch.setattr(jugglerl.sweep.cells, "run_job", tripwire)
    src = tmp_path / "in" / "ablations.json"
    src.parent.mkdir()
    src.write_text(json.dumps(synthetic()))
    before = src.read_text()
    assert main(["experiment", "ablations", "--results", str(src), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "# Ablations: the shipped grid, 840 iterations, seeds 21, 22, 23" in printed
    assert "Ordering (computed from the numbers)" in printed
    assert sorted(p.name for p in src.parent.iterdir()) == ["ablations.json", "ablations.md", "ablations_curves.png",
                                                           "ablations_trials.png"]
    assert src.read_text() == before  # the file it renders from, left as it was
    out = tmp_path / "out"
    assert main(["experiment", "ablations", "--results", str(src), "--out", str(out), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out.split("\n# Ablations")[0])
    assert doc["ordering"] == ordering(synthetic()) and (out / "ablations.json").is_file()


@pytest.mark.parametrize(("argv", "expected"), [
    (["--results", "{missing}"], "--results {missing}: results file not found"),
    (["--results", "{sweep_table}"], "not an ablations results file (a plain 'jugglerl sweep' table?)"),
    (["--results", "{not_json}"], "not a JSON file"),
    (["--results", "{results}", "--quick"], "--results renders a results file and runs nothing; leave out --quick"),
    (["--results", "{results}", "--workers", "2"], "leave out --workers"),
    (["--results", "{results}", "--cached"], "leave out --cached"),
    (["--cached", "--workers", "2"], "--cached runs nothing; leave out --workers"),
    (["--trials", "3"], "--trials is not for 'jugglerl experiment ablations'"),
    (["--checkpoint", "x.pt"], "--checkpoint is not for 'jugglerl experiment ablations'"),
    (["--axes", "dropout_pct"], "--axes is not for 'jugglerl experiment ablations'"),
    (["--workers", "0"], "--workers must be 1 to 1024"),
    (["--ray", "not an address"], "--ray must be 'auto' or a cluster address"),
])
def test_cli_errors(argv, expected, tmp_path, monkeypatch, capsys):
    import jugglerl.sweep.runners

    monkeypatch.setattr(jugglerl.sweep.runners, "run_sweep", lambda *a, **k: pytest.fail("the sweep started"))
    monkeypatch.chdir(tmp_path)
    files = {"missing": tmp_path / "none.json", "sweep_table": tmp_path / "table.json",
             "not_json": tmp_path / "bad.json", "results": tmp_path / "ok.json"}
    files["sweep_table"].write_text(json.dumps({"grid": "ablations", "rows": []}))
    files["not_json"].write_text("{")
    files["results"].write_text(json.dumps(synthetic()))
    argv = [a.format(**files) for a in argv]
    expected = expected.format(**files)
    before = sorted(tmp_path.iterdir())
    assert main(["experiment", "ablations", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jugglerl experiment: error: ") and expected in err[0], err
    assert sorted(tmp_path.iterdir()) == before


@pytest.mark.parametrize("flag", [["--quick"], ["--workers", "2"], ["--ray", "auto"], ["--results", "x.json"],
                                  ["--cached"]])
def test_ablation_flags_are_only_for_ablations(flag, capsys):
    assert main(["experiment", "real-world", *flag]) == 2
    assert f"{flag[0]} is only for 'jugglerl experiment ablations'" in capsys.readouterr().err


def test_results_document_from_a_quick_sweep_with_a_stand_in_cli(tmp_path, fake_launcher, fake_log):
    """The quick grid through the sweep library, the stand-in CLI in place of train/eval/experiment."""
    from jugglerl.sweep.runners import SweepConfig, run_sweep

    grid = quick_grid(load_grid(shipped_grid_path()))
    cfg = SweepConfig(grid=shipped_grid_path(), out=tmp_path, launcher=tuple(fake_launcher.split()),
                      show_progress=False)
    doc = ablation_results(run_sweep(cfg, grid), quick=True)
    assert [r["row"] for r in doc["rows"]] == [r.name for r in rows(grid)] == ["full recipe", "w/o r_xy"]
    full, xy = doc["rows"]
    assert full["kind"] == "full" and xy["kind"] == "reward" and xy["overrides"] == ["rewards.xy=0"]
    assert full["paper"] == 311.0 and full["paper_std"] == 86.7 and xy["paper"] == "fail"
    assert full["cells"][0]["seed"] == 34 and full["cells"][0]["trials"] == [1]
    curve = full["cells"][0]["curve"]
    assert curve["iteration"] == [1, 2, 3] and curve["hits"][0] is None and curve["hits"][2] > 0
    assert doc["quick"] and doc["iterations"] == grid.base.iterations and doc["ordering"]["claims"]
    assert "# Ablations: the quick grid, 3 iterations, seed 34 (a pipeline check" in markdown(doc)
    assert len(fake_log.read_text().splitlines()) == 6  # 2 cells x (train, eval, experiment)
    again = ablation_results(run_sweep(cfg, grid), quick=True)  # all cached now
    assert again == doc and len(fake_log.read_text().splitlines()) == 6
    shutil.rmtree(tmp_path / "runs")  # the cells' result.json alone carry a finished grid (curves included)
    assert ablation_results(run_sweep(replace(cfg, cached_only=True), grid), quick=True) == doc
    empty = ablation_results(run_sweep(replace(cfg, out=tmp_path / "none", cached_only=True), grid), quick=True)
    assert [r["done"] for r in empty["rows"]] == [0, 0] and len(fake_log.read_text().splitlines()) == 6


def test_quick_needs_a_full_and_a_reward_row(tmp_path):
    from tests.sweep.conftest import TINY_GRID, write_grid

    grid = load_grid(write_grid(tmp_path, TINY_GRID.replace("rewards.xy=0", "dr.ball_xy=")))
    with pytest.raises(ValueError, match="a reward ablation row"):
        quick_grid(grid)
    assert ablations.KINDS == ("full", "reward", "dr", "twin", "other")


@pytest.mark.slow
def test_quick_end_to_end(tmp_path):
    """``jugglerl experiment ablations --quick``: 2 cells trained, evaluated and flown for real (~1-2 min)."""
    out = tmp_path / "quick"
    assert main(["experiment", "ablations", "--quick", "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "ablations.json").read_text())
    assert [r["row"] for r in doc["rows"]] == ["full recipe", "w/o r_xy"] and doc["quick"]
    assert all(r["done"] == 1 and r["cells"][0]["curve"]["iteration"] for r in doc["rows"])
    assert (out / "ablations_curves.png").is_file() and (out / "ablations_trials.png").is_file()
