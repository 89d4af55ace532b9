"""The YAML parameter file: exact round trip of the defaults, clear errors, --params in the commands."""

from __future__ import annotations

from dataclasses import replace

import pytest
import yaml

from jugglerl.params import QuadParams, RacketParams, SimParams
from jugglerl.params_file import default_params_path, dump_params, load_params, parse_params, save_params
from jugglerl.registry import make_task


def test_shipped_default_file_is_exactly_the_dataclass_defaults():
    path = default_params_path()
    assert load_params(path) == SimParams()
    # and it is what dump_params writes today (regenerate with `jugglerl sysid params --out FILE`)
    body = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    assert body == [line for line in dump_params(SimParams()).splitlines() if not line.startswith("#")]


def test_every_field_has_a_unit_comment_and_odd_floats_round_trip(tmp_path):
    sim = replace(SimParams(), quad=replace(QuadParams(), k_f=1e-06, mass=1.0000000000000002),
                  racket=RacketParams(sweet_radius=0.0543, outer_radius=0.1, e_sweet=0.81234567891))
    text = dump_params(sim)
    assert parse_params(text) == sim
    leaves = [line for line in text.splitlines() if not line.startswith("#") and not line.rstrip().endswith(":")
              and "#" not in line.split(":")[0]]
    assert leaves and all("  # " in line for line in leaves)
    assert "k_f: 1.0e-06" in text  # PyYAML needs the dot to read it back as a float
    assert load_params(save_params(tmp_path / "p.yaml", sim)) == sim


def test_partial_file_takes_the_paper_defaults(tmp_path):
    sim = parse_params("quad:\n  mass: 1.2\nracket: {e_sweet: 0.8}\n")
    assert sim.quad.mass == 1.2 and sim.racket.e_sweet == 0.8
    assert replace(sim, quad=QuadParams(), racket=RacketParams()) == SimParams()


@pytest.mark.parametrize("text, match", [
    ("quad:\n  mas: 1.0\n", r"unknown field\(s\) quad\.mas; valid quad fields: mass"),
    ("quad:\n  mass: heavy\n", r"quad\.mass must be a finite number"),
    ("quad:\n  mass: -1.0\n", r"QuadParams\.mass must be > 0"),
    ("quad:\n  inertia: [1.0, 2.0]\n", r"quad\.inertia must be a list of 3 numbers"),
    ("ball_drag: 1\n", r"ball_drag must be true or false"),
    ("racket: 0.1\n", r"racket must be a mapping"),
    ("motor: {}\n", r"unknown field\(s\) motor; valid fields: quad, ball"),
    ("quad: [1, 2\n", r"not valid YAML"),
    ("racket: {sweet_radius: 0.2}\n", r"sweet_radius must be <= outer_radius"),
])
def test_bad_files_name_the_field_and_the_file(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        load_params(path)
    assert str(path) in str(info.value)


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.yaml"):
        load_params(tmp_path / "nope.yaml")


def test_params_replace_the_presets_physics_in_every_command(tmp_path):
    sim = replace(SimParams(), quad=replace(QuadParams(), mass=1.2), racket=RacketParams(e_sweet=0.7))
    path = save_params(tmp_path / "cal.yaml", sim)
    for preset in ("real", "twin", "paper-sim"):
        task = make_task(preset, path)
        assert task.sim == sim and task.name == preset
    assert make_task("twin").sim.racket.outer_radius == 0.10  # no file: the preset's own physics
    t = make_task("twin", restitution=0.75, params=path)  # eval: the file first, then the eval overrides
    assert t.sim.quad.mass == 1.2 and t.sim.racket.e_sweet == 0.75


@pytest.mark.usefixtures("eager_training")
def test_train_saves_the_params_file_in_the_resolved_config(tmp_path):
    from jugglerl.cli import main

    sim = replace(SimParams(), quad=replace(QuadParams(), k_f=5.0e-6))
    path = save_params(tmp_path / "cal.yaml", sim)
    out = tmp_path / "run"
    assert main(["train", "--params", str(path), "--iterations", "1", "--envs", "8", "--no-progress",
                 "--out", str(out)]) == 0
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["task"]["sim"]["quad"]["k_f"] == 5.0e-6


def test_commands_report_a_bad_params_file(tmp_path, capsys):
    from jugglerl.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("quad:\n  k_f: -1.0\n")
    assert main(["eval", "--params", str(bad), "--episodes", "1", "--seconds", "1"]) == 2
    assert "k_f" in capsys.readouterr().err
    assert main(["play", "--params", str(tmp_path / "missing.yaml"), "--no-video", "--out", str(tmp_path)]) == 2
    assert "missing.yaml" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["billion-laughs", "2MB", "directory", "truncated"])
def test_hostile_params_files_are_one_line_errors(tmp_path, capsys, case):
    """``--params``: an alias bomb fails at once in bounded memory; a 2 MB file, a directory and a truncated
    file are one line naming the file (and the YAML error's line)."""
    from jugglerl.cli import main
    from tests.yaml_files import bad_yaml_files, bounded

    path, message = bad_yaml_files(tmp_path / "in", "quad", "inertia")[case]
    out = tmp_path / "run"

    def argv(params):
        return ["train", "--params", str(params), "--iterations", "1", "--no-progress", "--out", str(out)]

    assert main(argv(tmp_path / "missing.yaml")) == 2  # imports what the command needs, outside the bound
    capsys.readouterr()
    with bounded(seconds=10, megabytes=100):
        code = main(argv(path))
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith(f"jugglerl train: error: params file {path}") and message in err, err
    assert "\n" not in err and not out.exists()
