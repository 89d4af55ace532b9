"""Shared fixtures, and the default selection: tests marked ``slow`` run only when asked for."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

_SLOW_DESELECTED = pytest.StashKey[int]()
"""How many tests the default selection left out for being marked ``slow``."""


def _named_files(config: pytest.Config) -> set[Path]:
    """The test files named on the command line (a file or a node id in it; directories do not count)."""
    root = Path(config.invocation_params.dir)
    paths = ((root / arg.split("::")[0]).resolve() for arg in config.args)
    return {p for p in paths if p.is_file()}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Deselect the tests marked ``slow`` unless a ``-m`` expression chooses the selection (``-m slow``
    runs only them, ``-m "slow or not slow"`` everything) or their file is named on the command line."""
    if config.getoption("markexpr"):
        return
    named = _named_files(config)
    slow = [i for i in items if i.get_closest_marker("slow") is not None and i.path.resolve() not in named]
    if slow:
        config.hook.pytest_deselected(items=slow)
        dropped = set(map(id, slow))
        items[:] = [i for i in items if id(i) not in dropped]
        config.stash[_SLOW_DESELECTED] = len(slow)


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    n = config.stash.get(_SLOW_DESELECTED, 0)
    if n:
        terminalreporter.write_line(f"{n} tests marked slow were deselected; "
                                    "`python -m pytest -q -m slow -n 0` runs them")


def _identity_compile(fn=None, **_options):
    return fn if fn is not None else (lambda f: f)


def _train_eagerly(monkeypatch: pytest.MonkeyPatch) -> None:
    import jugglerl.training.train as train_module
    from jugglerl.task.env import JuggleEnv

    def eager_env(*args, compiled: bool = False, **kwargs) -> JuggleEnv:
        return JuggleEnv(*args, **kwargs)

    monkeypatch.setattr(torch, "compile", _identity_compile)
    monkeypatch.setattr(train_module, "JuggleEnv", eager_env)


@pytest.fixture
def eager_training(monkeypatch):
    """Training without torch.compile: tests train a few iterations of tiny batches, where compiling
    (20-60 s per graph) does not pay. ``torch.compile`` returns the function unchanged (FastPPO's losses
    run eagerly) and training rolls out on the eager simulator (the rows implementation; the fused
    one is slow uncompiled)."""
    _train_eagerly(monkeypatch)


@pytest.fixture(scope="module")
def eager_training_module():
    """``eager_training`` for a whole module: for module-scoped fixtures that train (they are set up before
    any function-scoped fixture)."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        _train_eagerly(monkeypatch)
        yield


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
