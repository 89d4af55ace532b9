"""Optional Rerun export: without rerun-sdk a clear error; with it, an .rrd recording."""

from __future__ import annotations

import importlib.util

import pytest

from jugglerl.task.config import TaskConfig
from jugglerl.training.checkpoints import load_policy
from jugglerl.viz.rerun_export import write_rrd
from jugglerl.viz.trajectory import rollout


@pytest.fixture(scope="module")
def traj():
    return rollout(load_policy("default", preset="real"), TaskConfig.preset("real"), seconds=1.0, seed=0)


@pytest.mark.skipif(importlib.util.find_spec("rerun") is not None, reason="rerun-sdk is installed")
def test_clear_error_without_rerun(tmp_path, traj):
    with pytest.raises(ValueError, match=r"pip install 'jugglerl\[rerun\]'"):
        write_rrd(traj, tmp_path / "x.rrd")


def test_writes_rrd(tmp_path, traj):
    pytest.importorskip("rerun", reason="optional extra rerun-sdk not installed (pip install 'jugglerl[rerun]')")
    short = write_rrd(traj, tmp_path / "a.rrd")
    data = short.read_bytes()
    assert data[:4] == b"RRF2"  # the Rerun file format's magic
    longer = rollout(load_policy("default", preset="real"), TaskConfig.preset("real"), seconds=3.0, seed=0)
    assert write_rrd(longer, tmp_path / "b.rrd").stat().st_size > len(data)
