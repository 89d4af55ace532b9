"""The one reader of user YAML files: what it refuses, in one line naming the file."""

from __future__ import annotations

import os

import pytest

from jugglerl.yaml_file import MAX_YAML_BYTES, MAX_YAML_DEPTH, parse_yaml_mapping, read_yaml_mapping
from tests.yaml_files import bad_yaml_files, billion_laughs, bounded


def test_reads_plain_mappings_and_empty_files(tmp_path):
    f = tmp_path / "ok.yaml"
    f.write_text("# comment\ntrain: {entropy_coef: 0.01, hidden_dims: [8, 8]}\nname: caf\u00e9\n", encoding="utf-8")
    assert read_yaml_mapping(f, "x file") == {"train": {"entropy_coef": 0.01, "hidden_dims": [8, 8]}, "name": "café"}
    f.write_text("# only a comment\n")
    assert read_yaml_mapping(f, "x file") is None
    assert parse_yaml_mapping("a: &anchor 1\n", "t") == {"a": 1}  # an anchor alone expands nothing


@pytest.mark.parametrize("case", ["billion-laughs", "2MB", "directory", "truncated"])
def test_hostile_files_are_one_line_errors_naming_the_file(tmp_path, case):
    path, message = bad_yaml_files(tmp_path, "train", "seed")[case]
    with bounded(seconds=5, megabytes=20), pytest.raises(ValueError) as info:
        read_yaml_mapping(path, "--config file")
    text = str(info.value)
    assert text.startswith(f"--config file {path}") and message in text and "\n" not in text, text


@pytest.mark.parametrize("text, message", [
    ("- 1\n- 2\n", "expected the sections at the top level, got a list"),
    ("just text\n", "expected the sections at the top level, got a str"),
    ("[" * 200 + "]" * 200, f"at line 1, column {MAX_YAML_DEPTH + 1}: nested more than {MAX_YAML_DEPTH} levels"),
    ("a: &x {b: 1}\nc:\n  <<: *x\n", "at line 3, column 7: YAML aliases (*x) are not allowed"),
    ("x: " + "1" * 5000 + "\n", "not readable YAML: Exceeds the limit"),
    ("a:\n\tb: 1\n", "not valid YAML at line 2, column 1"),
    ("? [a]\n: 1\n", "found unhashable key"),
    ("a: 1\na b: [\n", "not valid YAML at line 3"),
])
def test_refused_content(tmp_path, text, message):
    f = tmp_path / "f.yaml"
    f.write_text(text)
    with pytest.raises(ValueError, match=None) as info:
        read_yaml_mapping(f, "y file", "the sections")
    assert str(info.value).startswith(f"y file {f}") and message in str(info.value), str(info.value)
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="^y file <text>"):
        parse_yaml_mapping(text, "y file <text>", "the sections")


def test_not_utf8_missing_and_special_files(tmp_path):
    f = tmp_path / "latin1.yaml"
    f.write_bytes("name: caf\u00e9\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"latin1.yaml: not UTF-8 text \(byte 9 is 0xe9\)"):
        read_yaml_mapping(f, "z file")
    with pytest.raises(FileNotFoundError, match="z file not found: .*none.yaml"):
        read_yaml_mapping(tmp_path / "none.yaml", "z file")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    with bounded(seconds=5), pytest.raises(ValueError, match="fifo.yaml is not a regular file"):
        read_yaml_mapping(fifo, "z file")  # never opened: that would wait for a writer


def test_size_limit_is_exact(tmp_path):
    f = tmp_path / "edge.yaml"
    f.write_text("a: 1\n#" + "x" * (MAX_YAML_BYTES - 7) + "\n")
    assert f.stat().st_size == MAX_YAML_BYTES and read_yaml_mapping(f, "w file") == {"a": 1}
    f.write_text("a: 1\n#" + "x" * (MAX_YAML_BYTES - 6) + "\n")
    with pytest.raises(ValueError, match=f"{MAX_YAML_BYTES + 1} bytes; at most {MAX_YAML_BYTES}"):
        read_yaml_mapping(f, "w file")
    with pytest.raises(ValueError, match="characters; at most"):
        parse_yaml_mapping("#" * (MAX_YAML_BYTES + 1), "w text")


def test_the_bomb_is_a_bomb():
    """The billion-laughs file really expands: refusing it is what keeps the readers safe."""
    import yaml

    data = yaml.safe_load(billion_laughs("train", "seed"))["train"]["seed"][-1]
    count, level = 1, data
    while isinstance(level, list):
        count, level = count * len(level), level[0]
    assert count == 9**9 and len(billion_laughs("train", "seed")) < 1000
