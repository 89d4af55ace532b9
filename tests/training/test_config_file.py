"""``train --config FILE.yaml`` (same fields as --set/--task; a run's config.yaml reruns it) and --logger."""

from __future__ import annotations

import importlib.util
from dataclasses import replace

import pytest
import yaml

from jugglerl.cli import main
from jugglerl.params import to_dict
from jugglerl.task.config import TaskConfig
from jugglerl.task.overrides import apply_task_overrides
from jugglerl.training.config import TrainConfig
from jugglerl.training.config_file import read_config_file

FAST = ["--iterations", "1", "--no-progress"]


def _saved(run) -> dict:
    return yaml.safe_load((run / "config.yaml").read_text())


@pytest.mark.parametrize("preset", ["real", "paper-sim", "twin"])
def test_a_full_task_dict_round_trips_through_the_override_items(tmp_path, preset):
    task = TaskConfig.preset(preset)
    changed = replace(task, episode_length=123, sim=replace(task.sim, ball=replace(task.sim.ball, mass=0.031)))
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({"task": to_dict(changed), "train": to_dict(TrainConfig(entropy_coef=0.02))}))
    items = read_config_file(path)
    assert apply_task_overrides(TaskConfig.preset("real"), list(items.task)) == changed
    assert "entropy_coef=0.02" in items.train and "hidden_dims=64,64" in items.train


def test_saved_config_reruns_the_same_run(tmp_path, capsys):
    params = tmp_path / "lab.yaml"
    assert main(["sysid", "params", "--out", str(params), "--preset", "twin"]) == 0
    text = params.read_text().replace("mass: 0.0472", "mass: 0.0391")
    assert text != params.read_text()
    params.write_text(text)
    first = tmp_path / "first"
    assert main(["train", *FAST, "--envs", "16", "--threads", "1", "--seed", "4", "--preset", "twin",
                 "--params", str(params), "--set", "entropy_coef=0.02", "--task", "rewards.spin=0",
                 "--out", str(first)]) == 0
    again = tmp_path / "again"
    assert main(["train", *FAST, "--config", str(first / "config.yaml"), "--out", str(again)]) == 0
    a, b = _saved(first), _saved(again)
    assert a["train"] == b["train"] and a["task"] == b["task"]
    assert b["train"]["seed"] == 4 and b["train"]["entropy_coef"] == 0.02 and b["train"]["num_envs"] == 16
    assert b["task"]["sim"]["ball"]["mass"] == 0.0391 and b["task"]["rewards"]["spin"] == 0.0
    assert b["task"]["name"] == "twin"
    # a run's config fixes the whole task: a --preset next to it would silently lose, so it is an error
    assert main(["train", *FAST, "--config", str(first / "config.yaml"), "--preset", "real",
                 "--out", str(tmp_path / "x")]) == 2
    assert "fixes the whole task" in capsys.readouterr().err


def test_hand_written_config_and_flags_that_win(tmp_path):
    cfg = tmp_path / "exp.yaml"
    cfg.write_text("train:\n  num_envs: 16\n  threads: 1\n  hidden_dims: [32, 32]\n  seed: 1\n"
                   "task:\n  rewards: {xy: 0}\n  dr.ball_xy: [-0.1, 0.1]\n")
    out = tmp_path / "run"
    assert main(["train", *FAST, "--config", str(cfg), "--seed", "7", "--set", "hidden_dims=16,16",
                 "--out", str(out)]) == 0
    saved = _saved(out)
    assert saved["train"]["seed"] == 7 and saved["train"]["hidden_dims"] == [16, 16]  # the command line wins
    assert saved["train"]["num_envs"] == 16 and saved["task"]["rewards"]["xy"] == 0.0
    # the config's task section comes before the training default task override (dr.ball_xy +-0.16)
    assert saved["task"]["dr"]["ball_xy"] == [-0.16, 0.16]


@pytest.mark.parametrize(("text", "message"), [
    ("nope: 1\n", "unknown key(s) nope"),
    ("train:\n  entropy: 0.1\n", "entropy"),
    ("train:\n  num_envs: lots\n", "num_envs"),
    ("task:\n  rewards: {nope: 1}\n", "rewards.nope"),
    ("train: [1, 2]\n", "'train' must be a mapping"),
    ("train: {a: [\n", "not valid YAML"),
])
def test_bad_config_files_are_one_line_errors(tmp_path, capsys, text, message):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    out = tmp_path / "run"
    assert main(["train", *FAST, "--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jugglerl train: error:") and message in err and "\n" not in err
    assert not out.exists()


def test_missing_config_file(tmp_path, capsys):
    assert main(["train", *FAST, "--config", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "r")]) == 2
    assert "config file not found" in capsys.readouterr().err


def test_logger_is_validated_and_mapped_to_rsl_rl_writers():
    with pytest.raises(ValueError, match="logger"):
        TrainConfig(logger="mlflow")
    assert TrainConfig().to_rsl_rl()["logger"] == "tensorboard"
    wandb = TrainConfig(logger="wandb", log_project="p").to_rsl_rl()["logger"]
    assert wandb == {"class_name": "rsl_rl.utils.wandb_log_writer:WandbLogWriter", "project_name": "p"}
    from rsl_rl.utils.utils import resolve_callable

    assert resolve_callable(wandb["class_name"]).__name__ == "WandbLogWriter"
    neptune = TrainConfig(logger="neptune").to_rsl_rl()["logger"]["class_name"]
    assert resolve_callable(neptune).__name__ == "NeptuneLogWriter"


@pytest.mark.skipif(importlib.util.find_spec("neptune") is not None, reason="neptune is installed")
def test_missing_logger_package_is_a_one_line_error_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", *FAST, "--envs", "16", "--logger", "neptune", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "pip install neptune" in err and not out.exists()


@pytest.mark.skipif(importlib.util.find_spec("wandb") is None, reason="wandb not installed (optional: pip install "
                                                                        "jugglerl[loggers])")
def test_wandb_offline_run(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_DIR", str(tmp_path))
    monkeypatch.setenv("WANDB_SILENT", "true")
    out = tmp_path / "run"
    assert main(["train", "--iterations", "2", "--no-progress", "--envs", "16", "--threads", "1",
                 "--logger", "wandb", "--log-project", "jugglerl-test", "--out", str(out)]) == 0
    runs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert runs, "wandb wrote no offline run"
    assert any(runs[0].rglob("*.wandb")), "the offline run has no data file"
    assert list(out.glob("events.out.tfevents.*")), "the TensorBoard files are written as well"
    assert _saved(out)["train"]["logger"] == "wandb"


@pytest.mark.parametrize("case", ["billion-laughs", "2MB", "directory", "truncated"])
def test_hostile_config_files_are_one_line_errors(tmp_path, capsys, case):
    """``train --config``: an alias bomb (under a task field, which the file's items would expand to
    gigabytes of text) fails at once in bounded memory; a 2 MB file, a directory and a truncated file are
    one line naming the file (and the YAML error's line)."""
    from tests.yaml_files import bad_yaml_files, bounded

    path, message = bad_yaml_files(tmp_path / "in", "task", "dr.ball_xy")[case]
    out = tmp_path / "run"
    # a missing file first: imports what the command needs, outside the bound
    assert main(["train", *FAST, "--config", str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2
    capsys.readouterr()
    with bounded(seconds=10, megabytes=100):
        code = main(["train", *FAST, "--config", str(path), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith(f"jugglerl train: error: --config file {path}") and message in err, err
    assert "\n" not in err and not out.exists()
