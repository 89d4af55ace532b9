"""Checkpoints cannot run code: crafted pickles are refused by every loader, before anything runs."""

from __future__ import annotations

import os
import re

import pytest
import torch

from jugglerl.cli import main
from jugglerl.training.checkpoints import load_policy, read_run_config, shipped_policy_path


class _Payload:
    """Unpickling this calls os.system, which creates the marker file."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _crafted(path, marker, blob=None) -> None:
    """A .pt file that looks like a policy but carries the payload in its metadata."""
    real = torch.load(shipped_policy_path("real"), weights_only=True)
    real["info"] = _Payload(str(marker))
    torch.save(real if blob is None else blob, path)


def test_crafted_policy_file_is_refused_and_its_payload_never_runs(tmp_path, capsys):
    evil, marker = tmp_path / "policy.pt", tmp_path / "PWNED"
    _crafted(evil, marker)
    with pytest.raises(ValueError, match="refusing to load"):
        load_policy(evil)
    assert not marker.exists()
    # the commands that load checkpoints: one-line error, exit 2, no payload, nothing written
    out = tmp_path / "p.onnx"
    assert main(["export", "--checkpoint", str(evil), "--out", str(out)]) == 2
    assert main(["eval", "--checkpoint", str(evil), "--episodes", "1", "--seconds", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("refusing to load") == 2 and len(err.strip().splitlines()) == 2
    assert not marker.exists() and not out.exists()


def test_crafted_training_checkpoint_is_refused_on_resume(tmp_path):
    from jugglerl.training.config import TrainConfig
    from jugglerl.training.train import train

    run, marker = tmp_path / "run", tmp_path / "PWNED"
    train(TrainConfig(num_envs=16, save_interval=1), run, iterations=1, progress=False)
    state = torch.load(run / "model_latest.pt", weights_only=True)
    state["infos"] = _Payload(str(marker))
    torch.save(state, run / "model_latest.pt")
    with pytest.raises(ValueError, match="refusing to load training checkpoint"):
        train(TrainConfig(num_envs=16, save_interval=1), run, iterations=1, resume=True, progress=False)
    with pytest.raises(ValueError, match="refusing to load"):
        load_policy(run / "model_latest.pt")
    assert not marker.exists()
    # a truncated checkpoint is a clear error too
    data = (run / "policy.pt").read_bytes()
    (run / "model_latest.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="cannot read training checkpoint"):
        train(TrainConfig(num_envs=16, save_interval=1), run, iterations=1, resume=True, progress=False)


def test_run_config_is_checked_for_truncation_aliases_and_size(tmp_path):
    good = (
        "command: jugglerl train\nseed: 0\ntrain:\n  hidden_dims: [64, 64]\n  activation: elu\n"
        "  num_envs: 16\ntask:\n  name: real\n"
    )
    path = tmp_path / "config.yaml"
    path.write_text(good)
    assert read_run_config(path)["task"]["name"] == "real"
    path.write_text("\n".join(good.splitlines()[:5]))  # cut at a line: still valid YAML, but incomplete
    with pytest.raises(ValueError, match="incomplete"):
        read_run_config(path)
    path.write_text(good[: len(good) // 2])  # cut mid-line
    with pytest.raises(ValueError, match="incomplete|not valid YAML"):
        read_run_config(path)
    path.write_text('a: &a ["x","x"]\nb: &b [*a,*a]\nc: &c [*b,*b]\n')
    with pytest.raises(ValueError, match="aliases"):
        read_run_config(path)
    path.write_text("x" * 2_000_000)
    with pytest.raises(ValueError, match="at most"):
        read_run_config(path)
    path.write_text("train: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        read_run_config(path)


@pytest.mark.parametrize("case", ["billion-laughs", "2MB", "directory", "truncated"])
def test_hostile_run_configs_are_refused_in_bounded_time_and_memory(tmp_path, case):
    from tests.yaml_files import bad_yaml_files, bounded

    path, message = bad_yaml_files(tmp_path, "train", "hidden_dims")[case]
    message = "at most 1000000" if case == "2MB" else message
    with bounded(), pytest.raises(ValueError, match=re.escape(message)):
        read_run_config(path)
