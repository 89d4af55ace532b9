"""The same grid on a local two-worker Ray and in the local pool gives the same results table."""

from __future__ import annotations

import json

import pytest

from jugglerl.cli import main
from jugglerl.sweep.runners import SweepConfig, run_sweep
from tests.sweep.conftest import write_grid


@pytest.fixture
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_and_local_pool_give_the_same_table(tmp_path, fake_launcher, fake_log, local_ray):
    grid = write_grid(tmp_path)
    launcher = tuple(fake_launcher.split())
    on_ray = run_sweep(SweepConfig(grid=grid, out=tmp_path / "ray", ray="auto", launcher=launcher,
                                   show_progress=False))
    local = run_sweep(SweepConfig(grid=grid, out=tmp_path / "local", workers=2, launcher=launcher,
                                  show_progress=False))
    assert not on_ray.failed and on_ray.cached == 0 and len(on_ray.results) == 6
    assert json.dumps(on_ray.table, sort_keys=True) == json.dumps(local.table, sort_keys=True)
    assert {p.key for p in on_ray.plans} == {p.key for p in local.plans}  # the key is not the folder's


def test_missing_ray_is_one_line(tmp_path, capsys, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    assert main(["sweep", str(write_grid(tmp_path)), "--ray", "auto", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["jugglerl sweep: error: --ray needs Ray: pip install 'jugglerl[ray]' (or pip install 'ray>=2.40')"]
