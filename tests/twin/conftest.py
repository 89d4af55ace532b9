from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def twin_onnx_path(tmp_path_factory):
    """The shipped `real` policy exported once for the twin tests."""
    from jugglerl.deploy.export import export_onnx

    path = tmp_path_factory.mktemp("twin_onnx") / "policy.onnx"
    export_onnx("default", path, preset="real")
    return path


@pytest.fixture(scope="session")
def onnx_policy(twin_onnx_path):
    from jugglerl.deploy.export import OnnxPolicy

    return OnnxPolicy(twin_onnx_path)
