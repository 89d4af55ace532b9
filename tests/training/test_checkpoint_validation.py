"""Bad policy files are refused at load, before a network is built, with one line naming the file and the field
or tensor; `jugglerl eval` / `jugglerl export` turn that into one error line and exit 2 and write nothing."""

from __future__ import annotations

import copy
import time

import pytest
import torch
import yaml

from jugglerl.cli import main
from jugglerl.training.checkpoints import (
    MAX_PARAMETERS,
    actor_parameters,
    load_policy,
    shipped_policy_path,
)


@pytest.fixture(scope="module")
def good_blob():
    return torch.load(shipped_policy_path("real"), weights_only=True)


def _save(tmp_path, blob, name="policy.pt"):
    path = tmp_path / name
    torch.save(blob, path)
    return path


@pytest.mark.parametrize(("key", "index", "value"), [("mlp.2.weight", (0, 0), float("nan")),
                                                      ("mlp.0.bias", (3,), float("inf")),
                                                      ("obs_normalizer._std", (0, 1), float("-inf"))])
def test_non_finite_weights_are_refused_naming_file_and_tensor(tmp_path, good_blob, key, index, value):
    blob = copy.deepcopy(good_blob)
    blob["actor_state_dict"][key][index] = value
    path = _save(tmp_path, blob)
    with pytest.raises(ValueError, match=rf"{path}: tensor {key} holds 1 non-finite value") as exc:
        load_policy(path)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(("field", "value", "match"), [
    ("hidden_dims", [60000, 60000],
     r"field hidden_dims must be a list of 1 to 16 layer widths, integers in \[1, 4096\]"),
    ("hidden_dims", "64", r"field hidden_dims must be a list .* \(got '64'\)"),
    ("hidden_dims", [-5, 64], r"field hidden_dims must be a list .* \(got \[-5, 64\]\)"),
    ("hidden_dims", [64.0, 64], r"field hidden_dims must be a list"),
    ("hidden_dims", [True, 64], r"field hidden_dims must be a list"),
    ("hidden_dims", [], r"field hidden_dims must be a list"),
    ("hidden_dims", [64] * 17, r"field hidden_dims must be a list of 1 to 16"),
    ("hidden_dims", [4096] * 4, r"field hidden_dims \[4096, 4096, 4096, 4096\] declares 50,479,108 weights; a policy "
                                r"has at most 20,000,000"),
    ("obs_dim", "28", r"field obs_dim must be an integer, 24 or 26 or 28 \(got '28'\)"),
    ("obs_dim", 30, r"expects 30-d observations \(field obs_dim\)"),
    ("activation", 5, r"field activation must be one of elu, selu"),
    ("activation", "nope", r"field activation must be one of .* \(got 'nope'\)"),
    ("actor_state_dict", [1, 2],
     r"field actor_state_dict must be a non-empty mapping of names to tensors \(got list\)"),
    ("actor_state_dict", {"mlp.0.weight": "abc"}, r"actor_state_dict entry 'mlp.0.weight' is a str, not a tensor"),
    ("info", "x", r"field info must be a dict \(got str\)"),
    ("preset", 3, r"field preset must be a str or NoneType \(got int\)"),
    ("task", [1], r"field task must be a dict or NoneType \(got list\)"),
])
def test_odd_fields_are_refused_naming_file_and_field(tmp_path, good_blob, field, value, match):
    blob = copy.deepcopy(good_blob)
    blob[field] = value
    path = _save(tmp_path, blob)
    start = time.perf_counter()
    with pytest.raises(ValueError, match=match) as exc:
        load_policy(path)
    assert time.perf_counter() - start < 2.0  # refused before any large network is allocated
    assert str(exc.value).startswith(str(path)) and "\n" not in str(exc.value)


@pytest.mark.parametrize("field", ["obs_dim", "hidden_dims", "activation", "actor_state_dict"])
def test_missing_field_is_named(tmp_path, good_blob, field):
    blob = copy.deepcopy(good_blob)
    del blob[field]
    path = _save(tmp_path, blob)
    with pytest.raises(ValueError, match=rf"{path}: missing field\(s\) {field} "):
        load_policy(path)


def test_parameter_count_and_bound():
    assert actor_parameters(28, [64, 64]) == 29 * 64 + 65 * 64 + 65 * 4
    assert actor_parameters(28, [4096] * 4) > MAX_PARAMETERS


def test_truncated_folder_and_too_long_names(tmp_path):
    whole = shipped_policy_path("real").read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(ValueError, match=rf"cannot read checkpoint {cut}"):
        load_policy(cut)
    with pytest.raises(ValueError, match=rf"checkpoint {tmp_path} is a folder; give its policy.pt"):
        load_policy(tmp_path)
    with pytest.raises(ValueError, match="cannot read checkpoint .*File name too long"):
        load_policy(tmp_path / ("n" * 5000))


def test_training_checkpoint_with_odd_run_config_names_the_config(tmp_path, good_blob):
    run = tmp_path / "run"
    run.mkdir()
    actor = {f"actor.{k}": v for k, v in good_blob["actor_state_dict"].items()}
    torch.save({"actor_state_dict": actor, "optimizer_state_dict": {}}, run / "model_1.pt")
    config = {"command": "jugglerl train", "seed": 0, "task": {"name": "real", "bounce_features": True,
                                                               "apex_features": True},
              "train": {"hidden_dims": [64, 64], "activation": "elu", "num_envs": 32}}
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    assert load_policy(run / "model_1.pt").obs_dim == 28
    config["train"]["hidden_dims"] = "64"
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match=r"model_1.pt \(architecture from .*config.yaml\): field hidden_dims"):
        load_policy(run / "model_1.pt")
    actor["actor.mlp.4.bias"] = actor["actor.mlp.4.bias"].clone().fill_(float("nan"))
    config["train"]["hidden_dims"] = [64, 64]
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    torch.save({"actor_state_dict": actor, "optimizer_state_dict": {}}, run / "model_1.pt")
    with pytest.raises(ValueError, match=r"tensor mlp.4.bias holds 4 non-finite value"):
        load_policy(run / "model_1.pt")


def _one_error_line(capsys, command: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"jugglerl {command}: error: "), err
    return err[0]


def test_eval_and_export_of_a_nan_checkpoint_exit_2_and_write_nothing(tmp_path, good_blob, capsys):
    blob = copy.deepcopy(good_blob)
    blob["actor_state_dict"]["mlp.0.weight"][5, 5] = float("nan")
    path = _save(tmp_path, blob, "nan.pt")
    out, js = tmp_path / "nan.onnx", tmp_path / "eval.json"
    assert main(["eval", "--checkpoint", str(path), "--episodes", "1", "--seconds", "0.1", "--json", str(js)]) == 2
    assert "nan.pt: tensor mlp.0.weight holds 1 non-finite value" in _one_error_line(capsys, "eval")
    assert main(["export", "--checkpoint", str(path), "--out", str(out)]) == 2
    assert "nan.pt: tensor mlp.0.weight holds 1 non-finite value" in _one_error_line(capsys, "export")
    assert not out.exists() and not js.exists()
    huge = copy.deepcopy(good_blob)
    huge["hidden_dims"] = [60000, 60000]
    path = _save(tmp_path, huge, "huge.pt")
    assert main(["export", "--checkpoint", str(path), "--out", str(out)]) == 2
    assert "huge.pt: field hidden_dims" in _one_error_line(capsys, "export")
    assert not out.exists()


def test_export_check_fails_on_a_non_finite_difference_and_removes_the_file(tmp_path, capsys, monkeypatch):
    import numpy as np

    from jugglerl.deploy import export

    monkeypatch.setattr(export.OnnxPolicy, "__call__", lambda self, obs: np.full((len(obs), 4), np.nan, np.float32))
    out = tmp_path / "policy.onnx"
    assert main(["export", "--out", str(out), "--check", "10"]) == 2
    line = _one_error_line(capsys, "export")
    assert "exported policy differs from torch by nan" in line and "removed" in line
    assert not out.exists()
