"""Shared fixtures."""

from __future__ import annotations

import pytest
import torch


def _identity_compile(fn=None, **_options):
    return fn if fn is not None else (lambda f: f)


@pytest.fixture
def eager_training(monkeypatch):
    """Training without torch.compile: tests train a few iterations of tiny batches, where compiling
    (20-60 s per graph) does not pay. ``torch.compile`` returns the function unchanged (FastPPO's losses
    run eagerly) and training rolls out on the eager simulator (the rows implementation; the fused
    one is slow uncompiled)."""
    import jugglerl.training.train as train_module
    from jugglerl.task.env import JuggleEnv

    def eager_env(*args, compiled: bool = False, **kwargs) -> JuggleEnv:
        return JuggleEnv(*args, **kwargs)

    monkeypatch.setattr(torch, "compile", _identity_compile)
    monkeypatch.setattr(train_module, "JuggleEnv", eager_env)


@pytest.fixture(scope="session")
def onnx_path(tmp_path_factory):
    """The shipped `real` policy exported once per test session (deploy and twin tests share it)."""
    from jugglerl.deploy.export import export_onnx

    path = tmp_path_factory.mktemp("onnx") / "policy.onnx"
    export_onnx("default", path, preset="real")
    return path


@pytest.fixture(scope="session")
def onnx_policy(onnx_path):
    """``onnx_path`` loaded for inference."""
    from jugglerl.deploy.export import OnnxPolicy

    return OnnxPolicy(onnx_path)
