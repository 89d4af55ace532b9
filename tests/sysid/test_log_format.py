"""The CSV log format: round trip, comments, empty cells, and errors that say what is wrong."""

from __future__ import annotations

import numpy as np
import pytest

from jugglerl.sysid.log_format import concat_logs, make_log, read_log, write_log


def _log():
    t = np.arange(5) / 120.0
    z = np.array([1.0, np.nan, 1.002, 1.003, 1.004])
    return make_log(t, {"quad_z": z, "throttle": np.full(5, 0.27), "extra": np.arange(5.0)}, comments=("hello",))


def test_round_trip_keeps_values_gaps_extra_columns_and_comments(tmp_path):
    path = write_log(tmp_path / "a.csv", _log())
    text = path.read_text().splitlines()
    assert text[0] == "# hello" and text[1] == "t,quad_z,throttle,extra"
    back = read_log(path)
    np.testing.assert_allclose(back.t, _log().t, atol=1e-6)
    assert np.isnan(back.columns["quad_z"][1]) and back.columns["quad_z"][2] == 1.002
    assert set(back.columns) == {"quad_z", "throttle", "extra"} and back.comments == ("hello",)


def test_missing_columns_say_what_they_are_for():
    log = _log()
    with pytest.raises(ValueError, match=r"lacks column\(s\) ball_x, ball_y, ball_z needed by sysid drag "
                                         r"\(ball marker track\)"):
        log.require("drag")
    with pytest.raises(ValueError, match=r"quad_qw, quad_qx, quad_qy, quad_qz needed by sysid thrust"):
        log.require("thrust")
    empty = make_log(log.t, {"ball_x": np.full(5, np.nan), "ball_y": np.zeros(5), "ball_z": np.zeros(5)})
    with pytest.raises(ValueError, match="ball_x needed by sysid drag hold no samples"):
        empty.require("drag")


@pytest.mark.parametrize("body, match", [
    ("t,quad_z\n0.0,1\n0.02,1\n0.01,1\n", r"not strictly increasing at data row 3 \(t = 0.01 after 0.02\)"),
    ("t,quad_z\n0.0,1\n0.0,1\n", "not strictly increasing at data row 2"),
    ("t,quad_z\n0.0,1\n,1\n", "missing or non-numeric time at data row 2"),
    ("time,quad_z\n0.0,1\n", "no time column 't'"),
    ("t,quad_z\n0.0,abc\n", "column quad_z has a non-numeric value 'abc' in data row 1"),
    ("t,quad_z\n0.0,1,2\n", "line 2 has 3 cells, the header has 2"),
    ("t,quad_z\n", "no data rows"),
    ("# only a comment\n", "no header row"),
    ("t,t\n0,1\n", "duplicate column"),
])
def test_bad_files_give_a_clear_error(tmp_path, body, match):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(ValueError, match=match):
        read_log(path)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        read_log(tmp_path / "nope.csv")


def test_concat_shifts_time_and_unions_columns():
    a = make_log(np.array([0.0, 0.1]), {"quad_z": np.ones(2)}, "a")
    b = make_log(np.array([5.0, 5.1]), {"ball_z": np.ones(2)}, "b")
    c = concat_logs([a, b], gap_s=1.0)
    np.testing.assert_allclose(c.t, [0.0, 0.1, 1.1, 1.2])
    assert np.isnan(c.columns["quad_z"][2]) and np.isnan(c.columns["ball_z"][0])
