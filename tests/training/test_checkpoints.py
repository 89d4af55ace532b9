"""The one policy loader: shipped default, run files, and clear errors for bad checkpoints."""

from __future__ import annotations

import pytest
import torch

from jugglerl.training.checkpoints import Policy, load_policy, shipped_policy_path
from jugglerl.training.config import TrainConfig
from jugglerl.training.train import train


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, eager_training_module):
    out = tmp_path_factory.mktemp("ckpt") / "run"
    train(TrainConfig(num_envs=32, save_interval=1), out, iterations=1, progress=False)
    return out


def test_policy_file_and_training_checkpoint_load_the_same_actor(run_dir):
    a = load_policy(run_dir / "policy.pt")
    b = load_policy(run_dir / "model_latest.pt")
    obs = torch.randn(5, a.obs_dim)
    assert torch.allclose(a.act(obs), b.act(obs))
    assert a.act(obs).shape == (5, 4) and a.act(obs).abs().max() <= 1.0
    assert a.meta["info"]["seed"] == 0 and "command" in a.meta["info"]


def test_missing_corrupt_and_incompatible(tmp_path, run_dir):
    with pytest.raises(FileNotFoundError, match="not found"):
        load_policy(tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="cannot read"):
        load_policy(bad)
    blob = torch.load(run_dir / "policy.pt", weights_only=False)
    blob["hidden_dims"] = [32, 32]
    wrong = tmp_path / "wrong.pt"
    torch.save(blob, wrong)
    with pytest.raises(ValueError, match="does not match"):
        load_policy(wrong)
    blob["obs_dim"] = 30
    torch.save(blob, wrong)
    with pytest.raises(ValueError, match="30-d observations"):
        load_policy(wrong)
    torch.save({"something": 1}, wrong)
    with pytest.raises(ValueError, match="not a jugglerl policy"):
        load_policy(wrong)
    with pytest.raises(ValueError, match="no shipped policy"):
        shipped_policy_path("unknown")


def test_shipped_default_policy_loads():
    path = shipped_policy_path("real")
    if not path.exists():
        pytest.fail(f"the package must ship {path}")
    policy = load_policy("default", preset="real")
    assert isinstance(policy, Policy)
    info = policy.meta["info"]
    for key in ("command", "seed", "wall_time_s", "machine"):
        assert key in info, key
    assert path.stat().st_size < 5 * 1024 * 1024


def test_shipped_policy_juggles():
    """The shipped `real` policy keeps juggling over short episodes (a weak floor; BENCHMARKS.md,
    "Shipped policies" has the full 100 x 60 s evaluation)."""
    from jugglerl.evaluation.evaluate import evaluate
    from jugglerl.task.config import TaskConfig

    torch.set_num_threads(1)
    result = evaluate(load_policy("default", preset="real"), TaskConfig.preset("real"), episodes=16,
                      seconds=10.0, seed=123)
    assert result.mean_successful_hits >= 8.0, result.mean_successful_hits
    assert result.survival_rate >= 0.75
