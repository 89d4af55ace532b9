from dataclasses import replace

import pytest

from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import twin_preset
from jugglerl.twin.lockstep import run_lockstep


def _task():
    task = TaskConfig.preset("real")
    return replace(task, release_height=1.65, dr=replace(task.dr, ball_z=()))


def test_ideal_twin_juggles_through_the_runtime(onnx_policy):
    # every effect off: the shipped policy must juggle as in the simulator (about 1.6 hits/s)
    res = run_lockstep(replace(twin_preset("ideal"), trial_cap_s=5.0), _task(), lambda i: onnx_policy, 2, seed=1)
    for r in res:
        assert r.end == "trial_cap" and r.seconds == pytest.approx(5.0)
        assert r.successful_hits >= 5
        assert r.failsafe == {}


def test_same_seed_same_trials_and_the_full_twin_runs(onnx_policy):
    cfg = replace(twin_preset("paper"), trial_cap_s=2.5)
    a = run_lockstep(cfg, _task(), lambda i: onnx_policy, 2, seed=3)
    b = run_lockstep(cfg, _task(), lambda i: onnx_policy, 2, seed=3)
    assert [r.summary() for r in a] == [r.summary() for r in b]
    for r in a:
        assert r.end in ("trial_cap", "ball_dropped", "ball_out", "drone_out", "wrong_hit")
        assert r.failsafe.get("no_state", 0) <= 3  # filters initialise within the warm-up
        assert 0.0 < r.state_age_ms_p50 < 10.0  # 200 Hz estimates + LCP latency


def test_battery_ends_the_trial(onnx_policy):
    from jugglerl.twin.config import with_changes

    cfg = with_changes(twin_preset("ideal"), battery={"enabled": True, "flight_time_s": 1.5})
    (r,) = run_lockstep(cfg, _task(), lambda i: onnx_policy, 1, seed=0)
    assert r.end == "battery_empty" and r.seconds == pytest.approx(1.5)


def test_ideal_twin_is_the_simulator_env(onnx_policy):
    """Every effect off, the lockstep twin through the runtime counts the hits JuggleEnv counts."""
    import torch

    from jugglerl.task.env import JuggleEnv

    task = _task()
    task = replace(task, dr=replace(task.dr, restitution=()), episode_length=200)
    res = run_lockstep(replace(twin_preset("ideal"), trial_cap_s=4.0), task, lambda i: onnx_policy, 3, seed=5)
    env = JuggleEnv(replace(task, bounce_features=onnx_policy.bounce_features), 3, seed=5)
    obs, _ = env.observations()
    hits = torch.zeros(3)
    alive = torch.ones(3, dtype=torch.bool)
    for _ in range(200):
        r = env.step(torch.from_numpy(onnx_policy(obs.numpy())))
        hits += r.events.success * alive
        alive &= ~r.done | r.truncated
        obs = r.obs
    # one sub-step per physics call re-derives the racket-frame ball position each call (float rounding),
    # so trajectories drift apart slowly; the counts agree within one hit at the cut-off
    for t, h in zip(res, hits.tolist(), strict=True):
        assert abs(t.successful_hits - h) <= 1 and h >= 3
