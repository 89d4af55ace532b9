"""A stand-in for the jugglerl CLI in sweep tests: train/eval/experiment write the files the real commands
write (a training run's policy.pt and curve.csv), with numbers that depend only on the training flags, in a
fraction of a second.

Each call appends 'COMMAND FOLDER-NAME' to the file named by $FAKE_JUGGLERL_LOG; $FAKE_JUGGLERL_SLEEP
seconds of sleep per training run (default 0)."""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path


def _flag(argv: list[str], name: str) -> str:
    return argv[argv.index(name) + 1]


def main(argv: list[str]) -> int:
    command = argv[0]
    if command == "train":
        out = Path(_flag(argv, "--out"))
        where = out.name
    elif command == "eval":
        where = Path(_flag(argv, "--json")).parent.name
    else:
        where = Path(_flag(argv, "--out")).parent.name
    log = os.environ.get("FAKE_JUGGLERL_LOG")
    if log:
        with open(log, "a") as f:
            f.write(f"{command} {where}\n")
    if command == "train":
        time.sleep(float(os.environ.get("FAKE_JUGGLERL_SLEEP", "0")))
        flags = [a for a in argv[1:] if not a.startswith("/") and a != str(out)]
        score = int(hashlib.sha256(" ".join(flags).encode()).hexdigest()[:6], 16) % 1000 / 10.0
        out.mkdir(parents=True, exist_ok=True)
        (out / "policy.pt").write_text(json.dumps({"score": score}))
        (out / "curve.csv").write_text("iteration,env_steps,wall_s,env_steps_per_s,mean_successful_hits,"
                                       "smoothed_successful_hits,action_std\n"
                                       + "".join(f"{i},{64 * i},{i},64,{'nan' if i == 1 else score * i / 3},0,0.5\n"
                                                 for i in (1, 2, 3)))
        return 0
    score = json.loads(Path(_flag(argv, "--checkpoint")).read_text())["score"]
    if command == "eval":
        Path(_flag(argv, "--json")).write_text(json.dumps(
            {"mean_successful_hits": score, "std_successful_hits": 1.0, "survival_rate": 0.5, "episodes": 2}))
        return 0
    name, out = argv[1], Path(_flag(argv, "--out"))
    out.mkdir(parents=True, exist_ok=True)
    twin = _flag(argv, "--twin")
    bonus = 1.0 if twin.endswith(".yaml") else 0.0
    result = {"experiment": name, "settings": {"fixed": {"mean": 3 * score + bonus, "std": 0.0, "trials": [1]},
                                               "varying": {"mean": score, "std": 0.0, "trials": [1]}}}
    (out / f"{name}.json").write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
