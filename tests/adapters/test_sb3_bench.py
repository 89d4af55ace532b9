"""``jugglerl bench --sb3``: SB3's PPO throughput on the batched VecEnv and on a DummyVecEnv of single envs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from jugglerl.adapters.sb3_bench import SB3BenchConfig, bench_sb3
from jugglerl.cli import main


def test_bench_sb3_writes_one_record_per_vec_env(tmp_path: Path, capsys) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "sb3.json"
    rc = main(["bench", "--sb3", "--envs", "8", "--sb3-single", "2", "--iterations", "1", "--repeats", "1",
               "--no-progress", "--json", str(out)])
    assert rc == 0
    records = json.loads(out.read_text())
    assert [(r["vec_env"], r["envs"]) for r in records] == [("JuggleSB3VecEnv", 8), ("DummyVecEnv", 2)]
    for r in records:
        assert set(r) == {"vec_env", "envs", "env_steps_per_s"} and r["env_steps_per_s"] > 0
    assert "env-steps/s" in capsys.readouterr().out


def test_bench_sb3_rates_are_the_median_of_the_repeats() -> None:
    pytest.importorskip("stable_baselines3")
    (rec,) = bench_sb3([4], 0, SB3BenchConfig(iterations=1, repeats=3, max_batch_size=16))
    assert len(rec["_rates"]) == 3 and rec["env_steps_per_s"] == sorted(rec["_rates"])[1]


def test_bench_sb3_without_stable_baselines3_is_a_one_line_error(monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # makes `import stable_baselines3` fail
    assert main(["bench", "--sb3", "--envs", "4"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "jugglerl bench: error: the SB3 benchmark needs stable-baselines3: pip install 'jugglerl[sb3]'"


def test_bench_sb3_bad_input_exits_2(capsys) -> None:
    assert main(["bench", "--sb3", "--train"]) == 2
    assert "different benchmarks" in capsys.readouterr().err
    assert main(["bench", "--sb3", "--sb3-single", "-1"]) == 2
    assert main(["bench", "--sb3", "--iterations", "0"]) == 2
