"""The ``jugglerl bench`` command: JSON records and bad input."""

from __future__ import annotations

import json
from pathlib import Path

from jugglerl.cli import main


def test_bench_writes_json_records(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench.json"
    rc = main(["bench", "--envs", "8", "32", "--mode", "eager", "--repeats", "2", "--steps", "3",
               "--json", str(out)])
    assert rc == 0
    records = json.loads(out.read_text())
    assert [(r["envs"], r["mode"]) for r in records] == [(8, "eager"), (32, "eager")]
    for r in records:
        assert set(r) == {"envs", "mode", "env_steps_per_s", "peak_mem_mb"}
        assert r["env_steps_per_s"] > 0 and r["peak_mem_mb"] > 0
    assert "M env-steps/s" in capsys.readouterr().out


def test_bench_bad_input_exits_2(capsys) -> None:
    assert main(["bench", "--device", "tpu", "--envs", "4", "--mode", "eager", "--steps", "1"]) == 2
    assert "unknown device" in capsys.readouterr().err
    assert main(["bench", "--envs", "0", "--mode", "eager"]) == 2
    assert main(["bench", "--repeats", "0", "--mode", "eager"]) == 2
