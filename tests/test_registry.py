"""Factories by name (jugglerl.registry) and the one override parser (jugglerl.overrides)."""

from __future__ import annotations

import pytest
import torch

from jugglerl.controllers import task_for_controller
from jugglerl.overrides import OverrideError, apply_overrides, convert
from jugglerl.registry import CONTROLLERS, ControllerOptions, UnknownNameError, make_controller, make_env, make_task
from jugglerl.task.config import PRESETS, TaskConfig
from jugglerl.task.env import JuggleEnv


def test_unknown_names_list_the_valid_ones() -> None:
    with pytest.raises(UnknownNameError, match="unknown preset 'nope'; valid: " + ", ".join(sorted(PRESETS))):
        make_task("nope")
    task = make_task("real")
    with pytest.raises(UnknownNameError, match="valid: " + ", ".join(sorted(CONTROLLERS))):
        make_controller("pid", task, 1)


def test_make_task_fixed_values_switch_randomisation_off() -> None:
    t = make_task("paper-sim", release_height=3.0, restitution=0.8, ball_mass=0.005, overrides=["rewards.xy=0"])
    assert t.release_height == 3.0 and t.dr.ball_z == () and t.dr.restitution == () and t.dr.ball_mass == ()
    assert t.sim.racket.e_sweet == 0.8 and t.sim.ball.mass == 0.005 and t.rewards.xy == 0.0
    assert make_task("real") == TaskConfig.preset("real")


def test_make_env_and_controllers_act_on_its_observation() -> None:
    env = make_env("real", 3, seed=1)
    for name in CONTROLLERS:
        ctrl, label = make_controller(name, env.cfg, 3, options=ControllerOptions(seed=1))
        # the env a controller runs in carries the observation it needs (the shipped policy: bounce features)
        obs, _ = JuggleEnv(task_for_controller(ctrl, env.cfg), 3, seed=1).observations()
        action = ctrl.act(obs)
        assert action.shape == (3, 4) and bool(torch.isfinite(action).all()) and label
    with pytest.raises(TypeError, match="preset name"):
        make_env(env.cfg, 2, release_height=2.0)


@pytest.mark.parametrize("text, hint, expected", [
    ("off", bool, False), ("TRUE", bool, True), ("3", int, 3), ("0.5", float, 0.5), ("none", float | None, None),
    ("-0.1,0.1", tuple[float, ...], (-0.1, 0.1)), ("", tuple[float, ...], ()), ("64,64", tuple[int, ...], (64, 64)),
    ("a=1,2;b=3", tuple[str, ...], ("a=1,2", "b=3")),
])
def test_convert_parses_text_by_declared_type(text, hint, expected) -> None:
    assert convert(text, hint, "f") == expected


@pytest.mark.parametrize("text, hint", [("ture", bool), ("2", bool), ("1.5", int), ("nan", float), ("x", float),
                                        ("1,2", tuple[float, float, float]), ("1,x", tuple[float, ...])])
def test_convert_rejects_bad_text(text, hint) -> None:
    with pytest.raises(OverrideError, match="f"):
        convert(text, hint, "f")


def test_yaml_values_are_not_parsed_as_text() -> None:
    with pytest.raises(OverrideError, match="finite number"):
        convert("0.5", float, "quad.mass", parse_text=False)
    with pytest.raises(OverrideError, match="true or false"):
        convert(1, bool, "ball_drag", parse_text=False)
    assert convert([1, 2, 3], tuple[float, float, float], "kp", parse_text=False) == (1.0, 2.0, 3.0)


def test_apply_overrides_accepts_a_mapping_of_typed_values() -> None:
    t = apply_overrides(TaskConfig.preset("real"), {"dr.ball_xy": (-0.1, 0.1), "wrong_hit_terminates": "no"})
    assert t.dr.ball_xy == (-0.1, 0.1) and t.wrong_hit_terminates is False


def test_mbpp_target_apex_option_reaches_the_planner_and_is_checked() -> None:
    task = make_task("paper-sim")
    ctrl, label = make_controller("mbpp", task, 2, options=ControllerOptions(mbpp_target_apex=2.94))
    assert ctrl.apex == 2.94 and label == "mbpp (apex 2.94 m)"
    assert make_controller("mbpp", task, 2)[0].apex == 0.5 * sum(task.apex_window)
    with pytest.raises(ValueError, match="target_apex must lie in the task's apex window"):
        make_controller("mbpp", task, 2, options=ControllerOptions(mbpp_target_apex=3.5))
