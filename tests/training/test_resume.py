"""kill -9 during training, then --resume: the learning curve continues as one run."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from jugglerl.cli import main


def _rows(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_kill_9_then_resume_continues_curve_wall_time_and_env_steps(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "jugglerl.cli", "train", "--envs", "16", "--iterations", "400", "--out", str(out),
           "--set", "save_interval=2", "--no-progress", "--threads", "1"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    curve = out / "curve.csv"
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end:  # kill once a checkpoint exists and rows run past it
            if (out / "model_latest.pt").exists() and curve.exists() and len(_rows(curve)) >= 3 \
                    and len(_rows(curve)) % 2 == 1:
                break
            assert proc.poll() is None, proc.communicate()[1]
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = _rows(curve)
    at = torch.load(out / "model_latest.pt", weights_only=True)["iter"]
    assert main(["train", "--envs", "16", "--iterations", str(at + 3), "--out", str(out), "--set", "save_interval=2",
                 "--no-progress", "--threads", "1", "--resume"]) == 0
    rows = _rows(curve)
    its = [int(r["iteration"]) for r in rows]
    assert its == list(range(1, len(its) + 1)), its  # no iteration repeated, none missing
    steps = [int(r["env_steps"]) for r in rows]
    assert all(b > a for a, b in zip(steps, steps[1:], strict=False)), steps
    wall = [float(r["wall_s"]) for r in rows]
    assert all(b >= a for a, b in zip(wall, wall[1:], strict=False)), wall  # wall time continues
    assert len(rows) >= len(before) - 1 + 3 - 1
    assert len(rows) == at + 3  # --iterations is the run's total
    # the curves command draws it as one run
    from jugglerl.viz.curves import read_curve

    c = read_curve(out)
    assert len(c.env_steps) == len(rows) and (c.minutes[1:] >= c.minutes[:-1]).all()


def test_curves_reads_an_old_resumed_curve_as_one_run(tmp_path):
    """Curves written before the fix (repeated iterations, wall time restarting at 0) draw as one run."""
    from jugglerl.viz.curves import read_curve

    run = tmp_path / "old"
    run.mkdir()
    fields = ("iteration", "env_steps", "wall_s", "env_steps_per_s", "mean_successful_hits",
              "smoothed_successful_hits", "action_std")
    rows = [(1, 256, 1.0), (2, 512, 2.0), (3, 768, 3.0), (3, 768, 0.9), (4, 1024, 1.9)]  # resumed from it 2
    with (run / "curve.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(fields)
        for it, st, wall in rows:
            w.writerow([it, st, wall, 1000, 1.0, 1.0, 0.5])
    c = read_curve(run)
    assert list(c.env_steps) == [256, 512, 768, 1024]
    assert list(c.minutes * 60) == pytest.approx([1.0, 2.0, 2.9, 3.9])
