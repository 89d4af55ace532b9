"""Release-height comparison: one evaluate call per (controller, height), table and plot."""

import json
from dataclasses import replace

import pytest

from jugglerl.evaluation.compare import compare_heights, heights_table
from jugglerl.evaluation.evaluate import EvalResult
from jugglerl.registry import make_task
from jugglerl.viz.compare import plot_heights


def _fake_result(mean: float) -> EvalResult:
    return EvalResult(mean_successful_hits=mean, std_successful_hits=1.0, min_successful_hits=0,
                      max_successful_hits=mean + 1, survival_rate=0.5, cycle_limited_max_hits=51.7,
                      fraction_of_cycle_limit=mean / 51.7, mean_apex_error_m=0.05, mean_contact_radius_m=0.01,
                      mean_hits=mean, mean_episode_s=30.0, episodes=3, seconds=60.0, preset="paper-sim", seed=0)


def test_compare_heights_runs_every_cell_with_the_fixed_release_height(tmp_path):
    calls = []

    def make(name, task, n):
        return (name, task.release_height), f"{name}-label"

    def fake_eval(ctrl, task, episodes, seconds, seed):
        calls.append((ctrl, task.dr.ball_z, episodes))
        r = _fake_result(10.0 * task.release_height + (1 if ctrl[0] == "mbpp" else 0))
        if ctrl[0] == "mbpp":  # the policy's cells stand for result files from before the apex columns
            r = replace(r, mean_apex_z_m=2.84, apex_below_window=0.6, apex_above_window=0.0,
                        apex_window_m=[2.85, 3.2])
        return r

    cmp = compare_heights(make, ["policy", "mbpp"], lambda h: make_task("paper-sim", release_height=h),
                          [2.0, 4.0], 3, 60.0, 0, fake_eval)
    assert [c[0] for c in calls] == [("policy", 2.0), ("policy", 4.0), ("mbpp", 2.0), ("mbpp", 4.0)]
    assert all(c[1] == () and c[2] == 3 for c in calls)  # release randomisation off, episodes passed on
    table = heights_table(cmp)
    assert "| 4 | 40.0 ± 1.0 | 50% | nan | n/a | 41.0 ± 1.0 | 50% | nan | 2.840, 60% below |" in table
    data = json.loads(json.dumps(cmp.to_dict()))
    assert data["cells"]["mbpp"][1]["mean_successful_hits"] == 41.0 and data["labels"]["policy"] == "policy-label"
    png = plot_heights(cmp, tmp_path / "h.png")
    assert png.stat().st_size > 1000


def test_empty_heights_raise():
    with pytest.raises(ValueError, match="heights"):
        compare_heights(lambda *a: (None, ""), ["mbpp"], lambda h: make_task("paper-sim"), [], 1, 1.0, 0,
                        lambda *a, **k: None)


def test_cli_eval_mbpp_and_compare_write_their_outputs(tmp_path):
    from jugglerl.cli import main

    out = tmp_path / "e.json"
    assert main(["eval", "--controller", "mbpp", "--preset", "paper-sim", "--release-height", "4.0",
                 "--episodes", "2", "--seconds", "1", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["controller"] == "mbpp" and d["episodes"] == 2
    folder = tmp_path / "cmp"
    assert main(["compare", "heights", "--heights", "4.0", "--controllers", "mbpp", "--episodes", "2",
                 "--seconds", "1", "--out", str(folder)]) == 0
    assert {p.name for p in folder.iterdir()} == {"results.json", "table.md", "heights.png"}


def test_json_round_trip():
    from jugglerl.evaluation.compare import HeightsComparison, load_comparison

    cmp = HeightsComparison("paper-sim", [3.0], 3, 60.0, 0, {"mbpp": [_fake_result(5.0)]}, {"mbpp": "mbpp"})
    back = load_comparison(json.loads(json.dumps(cmp.to_dict())))
    assert json.dumps(back.to_dict()) == json.dumps(cmp.to_dict())  # (NaN fields compare as text)


def test_compare_restitution_fixes_e_and_the_release_height(tmp_path):
    """Each cell runs with the restitution and the release height fixed (their randomisation off); the
    outputs are written and the JSON records the sweep."""
    from jugglerl.cli import main

    folder = tmp_path / "rest"
    assert main(["compare", "restitution", "--restitutions", "0.75", "0.9", "--controllers", "mbpp",
                 "--episodes", "2", "--seconds", "1", "--release-height", "4.0", "--out", str(folder)]) == 0
    assert {p.name for p in folder.iterdir()} == {"results.json", "table.md", "restitution.png"}
    d = json.loads((folder / "results.json").read_text())
    assert d["variable"] == "restitution" and d["values"] == [0.75, 0.9]
    # the physical limit of the sweep (evaluation/feasibility.py) is recorded and shown in the table
    assert 0.45 < d["limits"]["restitution_floor"] < 0.55
    share = d["limits"]["racket_speed_share"]
    assert len(share) == 2 and 0.0 < share[1] < share[0] < 1.0
    table = (folder / "table.md").read_text()
    assert "racket speed needed" in table and "impossible below restitution" in table
    assert d["fixed"] == {"release_height": 4.0}
    assert "sweet-spot restitution" in (folder / "table.md").read_text()
    assert main(["compare", "restitution", "--restitutions", "1.5", "--controllers", "mbpp", "--out",
                 str(tmp_path / "bad")]) == 2


def test_restitution_sweep_tasks_fix_e():
    from jugglerl.registry import make_task

    t = make_task("paper-sim", release_height=3.5, restitution=0.9)
    assert t.dr.restitution == () and t.dr.ball_z == () and t.sim.racket.e_sweet == 0.9


def test_compare_restitution_defaults_to_a_release_height_inside_the_preset(tmp_path):
    """Without --release-height the sweep runs at 3.5 m in paper-sim (issue 11's measurement) and at the
    preset's nominal release height elsewhere (1.75 m in real: 3.5 m is outside its 1.5-2.0 m range)."""
    from jugglerl.cli import main
    from jugglerl.evaluation.compare import restitution_release_height

    assert restitution_release_height("paper-sim") == 3.5
    assert restitution_release_height("real") == restitution_release_height("twin") == 1.75
    folder = tmp_path / "rest"
    assert main(["compare", "restitution", "--preset", "real", "--restitutions", "0.8", "--controllers", "mbpp",
                 "--episodes", "1", "--seconds", "1", "--out", str(folder), "--no-progress"]) == 0
    assert json.loads((folder / "results.json").read_text())["fixed"] == {"release_height": 1.75}


@pytest.mark.parametrize("what", ["heights", "restitution"])
def test_compare_reads_its_params_file(tmp_path, what):
    """--params is applied, not silently ignored: a missing file fails before any cell runs, and an
    empty one is rejected with its reason."""
    from jugglerl.cli import main

    out = tmp_path / "cmp"
    args = ["compare", what, "--controllers", "mbpp", "--episodes", "1", "--seconds", "1", "--out", str(out)]
    assert main([*args, "--params", str(tmp_path / "missing.yaml")]) == 2
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert main([*args, "--params", str(empty)]) == 2
    assert not out.exists()
