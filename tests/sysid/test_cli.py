"""`jugglerl sysid ...` end to end: synth -> fit -> calibrated parameter file -> loadable by the task."""

from __future__ import annotations

import json

import pytest

from jugglerl.cli import main
from jugglerl.params_file import load_params
from jugglerl.registry import make_task


@pytest.mark.slow
def test_workflow_from_logs_to_a_calibrated_file(tmp_path, capsys):
    d = tmp_path
    assert main(["sysid", "params", "--preset", "twin", "--out", str(d / "base.yaml")]) == 0
    for kind, n in (("hover", "2"), ("step", "2"), ("drop", "40"), ("throw", "4")):
        assert main(["sysid", "synth", kind, "--segments", n, "--seed", "3", "--out", str(d / f"{kind}.csv")]) == 0
    cal = str(d / "cal.yaml")
    assert main(["sysid", "thrust", "--log", str(d / "hover.csv"), "--step-log", str(d / "step.csv"),
                 "--params", str(d / "base.yaml"), "--out", cal]) == 0
    assert main(["sysid", "restitution", "--log", str(d / "drop.csv"), "--params", cal, "--out", cal,
                 "--plot", str(d / "heat.png"), "--min-bounces", "20"]) == 0
    assert main(["sysid", "drag", "--log", str(d / "throw.csv"), "--params", cal, "--out", cal,
                 "--json", str(d / "drag.json")]) == 0
    out = capsys.readouterr().out
    assert "k_f = " in out and "T_m = " in out and "sweet-spot radius" in out and "C_d = " in out
    sim = load_params(cal)
    base = load_params(d / "base.yaml")
    assert abs(sim.quad.k_f / base.quad.k_f - 1) < 0.02
    assert abs(sim.ball.drag_coefficient / base.ball.drag_coefficient - 1) < 0.15  # half the throws of the test
    assert (d / "heat.png").is_file() and json.loads((d / "drag.json").read_text())["tracks"] == 4
    text = (d / "cal.yaml").read_text()
    assert "# sysid thrust" in text and "# sysid restitution" in text and "# sysid drag" in text  # history kept
    assert make_task("twin", cal).sim == sim


def test_bad_logs_exit_2_with_the_reason(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,ball_x,ball_y,ball_z\n0.0,0,0,1\n0.5,0,0,1\n0.2,0,0,1\n")
    assert main(["sysid", "drag", "--log", str(bad)]) == 2
    assert "not strictly increasing at data row 3" in capsys.readouterr().err
    balls = tmp_path / "balls.csv"
    balls.write_text("t,ball_x,ball_y,ball_z\n0.0,0,0,1\n0.1,0,0,1\n")
    assert main(["sysid", "thrust", "--log", str(balls)]) == 2
    assert "lacks column(s) throttle, quad_z" in capsys.readouterr().err
    assert main(["sysid", "restitution", "--log", str(tmp_path / "none.csv")]) == 2
    assert "--log " in (err := capsys.readouterr().err) and "none.csv: log not found" in err
