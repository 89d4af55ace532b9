"""Merge `jugglerl compare` results of several policy seeds and one MBPP run into one Markdown table.

    python scripts/seed_grid_table.py MBPP_DIR POLICY_DIR [POLICY_DIR ...]

Each DIR holds a results.json written by `jugglerl compare heights|restitution`. Prints one row per
swept value: every seed's successful hits and survival, the seeds' mean, MBPP, and whether every seed
is >= MBPP.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    mbpp = json.loads((Path(argv[0]) / "results.json").read_text())
    seeds = [json.loads((Path(d) / "results.json").read_text()) for d in argv[1:]]
    values = mbpp["values"]
    for s in seeds:
        if s["values"] != values:
            raise SystemExit(f"swept values differ: {s['values']} vs {values}")
    var = mbpp["variable"].replace("_", " ")
    head = [var] + [f"seed {i}: hits / survival" for i in range(len(seeds))]
    head += ["seeds' mean", "MBPP", "every seed >= MBPP"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for k, v in enumerate(values):
        cells = [s["cells"]["policy"][k] for s in seeds]
        m = mbpp["cells"]["mbpp"][k]
        hits = [c["mean_successful_hits"] for c in cells]
        row = [f"{v:g}"] + [f"{c['mean_successful_hits']:.1f} / {100 * c['survival_rate']:.0f} %" for c in cells]
        row += [f"{sum(hits) / len(hits):.1f}", f"{m['mean_successful_hits']:.1f} / {100 * m['survival_rate']:.0f} %",
                "yes" if min(hits) >= m["mean_successful_hits"] else "no"]
        print("| " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
