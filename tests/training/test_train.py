"""Training: a short smoke run improves, resume continues, guards, torchrun + gloo."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from jugglerl.cli import main
from jugglerl.training.config import TrainConfig
from jugglerl.training.runner import TrainingDiverged
from jugglerl.training.train import train


def _curve(run: Path) -> list[dict]:
    with (run / "curve.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_smoke_run_improves_episode_length(tmp_path):
    """Within 30 short iterations PPO keeps the ball up longer than the initial hovering policy."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    # the paper's own randomisation: the wider training default makes the first 30 iterations slower
    cfg = TrainConfig(num_envs=512, seed=3, threads=2, save_interval=10, recipe="paper")
    train(cfg, tmp_path / "run", iterations=30, progress=False)
    ea = EventAccumulator(str(tmp_path / "run"))
    ea.Reload()
    lengths = [s.value for s in ea.Scalars("/episode/length_s")]
    first, last = sum(lengths[:5]) / 5, sum(lengths[-5:]) / 5
    assert last > 1.2 * first, (first, last)
    assert len(_curve(tmp_path / "run")) == 30
    assert (tmp_path / "run" / "policy.pt").exists() and (tmp_path / "run" / "config.yaml").exists()


def test_out_refuses_overwrite_and_resume_continues(tmp_path):
    out = tmp_path / "run"
    cfg = TrainConfig(num_envs=64, save_interval=1)
    train(cfg, out, iterations=2, progress=False)
    with pytest.raises(FileExistsError, match="--resume"):
        train(cfg, out, iterations=1, progress=False)
    state = torch.load(out / "model_latest.pt", weights_only=False)
    assert state["iter"] == 2
    train(cfg, out, iterations=4, progress=False, resume=True)  # --iterations is the run's total
    state = torch.load(out / "model_latest.pt", weights_only=False)
    assert state["iter"] == 4
    rows = _curve(out)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    train(cfg, out, iterations=1, progress=False, force=True)
    assert len(_curve(out)) == 1


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["train", "--iterations", "1", "--envs", "8", "--device", "tpu", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "device" in err
    with pytest.raises(SystemExit) as exc:
        main(["train", "--preset", "nope"])
    assert exc.value.code == 2
    assert main(["train", "--resume", "--iterations", "1", "--out", str(tmp_path / "missing")]) == 2


def test_nan_stops_training_and_keeps_last_checkpoint(tmp_path, monkeypatch):
    from jugglerl.task import rewards

    out = tmp_path / "run"
    cfg = TrainConfig(num_envs=32, save_interval=1)
    train(cfg, out, iterations=2, progress=False)
    good = (out / "model_latest.pt").read_bytes()
    original = rewards.reward_terms

    def broken(*args, **kwargs):
        terms = original(*args, **kwargs)
        terms["smooth"] = terms["smooth"] * float("nan")
        return terms

    monkeypatch.setattr("jugglerl.task.step.reward_terms", broken)
    with pytest.raises(TrainingDiverged, match=r"iteration 2: non-finite reward term\(s\) \['smooth'\]"):
        train(cfg, out, iterations=4, progress=False, resume=True)
    assert (out / "model_latest.pt").read_bytes() == good


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("torchrun") is None and not Path(sys.executable).with_name("torchrun").exists(),
                    reason="torchrun not installed")
def test_torchrun_gloo_two_cpu_processes(tmp_path):
    torchrun = shutil.which("torchrun") or str(Path(sys.executable).with_name("torchrun"))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [torchrun, "--standalone", "--nproc_per_node", "2", "-m", "jugglerl.cli", "train", "--iterations", "2",
           "--envs", "64", "--threads", "1", "--no-progress", "--out", str(tmp_path / "ddp")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _curve(tmp_path / "ddp")
    assert len(rows) == 2
    # two ranks x 64 envs x 16 steps per iteration
    assert int(rows[-1]["env_steps"]) == 2 * 2 * 64 * 16


def parse_overrides(items):
    from jugglerl.overrides import parse_fields
    from jugglerl.training.config import TrainConfig

    return parse_fields(TrainConfig, items, "--set")


def test_set_overrides_parse_and_reject():

    assert parse_overrides(["entropy_coef=0.01", "hidden_dims=128,128", "num_epochs=3"]) == {
        "entropy_coef": 0.01, "hidden_dims": (128, 128), "num_epochs": 3}
    with pytest.raises(ValueError, match="FIELD one of"):
        parse_overrides(["nope=1"])
    with pytest.raises(ValueError, match="not a valid int"):
        parse_overrides(["num_epochs=x"])
    assert parse_overrides(["init_thrust_at_hover=off", "task_overrides=dr.ball_xy=-0.1,0.1;rewards.xy=0"]) == {
        "init_thrust_at_hover": False, "task_overrides": ("dr.ball_xy=-0.1,0.1", "rewards.xy=0")}
    assert parse_overrides(["task_overrides="]) == {"task_overrides": ()}
    for bad in ("init_thrust_at_hover=ture", "hidden_dims=64,6.5", "entropy_coef=nan", "gamma=0.9x"):
        with pytest.raises(ValueError, match=bad.partition("=")[0]):
            parse_overrides([bad])


def test_task_overrides_dotted_typed_and_validated():
    from jugglerl.task.config import TaskConfig
    from jugglerl.task.overrides import apply_task_overrides

    base = TaskConfig.preset("real")
    t = apply_task_overrides(base, ["rewards.xy=0", "dr.ball_xy=-0.1,0.1", "episode_length=250",
                                    "dr.ball_mass=", "sim.racket.e_outer=0.5", "wrong_hit_terminates=off"])
    assert t.rewards.xy == 0.0 and t.rewards.hit == base.rewards.hit
    assert t.dr.ball_xy == (-0.1, 0.1) and t.dr.ball_mass == () and t.episode_length == 250
    assert t.sim.racket.e_outer == 0.5 and t.wrong_hit_terminates is False
    assert base.rewards.xy == 1.0  # the preset is untouched
    for bad, msg in [("rewards.nope=1", "valid: hit, apex"), ("rewards=1", "is a group"),
                     ("episode_length=x", "not a valid int"), ("episode_length", "FIELD=VALUE"),
                     ("episode_length.x=1", "no sub-fields"), ("dr.ball_xy=0.2,0.1", "lo <= hi")]:
        with pytest.raises(ValueError, match=msg):
            apply_task_overrides(base, [bad])


def test_train_cli_saves_task_overrides(tmp_path):
    import yaml

    out = tmp_path / "run"
    assert main(["train", "--iterations", "1", "--envs", "16", "--threads", "1", "--no-progress", "--out",
                 str(out), "--task", "episode_length=7", "--task", "rewards.spin=0"]) == 0
    meta = yaml.safe_load((out / "config.yaml").read_text())
    assert meta["task"]["episode_length"] == 7 and meta["task"]["rewards"]["spin"] == 0.0
    # the recipe's overrides (the real preset's 'tilt': wider release x, y, bounce and apex features,
    # apex shaping, ...) come first, --task after them
    assert meta["train"]["recipe"] == "tilt"  # the real preset's own
    assert meta["train"]["task_overrides"] == ["episode_length=7", "rewards.spin=0"]
    assert meta["task"]["dr"]["ball_xy"] == [-0.16, 0.16] and meta["task"]["bounce_features"] is True
    assert meta["task"]["rewards"]["apex_shaping"] == 25.0
    out2 = tmp_path / "plain"
    assert main(["train", "--iterations", "1", "--envs", "16", "--threads", "1", "--no-progress", "--out",
                 str(out2), "--recipe", "paper"]) == 0
    meta = yaml.safe_load((out2 / "config.yaml").read_text())
    assert meta["task"]["dr"]["ball_xy"] == [-0.07, 0.07] and meta["train"]["task_overrides"] == []
    assert meta["task"]["bounce_features"] is False and meta["task"]["rewards"]["apex_shaping"] == 0.0
    from jugglerl.training.checkpoints import load_policy

    assert load_policy(out / "policy.pt").obs_dim == 28 and load_policy(out2 / "policy.pt").obs_dim == 24
    assert main(["train", "--iterations", "1", "--out", str(tmp_path / "bad"), "--task", "nope=1"]) == 2


def test_train_cli_notes_a_task_override_that_changes_nothing(tmp_path, capsys):
    assert main(["train", "--iterations", "1", "--envs", "16", "--threads", "1", "--no-progress", "--out",
                 str(tmp_path / "run"), "--task", "dr.ball_xy=-0.16,0.16", "--task", "rewards.spin=0"]) == 0
    err = capsys.readouterr().err
    assert "--task dr.ball_xy=-0.16,0.16 changes nothing" in err and "'tilt'" in err
    assert "rewards.spin" not in err


def test_finite_check_fast_path_is_exact() -> None:
    from jugglerl.training.runner import _all_finite

    x = torch.randn(64, 5)
    assert _all_finite(x)
    for bad in (float("nan"), float("inf"), -float("inf")):
        y = x.clone()
        y[17, 3] = bad
        assert not _all_finite(y)
    y = x.clone()
    y[0, 0], y[1, 0] = float("inf"), -float("inf")  # sum is NaN, still caught
    assert not _all_finite(y)
    huge = torch.full((8,), 3e38)  # finite values whose float32 sum overflows: still finite
    assert not torch.isfinite(huge.sum()) and _all_finite(huge)


def test_resume_carries_the_dr_curricula_on(tmp_path, monkeypatch) -> None:
    """A resumed run's env starts its control-step count where the checkpoint's iterations left it, so a
    mixture's ``*_start`` (a curriculum over the env's steps) is not replayed from zero."""
    import jugglerl.training.train as train_module

    cfg = TrainConfig(num_envs=16, steps_per_env=4, num_minibatches=2, num_epochs=1, hidden_dims=(8,),
                      save_interval=1, task_overrides=("dr.ball_z_short=2.0,2.8", "dr.ball_z_short_prob=0.5",
                                                       "dr.ball_z_short_start=8"))
    envs = []
    build = train_module.build_runner

    def recording_build(*args, **kwargs):
        env, runner = build(*args, **kwargs)
        envs.append(env)
        return env, runner

    monkeypatch.setattr(train_module, "build_runner", recording_build)
    train(cfg, tmp_path / "run", iterations=3, progress=False)
    assert envs[0].control_steps == 3 * 4
    train(cfg, tmp_path / "run", iterations=4, progress=False, resume=True)
    assert envs[1].control_steps == 4 * 4  # 3 iterations restored + 1 run


@pytest.mark.parametrize("amx", [True, False])
def test_auto_update_precision_is_recorded_as_what_ran(tmp_path, monkeypatch, capsys, eager_training, amx):
    """``update_precision='auto'`` (the default) is made concrete for the machine: config.yaml says
    what ran, and the run says so on stderr."""
    import yaml

    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: {"amx_bf16": amx})
    cfg = TrainConfig(num_envs=16, steps_per_env=4, num_minibatches=2, num_epochs=1, hidden_dims=(8,), threads=1)
    assert cfg.update_precision == "auto"
    out = tmp_path / "run"
    train(cfg, out, iterations=1, progress=False)
    expected = "bfloat16" if amx else "float32"
    meta = yaml.safe_load((out / "config.yaml").read_text())
    assert meta["train"]["update_precision"] == expected
    assert f"PPO update in {expected} (update_precision=auto" in capsys.readouterr().err
    # an explicit choice is not 'auto': nothing to say
    train(TrainConfig(num_envs=16, steps_per_env=4, num_minibatches=2, num_epochs=1, hidden_dims=(8,), threads=1,
                      update_precision="float32"), tmp_path / "explicit", iterations=1, progress=False)
    assert "update_precision=auto" not in capsys.readouterr().err
    assert yaml.safe_load((tmp_path / "explicit" / "config.yaml").read_text())["train"]["update_precision"] == "float32"


def test_resume_keeps_the_update_precision_the_run_started_with(tmp_path, monkeypatch, capsys, eager_training):
    """A run started in float32 (every run before 'auto') resumed with the default 'auto' on an AMX CPU
    goes on in float32, not bfloat16."""
    import yaml

    from jugglerl.training.checkpoints import load_policy

    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: {"amx_bf16": True})
    small = {"num_envs": 16, "steps_per_env": 4, "num_minibatches": 2, "num_epochs": 1, "hidden_dims": (8,),
             "threads": 1, "save_interval": 1}
    out = tmp_path / "run"
    train(TrainConfig(**small, update_precision="float32"), out, iterations=1, progress=False)
    capsys.readouterr()
    train(TrainConfig(**small), out, iterations=2, progress=False, resume=True)
    assert "PPO update in float32 (update_precision=auto: the run being resumed used it" in capsys.readouterr().err
    assert yaml.safe_load((out / "config_resume_1.yaml").read_text())["train"]["update_precision"] == "float32"
    assert load_policy(out / "policy.pt").meta["info"]["update_precision"] == "float32"
    # a fresh run with the same config chooses for itself
    train(TrainConfig(**small), tmp_path / "fresh", iterations=1, progress=False)
    assert load_policy(tmp_path / "fresh" / "policy.pt").meta["info"]["update_precision"] == "bfloat16"


TINY = {"num_envs": 16, "steps_per_env": 4, "num_minibatches": 2, "num_epochs": 1, "hidden_dims": (8,), "threads": 1}


def test_iterations_is_the_runs_total_on_resume(tmp_path, capsys):
    """``--iterations N`` with ``--resume`` continues to iteration N (not N more); a checkpoint already at
    or past N is a one-line error that trains nothing."""
    out = tmp_path / "run"
    cfg = TrainConfig(**TINY, save_interval=1)
    train(cfg, out, iterations=2, progress=False)
    train(cfg, out, iterations=3, progress=False, resume=True)
    assert torch.load(out / "model_latest.pt", weights_only=True)["iter"] == 3
    assert [int(r["iteration"]) for r in _curve(out)] == [1, 2, 3]
    for total in (3, 2):
        with pytest.raises(ValueError, match=rf"--resume: .*model_latest.pt is at iteration 3, already the run's "
                                             rf"total --iterations {total}; give a larger --iterations"):
            train(cfg, out, iterations=total, progress=False, resume=True)
    assert not list(out.glob("config_resume_3.yaml"))  # nothing written for it
    argv = ["train", "--resume", "--iterations", "3", "--out", str(out), "--envs", "16", "--no-progress",
            "--threads", "1", *(a for k in ("steps_per_env=4", "num_minibatches=2", "num_epochs=1", "hidden_dims=8",
                                          "update_precision=float32")
                                for a in ("--set", k))]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jugglerl train: error: --resume:") and "iteration 3" in err[0], err
    assert torch.load(out / "model_latest.pt", weights_only=True)["iter"] == 3


def test_minutes_is_the_runs_total_on_resume(tmp_path):
    """``--minutes M`` with ``--resume`` is the run's total training time: the time the checkpoint recorded
    counts, and a checkpoint that trained M minutes already is a one-line error."""
    out = tmp_path / "run"
    cfg = TrainConfig(**TINY, save_interval=1)
    train(cfg, out, iterations=2, progress=False)
    wall_s = torch.load(out / "model_latest.pt", weights_only=True)["wall_s"]
    assert wall_s > 0
    with pytest.raises(ValueError, match=r"--resume: .*model_latest.pt has trained [0-9.]+ min, already the run's "
                                         r"total --minutes"):
        train(cfg, out, minutes=wall_s / 120, progress=False, resume=True)
    assert torch.load(out / "model_latest.pt", weights_only=True)["iter"] == 2
    m = train(cfg, out, minutes=(wall_s + 0.05) / 60, progress=False, resume=True)  # 0.05 s left: one iteration
    assert m["iteration"] >= 3 and torch.load(out / "model_latest.pt", weights_only=True)["iter"] == m["iteration"]


def test_a_run_stopped_after_its_first_iteration_can_be_resumed(tmp_path):
    """A run killed before its first ``save_interval`` still leaves a checkpoint (saved after the first
    iteration), which ``--resume`` continues."""
    from jugglerl.training.runner import CsvCurve

    row = CsvCurve.__call__

    def killed_in_iteration_2(self, metrics):
        row(self, metrics)
        if metrics["iteration"] == 2:
            raise RuntimeError("killed")

    out = tmp_path / "run"
    cfg = TrainConfig(**TINY, save_interval=50)
    with pytest.MonkeyPatch.context() as kill, pytest.raises(RuntimeError, match="killed"):
        kill.setattr(CsvCurve, "__call__", killed_in_iteration_2)  # its own context: undoing it keeps eager training
        train(cfg, out, iterations=5, progress=False)
    assert torch.load(out / "model_latest.pt", weights_only=True)["iter"] == 1 and not (out / "policy.pt").exists()
    train(cfg, out, iterations=3, progress=False, resume=True)
    assert torch.load(out / "model_latest.pt", weights_only=True)["iter"] == 3 and (out / "policy.pt").exists()
    assert [int(r["iteration"]) for r in _curve(out)] == [1, 2, 3]
