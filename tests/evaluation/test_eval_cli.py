"""`jugglerl eval`: JSON keys, overrides and bad input."""

from __future__ import annotations

import json

import pytest

from jugglerl.cli import main
from jugglerl.commands.eval import build_task

KEYS = ("mean_successful_hits", "std_successful_hits", "min_successful_hits", "max_successful_hits",
        "survival_rate", "cycle_limited_max_hits", "mean_apex_error_m", "mean_contact_radius_m",
        "episodes", "seconds")


def test_eval_json_has_the_documented_keys(tmp_path):
    out = tmp_path / "e.json"
    assert main(["eval", "--episodes", "4", "--seconds", "3", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    for k in KEYS:
        assert k in d, k
    assert d["episodes"] == 4 and d["seconds"] == 3.0
    assert 0.0 <= d["survival_rate"] <= 1.0
    assert d["min_successful_hits"] <= d["mean_successful_hits"] <= d["max_successful_hits"]
    assert abs(d["cycle_limited_max_hits"] - 3.0 / 0.5711372) < 1e-3


def test_overrides_switch_randomisation_off():
    t = build_task("paper-sim", release_height=3.0, restitution=0.8, ball_mass=0.005)
    assert t.release_height == 3.0 and t.dr.ball_z == ()
    assert t.sim.racket.e_sweet == 0.8 and t.dr.restitution == ()
    assert t.sim.ball.mass == 0.005
    with pytest.raises(ValueError, match="release-height"):
        build_task("real", release_height=9.0)
    with pytest.raises(ValueError, match="e_sweet"):
        build_task("real", restitution=1.5)


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["eval", "--episodes", "0"]) == 2
    assert "episodes" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_text("garbage")
    assert main(["eval", "--checkpoint", str(bad)]) == 2
    assert "cannot read" in capsys.readouterr().err
