"""`jugglerl export`: onnxruntime matches torch, normaliser baked in, metadata, start-up checks."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
import torch

from jugglerl.cli import main
from jugglerl.deploy.export import EXPORT_FORMAT, OnnxPolicy, config_hash
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv
from jugglerl.task.interface import OBS_NAMES
from jugglerl.training.checkpoints import load_policy


def _observations(n: int = 256) -> torch.Tensor:
    """Random observations and observations from the env (the distribution the policy sees), as wide
    as the shipped `real` policy's input (24, 26 with the bounce features, 28 with the apex features)."""
    policy = load_policy("default", preset="real")
    gen = torch.Generator().manual_seed(1)
    task = TaskConfig.preset("real").with_overrides(**policy.observation_overrides())
    env = JuggleEnv(task, num_envs=n // 2, seed=3)
    env_obs = env.observations()[0]
    return torch.cat((torch.randn(n - n // 2, policy.obs_dim, generator=gen), env_obs), dim=0)


def test_onnxruntime_matches_torch_within_1e5(onnx_path):
    torch.set_num_threads(1)
    policy = load_policy("default", preset="real")
    obs = _observations()
    ref = policy.act(obs).numpy()
    got = OnnxPolicy(onnx_path)(obs.numpy())
    assert got.shape == (obs.shape[0], 4)
    assert np.abs(got - ref).max() <= 1e-5
    # batch 1 (the runtime's shape) too
    assert np.abs(OnnxPolicy(onnx_path)(obs[:1].numpy()) - ref[:1]).max() <= 1e-5
    # not a trivially saturated output: some actions are strictly inside (-1, 1)
    assert (np.abs(ref) < 0.99).mean() > 0.3


def test_normaliser_is_baked_in(onnx_path):
    policy = load_policy("default", preset="real")
    norm = policy.actor.obs_normalizer
    assert not torch.allclose(norm.mean, torch.zeros_like(norm.mean))  # the shipped policy has statistics
    obs = _observations(64)
    raw_mlp = policy.actor.mlp(obs).clamp(-1, 1).detach().numpy()  # the MLP without normalisation
    got = OnnxPolicy(onnx_path)(obs.numpy())
    assert np.abs(got - raw_mlp).max() > 1e-2


def test_metadata_names_and_opset(onnx_path):
    model = onnx.load(str(onnx_path))
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["jugglerl_format"] == EXPORT_FORMAT
    policy = load_policy("default", preset="real")
    assert json.loads(meta["obs_layout"])[:24] == list(OBS_NAMES)
    assert len(json.loads(meta["obs_layout"])) == policy.obs_dim
    mapping = json.loads(meta["action_mapping"])
    assert mapping["thrust_max_acc"] == 15.0 and mapping["mass"] == 1.09
    assert abs(mapping["rate_max"] - np.pi) < 1e-12
    policy = load_policy("default", preset="real")
    assert meta["train_config_hash"] == config_hash(policy.meta)
    assert len(meta["train_config_hash"]) == 64
    assert [o.version for o in model.opset_import if o.domain in ("", "ai.onnx")] == [18]
    assert [i.name for i in model.graph.input] == ["obs"]
    assert [o.name for o in model.graph.output] == ["action"]


def test_cli_export_checks_against_torch(tmp_path, capsys):
    out = tmp_path / "p.onnx"
    assert main(["export", "--out", str(out), "--check", "200"]) == 0
    assert "max |diff|" in capsys.readouterr().out
    assert out.exists()


def test_missing_and_mismatched_onnx_fail_with_a_clear_message(tmp_path, wrong_width_onnx):
    with pytest.raises(FileNotFoundError, match="not found"):
        OnnxPolicy(tmp_path / "nope.onnx")
    with pytest.raises(ValueError, match="width 23"):
        OnnxPolicy(wrong_width_onnx)
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not an onnx file")
    with pytest.raises(ValueError, match="not a loadable ONNX model"):
        OnnxPolicy(junk)


@pytest.mark.usefixtures("eager_training")
@pytest.mark.parametrize("apex", [False, True])
def test_bounce_feature_policy_exports_and_runs_with_the_stream_builder(tmp_path, apex: bool):
    """A policy of the 'adaptive' recipe (26-d observation; 28-d with ``apex_features``) exports with its
    layout, matches torch, and the runtime's stream builder produces the same observation as the
    training env."""
    from jugglerl.task.bounce_memory import StreamObservation, observation_names
    from jugglerl.training.config import TrainConfig
    from jugglerl.training.train import train

    run = tmp_path / "run"
    train(TrainConfig(num_envs=16, steps_per_env=4, recipe="adaptive", threads=1,
                      task_overrides=("apex_features=true",) if apex else ()), run, iterations=1, progress=False)
    out = tmp_path / "p.onnx"
    assert main(["export", "--checkpoint", str(run / "policy.pt"), "--out", str(out), "--check", "50"]) == 0
    onnx_policy = OnnxPolicy(out)
    assert onnx_policy.bounce_features and onnx_policy.apex_features == apex
    assert onnx_policy.obs_dim == (28 if apex else 26)
    assert json.loads(onnx_policy.meta["obs_layout"]) == observation_names(True, apex)
    policy = load_policy(run / "policy.pt")
    assert policy.apex_features == apex and load_policy(run / "model_latest.pt").obs_dim == policy.obs_dim
    # the env with bounce features vs the stream builder fed the env's 24-d observations
    task = TaskConfig.preset("real").with_overrides(bounce_features=True, apex_features=apex)
    env = JuggleEnv(task, 1, seed=5)
    stream = StreamObservation(True, task.control_dt, task.sim.quad.gravity, apex_features=apex)
    obs, _ = env.observations()
    assert torch.allclose(stream(obs[:, :24]), obs)
    for _ in range(120):
        r = env.step(policy.act(obs))
        if bool(r.done[0]):
            break
        obs = r.obs
        assert torch.allclose(stream(obs[:, :24]), obs)
        ref = policy.act(obs).numpy()
        assert np.abs(onnx_policy(obs.numpy()) - ref).max() <= 1e-5


def test_export_widths_are_the_checkpoint_widths():
    """The runtime's accepted observation widths come from task.interface and equal the policy files'."""
    from jugglerl.deploy.export import OBS_WIDTHS
    from jugglerl.training.checkpoints import OBS_DIMS

    assert OBS_WIDTHS == OBS_DIMS
