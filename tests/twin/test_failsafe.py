"""The runtime fail-safe in the lockstep twin: a bad twin that flew the drone out now drops the ball inside the
arena; results count crashes apart from dropped balls."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from jugglerl.twin.config import twin_config_from_dict, twin_preset, with_changes
from jugglerl.twin.experiments import DROP_ENDS, FIXED_RELEASE_M, ExperimentConfig, _task, markdown, run_experiment
from jugglerl.twin.lockstep import run_lockstep


@pytest.fixture(scope="module")
def onnx_policy(tmp_path_factory):
    from jugglerl.deploy.export import OnnxPolicy
    from jugglerl.twin.experiments import onnx_policy_file

    return OnnxPolicy(onnx_policy_file("default", "real", tmp_path_factory.mktemp("onnx")))


@pytest.mark.slow
def test_a_bad_twin_that_flew_out_now_ends_with_the_ball_dropped_inside_the_arena(onnx_policy):
    """80 ms of uncompensated mocap latency, seed 2, four trials of 6 s: without the fail-safe (the code path of a
    runtime without it) trial 4 leaves the arena; with it every trial must end inside it (a dropped ball or one
    that left the arena, the trial cap), the fail-safe latched where it ended early. The drift is fast (~2 m/s):
    the box's look-ahead (``box_ahead``) latches it; a position-only box (``brake_acc`` inf) latches it at 1.5 m,
    too late for the hold to stop it inside 2 m. The look-ahead's reaction delay covers the loop's latency here
    (``brake_delay_s`` 0.18 s: 80 ms of mocap delay on top of the default 0.1 s): with the default 0.1 s one of the
    four trials of the shipped policy leaves the arena (docs/deploy.md, "Fail-safe")."""
    base = replace(with_changes(twin_preset("paper"), sensing={"mocap_latency_s": 0.08}), trial_cap_s=6.0)
    task = _task(base, FIXED_RELEASE_M)
    runs = {}
    for name, safety in (("off", replace(base.safety, enabled=False)), ("on", replace(base.safety, brake_delay_s=0.18)),
                         ("position only", replace(base.safety, brake_acc=math.inf, brake_delay_s=0.0))):
        tw = replace(base, safety=safety)
        runs[name] = run_lockstep(tw, task, lambda i: onnx_policy, 4, seed=2, vehicle_seed=2, record=True)
    assert "drone_out" in [r.end for r in runs["off"]]
    assert all(r.safety_trigger is None for r in runs["off"])
    assert "drone_out" in [r.end for r in runs["position only"]]
    assert "box_ahead" in [r.safety_trigger for r in runs["on"]]
    for r in runs["on"]:
        assert r.end in (*DROP_ENDS, "trial_cap")
        if r.end in DROP_ENDS and r.safety_trigger is not None:
            assert 0 < r.safety_t_s < r.seconds <= r.safety_t_s + base.safety.hold_s + 1e-6
        drone = np.asarray(r.trajectory["drone"])
        assert np.abs(drone[:, :2]).max() < task.quad_xy_bound
        assert task.quad_z_bounds[0] < drone[:, 2].min() and drone[:, 2].max() < task.quad_z_bounds[1]


def test_results_count_crashes_and_dropped_balls_and_the_safety_config_loads_from_yaml():
    tw = replace(twin_preset("ideal"), trial_cap_s=0.5)
    res, trials = run_experiment("real-world", tw, ExperimentConfig(trials=1))
    for s in ("fixed", "varying"):
        r = res["settings"][s]
        assert r["crashes"] == 0 and r["balls_dropped"] == 0 and r["safety_triggers"] == {}
        assert r["ends"] == ["trial_cap"] and r["details"][0]["safety_trigger"] is None
    assert res["protocol"]["twin"]["safety"]["box_xy"] == 1.5
    md = markdown(res)
    assert "| crashes (drone out) | balls dropped | fail-safe latched |" in md
    cfg = twin_config_from_dict({"preset": "paper", "safety": {"enabled": False, "box_z": [0.6, 2.0]}})
    assert cfg.safety.enabled is False and cfg.safety.box_z == (0.6, 2.0)
    with pytest.raises(ValueError, match="box_wrong"):
        twin_config_from_dict({"safety": {"box_wrong": 1}})
