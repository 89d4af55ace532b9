"""`jugglerl eval`: JSON keys, overrides and bad input."""

from __future__ import annotations

import json

import pytest

from jugglerl.cli import main
from jugglerl.registry import make_task

KEYS = ("mean_successful_hits", "std_successful_hits", "min_successful_hits", "max_successful_hits",
        "survival_rate", "cycle_limited_max_hits", "mean_apex_error_m", "mean_contact_radius_m",
        "episodes", "seconds", "mean_apex_z_m", "apex_below_window", "apex_above_window", "apex_window_m")


def test_eval_json_has_the_documented_keys(tmp_path):
    out = tmp_path / "e.json"
    assert main(["eval", "--episodes", "4", "--seconds", "3", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    for k in KEYS:
        assert k in d, k
    assert d["episodes"] == 4 and d["seconds"] == 3.0
    assert 0.0 <= d["survival_rate"] <= 1.0
    assert d["min_successful_hits"] <= d["mean_successful_hits"] <= d["max_successful_hits"]
    assert abs(d["cycle_limited_max_hits"] - (3.0 / 0.5566757 + 0.5)) < 1e-3  # rise 0.38 m, first hit half a cycle
    assert d["fraction_of_cycle_limit"] == d["mean_successful_hits"] / d["cycle_limited_max_hits"]


def test_overrides_switch_randomisation_off():
    t = make_task("paper-sim", release_height=3.0, restitution=0.8, ball_mass=0.005)
    assert t.release_height == 3.0 and t.dr.ball_z == ()
    assert t.sim.racket.e_sweet == 0.8 and t.dr.restitution == ()
    assert t.sim.ball.mass == 0.005
    with pytest.raises(ValueError, match="release-height"):
        make_task("real", release_height=9.0)
    with pytest.raises(ValueError, match="e_sweet"):
        make_task("real", restitution=1.5)


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["eval", "--episodes", "0"]) == 2
    assert "episodes" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_text("garbage")
    assert main(["eval", "--checkpoint", str(bad)]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_losses_by_start_bins_every_episode_once():
    from jugglerl.evaluation.evaluate import EvalResult, losses_by_start

    base = dict(mean_successful_hits=0, std_successful_hits=0, min_successful_hits=0, max_successful_hits=0,
                survival_rate=0.5, cycle_limited_max_hits=1, fraction_of_cycle_limit=0, mean_apex_error_m=0,
                mean_contact_radius_m=0, mean_hits=0, mean_episode_s=0, episodes=4, seconds=1, preset="real",
                seed=0)
    r = EvalResult(**base, survived=[True, False, False, True], start_offset_m=[0.01, 0.13, 0.10, 0.02],
                   start_drop_height_m=[0.9, 0.5, 0.5, 0.7])
    rows = losses_by_start(r)
    assert sum(n for *_, n in rows) == 4 and sum(lost for *_, lost, _ in rows) == 2
    assert ("12-15 cm", "< 0.65 m", 1, 1) in rows and ("0-5 cm", ">= 0.8 m", 0, 1) in rows


def test_by_start_prints_and_json_has_per_episode_starts(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["eval", "--episodes", "6", "--seconds", "1", "--threads", "1", "--by-start", "--json", str(out)]) == 0
    assert "lost episodes by release condition" in capsys.readouterr().out
    d = json.loads(out.read_text())
    assert len(d["start_offset_m"]) == len(d["survived"]) == 6
    assert all(0.0 <= o <= 0.2 for o in d["start_offset_m"])  # paper DR: each of x, y within +-0.14
    assert all(0.3 <= h <= 1.2 for h in d["start_drop_height_m"])  # ball U[1.5, 2], drone U[0.9, 1.1]
