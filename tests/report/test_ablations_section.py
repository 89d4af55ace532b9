"""The report's ``ablations`` section: the full report renders a finished run's results and never starts the
grid; without results it says how to make them."""

from __future__ import annotations

import json

import pytest

from jugglerl.report import builtin
from jugglerl.report.experiment import RunContext
from tests.sweep.test_ablations import synthetic


@pytest.fixture
def no_sweep(monkeypatch):
    import jugglerl.sweep.cells
    import jugglerl.sweep.runners

    def tripwire(*args, **kwargs):
        raise AssertionError("the full report launched the ablation grid")

    monkeypatch.setattr(jugglerl.sweep.runners, "run_sweep", tripwire)
    monkeypatch.setattr(jugglerl.sweep.cells, "run_job", tripwire)


def test_without_results_it_says_how_to_make_them(tmp_path, monkeypatch, no_sweep):
    monkeypatch.chdir(tmp_path)
    cfg = builtin.ABLATIONS.config(quick=False)
    result = builtin.run_ablations(cfg, RunContext(folder=tmp_path / "entry", quick=False))
    assert "jugglerl experiment ablations" in result["missing"] and "8 CPU-hours" in result["missing"]
    assert "runs/ablations/ablations.json" in result["missing"]
    assert builtin.ABLATIONS.fingerprint(cfg) is None


def test_renders_a_finished_run(tmp_path, monkeypatch, no_sweep):
    monkeypatch.chdir(tmp_path)
    src = tmp_path / "runs" / "ablations" / "ablations.json"
    src.parent.mkdir(parents=True)
    src.write_text(json.dumps(synthetic()))
    cfg = builtin.ABLATIONS.config(quick=False)
    folder = tmp_path / "entry"
    folder.mkdir()
    result = builtin.run_ablations(cfg, RunContext(folder=folder, quick=False))
    assert result["command"] == "jugglerl experiment ablations --results runs/ablations/ablations.json"
    assert "| full recipe | nothing | 3/3 | 376.7 ± 25.2 | 311 ± 86.7 |" in result["markdown"]
    assert [f["file"] for f in result["figures"]] == ["ablations_curves.png", "ablations_trials.png"]
    assert all((folder / f["file"]).is_file() for f in result["figures"])
    assert builtin.ABLATIONS.fingerprint(cfg)[0] == "runs/ablations/ablations.json"  # a new file: a new key


def test_quick_runs_the_tiny_grid(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(builtin, "run_cli", lambda argv, **kw: calls.append(argv))
    result = builtin.run_ablations(builtin.ABLATIONS.config(quick=True), RunContext(folder=tmp_path, quick=True))
    assert calls == [["experiment", "ablations", "--quick", "--out", str(tmp_path), "--no-progress"]]
    assert result["command"] == "jugglerl experiment ablations --quick"
