from __future__ import annotations

import warnings

import pytest


@pytest.fixture(scope="session")
def wrong_width_onnx(tmp_path_factory):
    """A model with the right names but a 23-d input."""
    import torch

    path = tmp_path_factory.mktemp("onnx_bad") / "w23.onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(torch.nn.Linear(23, 4), (torch.zeros(1, 23),), str(path), input_names=["obs"],
                          output_names=["action"], opset_version=18, dynamo=False)
    return path
