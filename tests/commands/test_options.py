"""The one set of argument checks (``jugglerl.commands.options``): numbers, output files and folders, inputs."""

from __future__ import annotations

import os

import pytest

from jugglerl.commands.options import check_count, check_input_file, check_output_dir, check_output_file, check_range


def test_range_bounds_open_and_closed_with_the_unit():
    assert check_range(1.0, "--x", 1.0, 2.0) == 1.0 and check_range(None, "--x", 0.0, 1.0) is None
    with pytest.raises(ValueError, match=r"--x must be a finite number in \(0, 1\] Hz \(got 0\)"):
        check_range(0.0, "--x", 0.0, 1.0, low_open=True, unit="Hz")
    with pytest.raises(ValueError, match=r"--x must be a finite number in \[0.1, 10\] kg \(got 50\)"):
        check_range(50.0, "--x", 0.1, 10.0, unit="kg")
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"--y must be a finite number m \(got"):
            check_range(bad, "--y", -float("inf"), float("inf"), unit="m")
    with pytest.raises(ValueError, match=r"--n must be in \[1, 5\] \(got 6\)"):
        check_count(6, "--n", 1, 5)


def test_output_file_rules_and_nothing_is_left_behind(tmp_path):
    target = tmp_path / "precious"
    target.write_text("x")
    link = tmp_path / "link"
    link.symlink_to(target)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    before = sorted(tmp_path.iterdir())
    assert check_output_file(tmp_path / "new" / "deeper" / "f.json", "--json") == tmp_path / "new" / "deeper" / "f.json"
    assert check_output_file(link, "--out") == link  # followed unless refused
    assert check_output_file("-", "--json", stdout_ok=True) is None
    with pytest.raises(ValueError, match="--out .* is a symbolic link"):
        check_output_file(link, "--out", symlink_ok=False)
    with pytest.raises(ValueError, match="--out .* is not a regular file"):
        check_output_file(fifo, "--out")
    with pytest.raises(ValueError, match="--out .* is a folder"):
        check_output_file(tmp_path, "--out")
    with pytest.raises(ValueError, match="--out .*precious is not a folder"):
        check_output_file(target / "x.json", "--out")
    with pytest.raises(ValueError, match="--out must not be empty"):
        check_output_file("", "--out")
    with pytest.raises(ValueError, match="--out .* exists and is not a folder"):
        check_output_dir(target, "--out")
    assert check_output_dir(tmp_path / "a" / "b", "--out") == tmp_path / "a" / "b"
    assert sorted(tmp_path.iterdir()) == before  # no probe file, no created folder


def test_input_file_rules(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("")
    assert check_input_file(f, "--params") == f and check_input_file(None, "--params") is None
    with pytest.raises(FileNotFoundError, match="--policy .*missing.onnx: policy file not found"):
        check_input_file(tmp_path / "missing.onnx", "--policy", "policy file")
    with pytest.raises(ValueError, match="--params .* is a folder; give a file"):
        check_input_file(tmp_path, "--params")
    assert check_input_file(tmp_path, "--log", folder_ok=True) == tmp_path
    with pytest.raises(ValueError, match="p.yaml is not a folder"):
        check_input_file(f / "x", "--params")
    with pytest.raises(ValueError, match="not valid UTF-8"):
        check_input_file(os.fsdecode(b"\xff.yaml"), "--params")
    with pytest.raises(ValueError, match="longer than"):
        check_input_file("n" * 300, "--params")
