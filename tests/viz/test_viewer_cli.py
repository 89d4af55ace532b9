"""play --html, view and eval --html/--pick from the command line."""

from __future__ import annotations

import json
import re

from jugglerl.cli import main


def _episodes(page: str) -> list[dict]:
    m = re.search(r'<script type="application/json" id="jugglerl-data">(.*?)</script>', page, flags=re.S)
    return json.loads(m.group(1))["episodes"]


def test_play_html_then_view(tmp_path, capsys):
    page = tmp_path / "juggle.html"
    assert main(["play", "--no-video", "--seconds", "2", "--out", str(tmp_path / "p"), "--html", str(page)]) == 0
    eps = _episodes(page.read_text())
    assert len(eps) == 1 and eps[0]["n"] == 101 and eps[0]["preset"] == "real"
    npz = tmp_path / "p" / "trajectory.npz"
    assert main(["view", str(npz), str(npz), "--out", str(tmp_path / "v.html")]) == 0
    assert [e["ball_pos"] for e in _episodes((tmp_path / "v.html").read_text())] == [eps[0]["ball_pos"]] * 2
    capsys.readouterr()
    (tmp_path / "junk.npz").write_text("x")
    assert main(["view", str(tmp_path / "junk.npz")]) == 2
    assert "not a trajectory" in capsys.readouterr().err


def test_eval_html_picks(tmp_path, capsys):
    page = tmp_path / "e.html"
    assert main(["eval", "--episodes", "3", "--seconds", "2", "--html", str(page), "--pick", "best", "2",
                 "--json", str(tmp_path / "e.json")]) == 0
    hits = json.loads((tmp_path / "e.json").read_text())["successful_hits"]
    eps = _episodes(page.read_text())
    assert eps[0]["label"].startswith("best: ") and eps[0]["successful_hits"] == max(hits)
    assert "warning" not in capsys.readouterr().out
    assert main(["eval", "--episodes", "2", "--seconds", "1", "--html", str(page), "--pick", "nine"]) == 2


def test_report_rejects_unknown_experiment(tmp_path, capsys):
    assert main(["report", "--only", "nope", "--out", str(tmp_path)]) == 2
    assert "choose from eval, replays, heights" in capsys.readouterr().err
    assert main(["report", "--list"]) == 0
    assert "sysid" in capsys.readouterr().out
