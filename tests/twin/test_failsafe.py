"""The runtime fail-safe in the lockstep twin: a bad twin that flew the drone out now drops the ball inside the
arena; results count crashes apart from dropped balls."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from jugglerl.twin.config import twin_config_from_dict, twin_preset, with_changes
from jugglerl.twin.experiments import FIXED_RELEASE_M, ExperimentConfig, _task, markdown, run_experiment
from jugglerl.twin.lockstep import run_lockstep


@pytest.fixture(scope="module")
def onnx_policy(tmp_path_factory):
    from jugglerl.deploy.export import OnnxPolicy
    from jugglerl.twin.experiments import onnx_policy_file

    return OnnxPolicy(onnx_policy_file("default", "real", tmp_path_factory.mktemp("onnx")))


@pytest.mark.slow
def test_a_bad_twin_that_flew_out_now_ends_with_the_ball_dropped_inside_the_arena(onnx_policy):
    """50 ms of uncompensated mocap latency (the policy drifts sideways chasing the ball), seed 2, two trials
    (~20 s): without the fail-safe (the code path of a runtime without it) trial 1 leaves the
    arena (drone_out at 4.7 s); with it both latch on the soft box and end ball_dropped, the drone inside."""
    base = replace(with_changes(twin_preset("paper"), sensing={"mocap_latency_s": 0.05}), trial_cap_s=5.0)
    task = _task(base, FIXED_RELEASE_M)
    runs = {}
    for on in (False, True):
        tw = replace(base, safety=replace(base.safety, enabled=on))
        runs[on] = run_lockstep(tw, task, lambda i: onnx_policy, 2, seed=2, vehicle_seed=2, record=True)
    assert [r.end for r in runs[False]][1] == "drone_out"
    assert all(r.safety_trigger is None for r in runs[False])
    for r in runs[True]:
        assert r.end == "ball_dropped" and r.safety_trigger in ("box", "ball_below")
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
