"""kill -9 of a running sweep loses only the cells that were running; a rerun finishes just those."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from jugglerl.cli import main
from tests.sweep.conftest import calls, write_grid


def _finished(out) -> set[str]:
    return {p.parent.name for p in (out / "cells").glob("*/result.json")}


def test_kill_9_then_rerun_runs_only_unfinished_cells(tmp_path, fake_launcher, fake_log):
    grid, out = write_grid(tmp_path), tmp_path / "out"
    env = {**os.environ, "FAKE_JUGGLERL_SLEEP": "1.5", "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-m", "jugglerl.cli", "sweep", str(grid), "--out", str(out),
                             "--launcher", fake_launcher, "--workers", "1", "--no-progress"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not _finished(out) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = _finished(out)
    assert 1 <= len(done) < 6, proc.stderr.read().decode()
    policies = sorted((out / "runs").glob("*/policy.pt"))
    time.sleep(2.0)  # a training that outlived the sweep would write its policy.pt by now
    assert sorted((out / "runs").glob("*/policy.pt")) == policies
    results = {k: (out / "cells" / k / "result.json").read_text() for k in done}

    fake_log.unlink()
    assert main(["sweep", str(grid), "--out", str(out), "--launcher", fake_launcher, "--no-progress"]) == 0
    rerun = calls(fake_log)
    assert rerun and not {line.split()[1] for line in rerun} & done  # no finished cell ran again
    assert len(_finished(out)) == 6
    assert {k: (out / "cells" / k / "result.json").read_text() for k in done} == results
    assert all(r["done"] == 2 for r in json.loads((out / "tiny.json").read_text())["rows"])
