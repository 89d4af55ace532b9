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
    env = JuggleEnv(replace(task, bounce_features=onnx_policy.bounce_features,
                            apex_features=onnx_policy.apex_features), 3, seed=5)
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


def _as_reference(results) -> list[dict]:
    """Trial summaries without the fields the reference implementation predates (the fail-safe's, which
    must not have latched)."""
    out = []
    for r in results:
        d = r.summary()
        assert d.pop("safety_trigger") is None and d.pop("safety_t_s") is None
        out.append(d)
    return out


def _reference_run(cfg, task, policy, n, seed):
    from tests.reference.lockstep_v1 import run_lockstep as per_trial

    return per_trial(cfg, task, lambda i: policy, n, seed=seed)


def test_batched_run_is_the_per_trial_path_without_noise(onnx_policy):
    """The ideal twin has no random effects: the batched lockstep and the previous per-trial implementation
    (one Runtime, StateEstimator and channel per trial) give the same trials."""
    cfg = replace(twin_preset("ideal"), trial_cap_s=3.0)
    new = run_lockstep(cfg, _task(), lambda i: onnx_policy, 3, seed=5)
    old = _reference_run(cfg, _task(), onnx_policy, 3, seed=5)
    assert _as_reference(new) == [r.summary() for r in old]
    assert [len(r.apex_z) for r in new] == [len(r.apex_z) for r in old]
    assert sum((r.apex_z for r in new), []) == pytest.approx(sum((r.apex_z for r in old), []))


class _OldDrawOrder:
    """The batched ``SensorSuite`` drawing its noise in the previous implementation's order (one generator
    per trial: phase, then per mocap sample dropout / attitude / position / dropout / marker, then the
    IMU), each trial's filters fed trial by trial: the same random numbers as ``tests/reference``."""

    @staticmethod
    def install(monkeypatch) -> None:
        import numpy as np

        import jugglerl.twin.sensing as sensing
        from jugglerl.deploy.lcp import STATE_SLICES as S
        from jugglerl.estimation.drone_filter import quat_exp, quat_matrix, quat_mul

        init = sensing.SensorSuite.__init__

        def new_init(self, cfg, n, seeds, dt, gravity=9.81, t_start=0.0):
            init(self, cfg, n, seeds, dt, gravity, t_start)
            self.old_rngs = [np.random.default_rng([s, 0x5E45]) for s in seeds]
            for r in self.old_rngs:
                r.uniform(0.0, self.period)  # the clock phase draw

        def step(self, t0, prev, state, active):
            t1, c = t0 + self.dt, self.cfg
            a, b = sensing.state_values(prev), sensing.state_values(state)
            for i in active:
                rng, tm, r = self.old_rngs[i], self.next_mocap[i], np.array([i])
                while tm <= t1:
                    true = a[i] + (tm - t0) / self.dt * (b[i] - a[i])
                    if rng.random() >= c.mocap_dropout:
                        q = quat_mul(true[S["quat"]] / np.linalg.norm(true[S["quat"]]),
                                     quat_exp(c.mocap_att_sigma * rng.standard_normal(3)))
                        self.drone.mocap(r, tm, (true[S["pos"]] + c.mocap_pos_sigma * rng.standard_normal(3))[None],
                                         q[None])
                    if rng.random() >= c.ball_dropout:
                        self.ball.marker(r, tm,
                                         (true[S["ball_pos"]] + c.ball_marker_sigma * rng.standard_normal(3))[None])
                    tm += self.period
                self.next_mocap[i] = tm
                f = quat_matrix(b[i, S["quat"]]).T @ ((b[i, S["vel"]] - a[i, S["vel"]]) / self.dt - self.g) + self.ba
                f = f + c.accel_sigma * rng.standard_normal(3)
                gyro = b[i, S["omega"]] + self.bg + c.gyro_sigma * rng.standard_normal(3)
                self.drone.imu(r, t1, f[None], gyro[None])
            ready = active[self.drone.initialised[active] & ~np.isnan(self.ball.t[active])]
            d, kf = self.drone, self.ball.kf
            values = np.concatenate([d.p[ready], d.q[ready], d.v[ready], d.omega[ready], kf.pos.numpy()[ready],
                                     kf.vel.numpy()[ready]], axis=-1)
            return sensing.Published(ready, values, self.ball.t[ready], t1, self)

        monkeypatch.setattr(sensing.SensorSuite, "__init__", new_init)
        monkeypatch.setattr(sensing.SensorSuite, "step", step)


@pytest.mark.slow
def test_batched_run_is_the_per_trial_path_with_the_same_draws(onnx_policy, monkeypatch):
    """With every effect on: given the previous implementation's random numbers, the batched lockstep
    (filter banks, channel bank, one decision call for the ticking runtimes) flies the same trials."""
    cfg = replace(twin_preset("paper"), trial_cap_s=4.0)
    old = _reference_run(cfg, _task(), onnx_policy, 4, seed=1)
    _OldDrawOrder.install(monkeypatch)
    new = run_lockstep(cfg, _task(), lambda i: onnx_policy, 4, seed=1)
    assert _as_reference(new) == [r.summary() for r in old]
    assert sum(r.successful_hits for r in new) >= 8


@pytest.mark.slow
def test_batched_run_matches_the_per_trial_path_in_the_full_twin(onnx_policy):
    """With its own noise streams (per trial, drawn in blocks) the batched run agrees with the previous
    implementation statistically: hits within noise; the transport latencies and runtime clock phases are
    the same streams, so the state ages each runtime saw are the same."""
    import numpy as np

    cfg = replace(twin_preset("paper"), trial_cap_s=4.0)
    n = 8
    new = run_lockstep(cfg, _task(), lambda i: onnx_policy, n, seed=4)
    old = _reference_run(cfg, _task(), onnx_policy, n, seed=4)
    assert [r.state_age_ms_p50 for r in new] == pytest.approx([r.state_age_ms_p50 for r in old], abs=1e-6)
    a, b = np.array([r.successful_hits for r in new], float), np.array([r.successful_hits for r in old], float)
    se = np.sqrt(a.var(ddof=1) / n + b.var(ddof=1) / n)
    assert abs(a.mean() - b.mean()) <= 3 * se + 1.0
    assert a.mean() >= 2 and b.mean() >= 2  # both juggle


def test_settings_with_different_release_heights_share_one_batch(onnx_policy):
    from jugglerl.twin.experiments import FIXED_RELEASE_M, VARYING_RELEASE_M
    from jugglerl.twin.experiments import _task as experiment_task

    tw = replace(twin_preset("ideal"), trial_cap_s=0.5)
    fixed, varying = experiment_task(tw, FIXED_RELEASE_M), experiment_task(tw, VARYING_RELEASE_M)
    res = run_lockstep(tw, fixed, lambda i: onnx_policy, 6, seed=0, start_tasks=[fixed] * 3 + [varying] * 3)
    assert [r.release_height for r in res[:3]] == pytest.approx([FIXED_RELEASE_M] * 3)
    assert all(VARYING_RELEASE_M[0] <= r.release_height <= VARYING_RELEASE_M[1] for r in res[3:])
    assert len({round(r.release_height, 6) for r in res[3:]}) == 3
    heavy = replace(fixed, sim=replace(fixed.sim, ball=replace(fixed.sim.ball, mass=0.005)))
    with pytest.raises(ValueError, match="release_height and dr.ball_z"):
        run_lockstep(tw, fixed, lambda i: onnx_policy, 2, seed=0, start_tasks=[fixed, heavy])
