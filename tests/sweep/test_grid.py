"""Grid files: one-line errors before any cell starts, expansion into cells, the shipped ablation grid."""

from __future__ import annotations

from dataclasses import replace
from importlib import resources

import pytest

from jugglerl.cli import main
from jugglerl.sweep.grid import EXPERIMENT_SETTINGS, expand, load_grid, rows
from tests.sweep.conftest import TINY_GRID, calls, write_grid

BAD_GRIDS = {
    "typo'd field": (TINY_GRID.replace("iterations: 1", "iteratons: 1"),
                     "base: unknown field 'iteratons'"),
    "unknown preset": (TINY_GRID.replace("preset: real", "preset: rael"), "unknown preset 'rael'"),
    "empty axis": (TINY_GRID.split("axes:")[0] + "axes:\n  ablation: []\n", "axes.ablation: empty axis"),
    "malformed YAML": (TINY_GRID.replace("seeds: [0, 1]", "seeds: [0, 1"), "not valid YAML at line"),
    "YAML alias": (TINY_GRID.replace("seeds: [0, 1]", "seeds: &s [0, 1]") + "again: *s\n",
                   "YAML aliases (*s) are not allowed"),
    "typo'd task field": (TINY_GRID.replace("rewards.xy=0", "rewards.xyz=0"), "row 'w/o r_xy': task override"),
    "typo'd twin field": (TINY_GRID.replace("kind: baseline", "knd: baseline"),
                          "row 'w/o LCP': twin: unknown twin config field"),
    "no budget": (TINY_GRID.replace("  iterations: 1\n", ""), "give one of iterations or minutes"),
    "wrong type": (TINY_GRID.replace("envs: 64", "envs: many"), "base.envs: expected an integer"),
    "unknown top-level key": (TINY_GRID + "seed: 3\n", "unknown field 'seed'"),
    "unknown setting": (TINY_GRID.replace("cap: 2}", "cap: 2, setting: fix}"), "has no setting 'fix'"),
}


@pytest.mark.parametrize("case", list(BAD_GRIDS))
def test_bad_grid_is_one_line_before_any_cell(case, tmp_path, capsys, fake_launcher, fake_log):
    text, expected = BAD_GRIDS[case]
    grid = write_grid(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(grid), "--out", str(out), "--launcher", fake_launcher, "--no-progress"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"jugglerl sweep: error: {grid}") and expected in lines[0], lines[0]
    assert calls(fake_log) == [] and not (out / "cells").exists()


def test_missing_grid_file(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "none.yaml")]) == 2
    assert "grid file not found" in capsys.readouterr().err


def test_expansion(tmp_path):
    text = TINY_GRID.replace("axes:\n", "axes:\n  lr:\n    - {name: lr1, set: [learning_rate=0.001]}\n"
                                        "    - {name: lr3, set: [learning_rate=0.003], paper: 1.5}\n")
    grid = load_grid(write_grid(tmp_path, text))
    rs = rows(grid)
    assert [r.name for r in rs] == ["lr1, full", "lr1, w/o r_xy", "lr1, w/o LCP", "lr3, full", "lr3, w/o r_xy",
                                    "lr3, w/o LCP"]
    assert rs[1].task == ("episode_length=250", "rewards.xy=0") and rs[1].set == ("learning_rate=0.001",)
    assert rs[2].twin == {"preset": "paper", "transport": {"kind": "baseline"}}
    assert [r.paper for r in rs] == [311.0, "fail", 200.2, 1.5, 1.5, 1.5]
    cells = expand(grid)
    assert len(cells) == 12 and [c.seed for c in cells[:4]] == [0, 1, 0, 1]
    c = cells[3]  # lr1, w/o r_xy, seed 1
    assert c.training.train.seed == 1 and c.training.train.num_envs == 64
    assert c.training.train.learning_rate == 0.001 and c.training.task.rewards.xy == 0.0
    assert c.training.task.episode_length == 250
    assert cells[4].twin.transport.kind == "baseline" and cells[0].twin.transport.kind == "lcp"


def test_settings_match_the_twin_experiments():
    from jugglerl.twin.config import twin_preset
    from jugglerl.twin.experiments import EXPERIMENTS, _settings

    assert tuple(EXPERIMENT_SETTINGS) == EXPERIMENTS
    for name in EXPERIMENTS:
        assert EXPERIMENT_SETTINGS[name] == tuple(s[0] for s in _settings(name, twin_preset("paper")))


def test_shipped_ablation_grid_validates(tmp_path):
    """The shipped grid is the real preset's default (tilt) recipe, each row turning off what it names."""
    from jugglerl.sweep.cells import plan_cells
    from jugglerl.training.config import PRESET_RECIPES

    path = resources.files("jugglerl") / "sweep" / "grids" / "ablations.yaml"
    grid = load_grid(path)
    assert grid.seeds == (34, 35, 36) and grid.base.iterations == 840 and grid.base.recipe is None
    assert grid.base.task == () and grid.base.set == ("update_precision=float32",) and grid.base.threads == 1
    papers = {r.name: (r.paper, r.paper_std) for r in rows(grid)}
    assert papers == {"full recipe": (311.0, 86.7), "w/o r_xy": ("fail", None), "w/o r_yaw": ("fail", None),
                      "w/o r_rpos": (58.7, 52.2), "w/o r_contact": (55.3, 56.0), "w/o r_smooth": (21.3, 19.6),
                      "w/o H-Pos DR": (0.5, 0.6), "w/o Rest. DR": (6.8, 5.2), "w/o Hgt. DR": (20.3, 18.6),
                      "w/o LCP": (200.2, 186.8)}
    cells = expand(grid)
    assert len(cells) == 30
    assert {c.training.train.recipe for c in cells} == {PRESET_RECIPES["real"]} == {"tilt"}
    task = {c.row.name: c.training.task for c in cells if c.seed == 34}
    full = task["full recipe"]
    assert full.dr.ball_xy == (-0.16, 0.16) and full.apex_features and full.episode_length == 250
    assert full.dr.restitution_low_prob == 0.2 and full.dr.ball_z_short_prob == 0.15
    for name, term in (("w/o r_xy", "xy"), ("w/o r_yaw", "spin"), ("w/o r_rpos", "rpos"),
                       ("w/o r_contact", "contact"), ("w/o r_smooth", "smooth")):
        assert getattr(task[name].rewards, term) == 0 and getattr(full.rewards, term) > 0, name
        assert task[name] == replace(full, rewards=replace(full.rewards, **{term: 0.0})), name  # nothing else
    dr = {name: task[name].dr for name in ("w/o H-Pos DR", "w/o Rest. DR", "w/o Hgt. DR")}
    assert dr["w/o H-Pos DR"] == replace(full.dr, ball_xy=(), quad_xy=())
    assert dr["w/o Rest. DR"] == replace(full.dr, restitution=(), restitution_low=(), restitution_low_prob=0.0)
    assert dr["w/o Hgt. DR"] == replace(full.dr, ball_z=(), ball_z_short=(), ball_z_short_prob=0.0)
    for name in dr:
        assert task[name] == replace(full, dr=dr[name]), name
    assert task["w/o LCP"] == full
    plans = {(p.row, p.seed): p for p in plan_cells(grid, cells, tmp_path)}
    lcp, base = plans[("w/o LCP", 34)], plans[("full recipe", 34)]
    assert lcp.train_key == base.train_key and lcp.key != base.key  # one training run, two cells
    assert "transport:\n  enabled: true\n  kind: baseline" in lcp.twin_yaml and base.twin_yaml is None
    assert len({p.key for p in plans.values()}) == 30


def test_planned_commands_parse_with_the_cli(tmp_path):
    """Every command a cell records is one the real CLI accepts (flags and values)."""
    import shlex

    from jugglerl.cli import build_parser
    from jugglerl.sweep.cells import plan_cells

    parser = build_parser()
    grid = load_grid(resources.files("jugglerl") / "sweep" / "grids" / "ablations.yaml")
    for plan in plan_cells(grid, expand(grid)[:3] + expand(grid)[-1:], tmp_path):
        for text in plan.commands():
            argv = shlex.split(text)
            assert argv[0] == "jugglerl"
            args = parser.parse_args(argv[1:])
            assert args.command in ("train", "eval", "experiment")
    train = parser.parse_args(shlex.split(plan.commands()[0])[1:])
    # the base is `jugglerl train --preset real --iterations 840 --seed S`, the float32 update pinned
    assert train.iterations == 840 and train.seed == 36 and train.recipe is None and train.preset == "real"
    assert train.set == ["update_precision=float32"] and not train.task  # the w/o LCP row: no --task
