import json

import pytest

from jugglerl.cli import main
from jugglerl.twin.experiments import EXPERIMENTS, PAPER


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_experiment_on_a_tiny_budget(tmp_path, name, capsys):
    out = tmp_path / name
    rc = main(["experiment", name, "--trials", "2", "--cap", "1.0", "--out", str(out),
               "--json", str(tmp_path / "r.json"), "--seed", "2"])
    assert rc == 0
    res = json.loads((tmp_path / "r.json").read_text())
    assert set(res["settings"]) == set(PAPER[name])
    for s in res["settings"].values():
        assert len(s["trials"]) == 2
        assert s["max"] == max(s["trials"]) and s["min"] == min(s["trials"])
        assert s["mean"] == pytest.approx(sum(s["trials"]) / 2)
        assert all(t <= 1.0 + 1e-6 for t in s["trial_seconds"])
        # real-world's two release settings share one lockstep batch; the others run alone
        assert s["batch"] == (["fixed", "varying"] if name == "real-world" else [k for k in res["settings"]
                                                                                 if res["settings"][k] is s])
    assert res["protocol"]["trial_cap_s"] == 1.0 and "battery" in res["protocol"]
    md = (out / f"{name}.md").read_text()
    assert "paper" in md and (out / f"{name}_trials.png").exists()
    if name == "behaviour":
        for f in ("xyz", "z", "contacts", "apex"):
            assert (out / f"behaviour_{f}.png").exists()
    assert "trial 2 ended" in capsys.readouterr().err or "trial 1 ended" in capsys.readouterr().err


def test_unknown_twin_is_a_one_line_error(capsys):
    assert main(["experiment", "lcp", "--twin", "nope"]) == 2
    assert "valid: ideal, paper" in capsys.readouterr().err


@pytest.mark.usefixtures("eager_training")
def test_a_bounce_feature_policy_runs_in_the_twin(tmp_path):
    """The twin builds whatever observation the loaded policy needs (here 26-d, via deploy's runtime)."""
    from jugglerl.training.config import TrainConfig
    from jugglerl.training.train import train

    run = tmp_path / "run"
    train(TrainConfig(num_envs=16, steps_per_env=4, recipe="adaptive", threads=1), run, iterations=1, progress=False)
    out = tmp_path / "exp"
    assert main(["experiment", "lcp", "--trials", "1", "--cap", "0.5", "--checkpoint", str(run / "policy.pt"),
                 "--out", str(out), "--no-progress"]) == 0
    res = json.loads((out / "lcp.json").read_text())
    for s in res["settings"].values():
        assert s["details"][0]["failsafe"].get("non_finite_action", 0) == 0
        assert s["trial_seconds"][0] > 0


@pytest.mark.parametrize("trials", ["0", "-1", "1000000000"])
def test_trial_counts_outside_the_batch_limit_fail_with_a_message(trials, capsys):
    assert main(["experiment", "real-world", "--trials", trials, "--no-progress"]) == 2
    assert "trials must be in [1, 10000]" in capsys.readouterr().err
