"""``jugglerl bench --train``: the training-throughput benchmark runs the real loop and reports it."""

from __future__ import annotations

import json

import pytest

from jugglerl.cli import main
from jugglerl.training.config import TrainConfig
from jugglerl.training.throughput import BASELINE_OVERRIDES, Variant, baseline_variant, measure_training


def test_bench_train_cli_writes_records(tmp_path, capsys):
    out = tmp_path / "train.json"
    assert main(["bench", "--train", "--baseline", "--envs", "64", "--threads", "1", "--iterations", "1",
                 "--repeats", "2", "--warmup-iterations", "1", "--variant", "parallel_update=0",
                 "--json", str(out)]) == 0
    records = json.loads(out.read_text())
    assert [r["name"] for r in records] == ["baseline", "default", "parallel_update=0"]
    base, default = records[0], records[1]
    assert base["fast_update"] is False and base["compiled_physics"] is False and default["fast_update"] is True
    assert base["compiled_task"] is False and base["compile_act"] is False and default["compiled_task"] is True
    assert records[2]["fast_update"] is True
    for r in records:
        assert r["num_envs"] == 64 and r["threads"] == 1 and len(r["rates"]) == 2
        assert r["env_steps_per_s"] > 0 and r["rollout_s"] > 0 and r["update_s"] > 0
        # the rate is the batch over the two phases' time
        assert r["rollout_env_steps_per_s"] == pytest.approx(64 * 16 / r["rollout_s"])
    assert base["speedup"] == 1.0
    assert "speed-up" in capsys.readouterr().out


def test_measure_training_validates() -> None:
    with pytest.raises(ValueError, match="variant"):
        measure_training([])
    with pytest.raises(ValueError, match="iterations"):
        measure_training([Variant("x", TrainConfig(num_envs=8))], iterations=0)


def test_baseline_is_the_loop_before_issue_12() -> None:
    cfg = baseline_variant(TrainConfig(num_envs=8)).cfg
    assert all(getattr(cfg, k) == v for k, v in BASELINE_OVERRIDES.items()) and cfg.num_envs == 8


def test_bench_train_errors_are_one_line(capsys):
    assert main(["bench", "--train", "--envs", "8", "16"]) == 2
    assert main(["bench", "--train", "--mbpp"]) == 2
    assert main(["bench", "--train", "--set", "nope=1"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 3
