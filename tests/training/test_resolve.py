"""``resolve_training``: one set of precedence rules for every training run (file < flags < --set/--task)."""

from __future__ import annotations

from dataclasses import replace

import pytest
import yaml

from jugglerl.params import to_dict
from jugglerl.task.config import TaskConfig
from jugglerl.task.overrides import apply_task_overrides
from jugglerl.training.config import PROFILES, RECIPES, TrainConfig
from jugglerl.training.resolve import ResolvedTraining, TrainingRequest, resolve_training, training_task


def _file(tmp_path, data: dict, name: str = "exp.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_nothing_asked_is_the_cpu_profile_on_the_default_recipe():
    r = resolve_training(TrainingRequest())
    assert isinstance(r, ResolvedTraining) and r.request == TrainingRequest()
    assert r.train == TrainConfig.from_profile("cpu") and r.train.update_precision == "auto"  # stays 'auto'
    assert r.train.recipe == "tilt"  # the real preset's own recipe
    assert r.task == apply_task_overrides(TaskConfig.preset("real"), list(RECIPES["tilt"]))
    assert r.task == training_task(r.train) and r.unchanged_task_items == ()


@pytest.mark.parametrize(("preset", "recipe"), [("real", "tilt"), ("twin", "tilt"), ("paper-sim", "adaptive")])
def test_each_preset_trains_on_its_own_recipe_unless_one_is_named(preset: str, recipe: str):
    assert resolve_training(TrainingRequest(preset=preset)).train.recipe == recipe
    assert resolve_training(TrainingRequest(preset=preset, recipe="paper")).train.recipe == "paper"


def test_train_fields_file_then_flags_then_set(tmp_path):
    cfg = _file(tmp_path, {"train": {"seed": 1, "num_envs": 16, "entropy_coef": 0.02, "hidden_dims": [32, 32],
                                     "logger": "tensorboard", "profile": "gpu"}})
    only_file = resolve_training(TrainingRequest(config=cfg)).train
    assert only_file == TrainConfig.from_profile("gpu", seed=1, num_envs=16, entropy_coef=0.02, hidden_dims=(32, 32))
    assert only_file.gamma == PROFILES["gpu"]["gamma"]  # the file's profile picks the defaults
    r = resolve_training(TrainingRequest(config=cfg, seed=7, num_envs=24, profile="cpu", recipe="paper",
                                         train_items=("num_envs=32", "gamma=0.9")))
    t = r.train
    assert t.seed == 7  # a flag wins over the file
    assert t.num_envs == 32  # --set wins over the flag and the file
    assert t.entropy_coef == 0.02 and t.hidden_dims == (32, 32)  # the file's, where nothing else says
    assert t.profile == "cpu" and t.gamma == 0.9 and t.recipe == "paper"
    assert t.clip_param == TrainConfig().clip_param  # --profile cpu: the cpu defaults under the file's fields


def test_task_fields_preset_params_file_recipe_task_overrides_then_task(tmp_path):
    from jugglerl.params_file import load_params, save_params
    from jugglerl.registry import make_task

    params = tmp_path / "lab.yaml"
    sim = TaskConfig.preset("twin").sim
    save_params(params, replace(sim, ball=replace(sim.ball, mass=0.0391)))
    cfg = _file(tmp_path, {"train": {"task_overrides": ["episode_length=300", "rewards.spin=0.5"]},
                           "task": {"rewards": {"xy": 0.0}, "dr.ball_xy": [-0.1, 0.1]}})
    r = resolve_training(TrainingRequest(preset="twin", params=params, config=cfg,
                                         task_items=("episode_length=250", "dr.ball_xy=-0.2,0.2")))
    assert r.train.task_overrides == ("episode_length=300", "rewards.spin=0.5", "episode_length=250",
                                      "dr.ball_xy=-0.2,0.2")  # --task after the file's task_overrides
    t = r.task
    assert t.name == "twin" and t.sim == load_params(params) and t.sim.ball.mass == 0.0391
    assert t.rewards.xy == 0.0  # the file's task section
    assert t.bounce_features is True and t.rewards.apex_shaping == 25.0  # the recipe's
    assert t.rewards.spin == 0.5 and t.episode_length == 250  # task_overrides, then --task
    assert t.dr.ball_xy == (-0.2, 0.2)  # --task over the recipe's -0.16,0.16 over the file's -0.1,0.1
    base = make_task("twin", params, overrides=["rewards.xy=0.0", "dr.ball_xy=-0.1,0.1"])
    assert t == apply_task_overrides(base, list(r.train.training_task_overrides))
    without = resolve_training(TrainingRequest(preset="twin", params=params, config=cfg))
    assert without.task.dr.ball_xy == (-0.16, 0.16)  # the recipe comes after the config file's task section


def test_task_items_that_change_nothing_are_reported():
    r = resolve_training(TrainingRequest(task_items=("dr.ball_xy=-0.16,0.16", "rewards.spin=0",
                                                     "bounce_features=true")))
    assert r.unchanged_task_items == ("dr.ball_xy=-0.16,0.16", "bounce_features=true")  # the recipe has them
    paper = resolve_training(TrainingRequest(recipe="paper", task_items=("bounce_features=true",)))
    assert paper.unchanged_task_items == () and paper.task.bounce_features is True


@pytest.mark.parametrize("preset", ["real", "twin"])
def test_a_saved_config_yaml_resolves_to_the_same_configs(tmp_path, preset):
    """What ``train()`` writes (the resolved TrainConfig and task, plus record keys) resolves back to itself."""
    first = resolve_training(TrainingRequest(preset=preset, seed=4, num_envs=16, recipe="robust",
                                             train_items=("entropy_coef=0.02", "hidden_dims=16,16"),
                                             task_items=("rewards.spin=0", "episode_length=250")))
    ran = first.train.resolved("cpu")
    saved = _file(tmp_path, {"command": "jugglerl train ...", "seed": 4, "device": "cpu", "world_size": 1,
                             "machine": "m", "started": "now", "train": to_dict(ran), "task": to_dict(first.task)},
                  "config.yaml")
    again = resolve_training(TrainingRequest(config=saved))
    assert again.train == ran and again.task == first.task
    assert again.unchanged_task_items == ()
    # flags still apply on top of a saved run; --preset or --params would lose against its task: an error
    assert resolve_training(TrainingRequest(config=saved, seed=5)).train == replace(ran, seed=5)
    with pytest.raises(ValueError, match="fixes the whole task"):
        resolve_training(TrainingRequest(config=saved, preset="real"))


def test_thread_counts_go_through_the_check_and_errors_name_their_source(tmp_path):
    seen: list[int] = []
    resolve_training(TrainingRequest(threads=2), check_threads=seen.append)
    resolve_training(TrainingRequest(train_items=("threads=3",)), check_threads=seen.append)
    resolve_training(TrainingRequest(config=_file(tmp_path, {"train": {"threads": 4}})), check_threads=seen.append)
    resolve_training(TrainingRequest(), check_threads=seen.append)  # nothing given: nothing to check
    assert seen == [2, 3, 4]

    def refuse(n: int) -> None:
        raise ValueError(f"--threads {n}: no")

    with pytest.raises(ValueError, match="--threads 9: no"):
        resolve_training(TrainingRequest(threads=9, train_items=("num_envs=0",)), check_threads=refuse)
    with pytest.raises(ValueError, match="--set 'nope=1'"):
        resolve_training(TrainingRequest(train_items=("nope=1",)))
    with pytest.raises(ValueError, match="--config .*bad.yaml train: 'nope=1'"):
        resolve_training(TrainingRequest(config=_file(tmp_path, {"train": {"nope": 1}}, "bad.yaml")))
    with pytest.raises(ValueError, match="rewards.nope"):
        resolve_training(TrainingRequest(task_items=("rewards.nope=1",)))
    with pytest.raises(ValueError, match="unknown preset"):
        resolve_training(TrainingRequest(train_items=("preset=nope",)))
    with pytest.raises(FileNotFoundError, match="config file not found"):
        resolve_training(TrainingRequest(config=tmp_path / "none.yaml"))


@pytest.mark.parametrize("dims", [(), (0, 64), (60000, 60000), (64,) * 17])
def test_hidden_dims_outside_the_bounds_are_refused_before_any_network_is_built(dims):
    from jugglerl.training.config import TrainConfig

    with pytest.raises(ValueError, match="TrainConfig.hidden_dims must be 1 to 16 layer sizes in"):
        TrainConfig(hidden_dims=dims)
    assert TrainConfig(hidden_dims=(4096,) * 16).hidden_dims == (4096,) * 16
