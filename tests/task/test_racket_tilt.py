"""The racket-tilt randomisation (``DomainRandomization.racket_tilt_deg``, ``task.step.tilt_rebounds``)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch

from jugglerl.physics import make_step, reset
from jugglerl.task import step as task_step
from jugglerl.task.config import TaskConfig, racket_tilt_at
from jugglerl.task.env import JuggleEnv
from jugglerl.task.overrides import apply_task_overrides


def _falling_onto_racket(cfg: TaskConfig, n: int, speed: float) -> tuple:
    """One control step in which every second env's ball hits the level racket at ``speed`` m/s; the
    other envs' balls are 1 m higher and hit nothing. Returns (prev, sim, contacts)."""
    p = cfg.sim
    pos = torch.zeros(n, 3, dtype=torch.float64)
    pos[:, 2] = 1.0
    ball = pos.clone()
    ball[:, 2] += p.racket.offset + p.ball.radius + 0.02
    ball[1::2, 2] += 1.0
    vel = torch.zeros(n, 3, dtype=torch.float64)
    vel[:, 2] = -speed
    prev = reset(p, pos, ball, ball_vel=vel)
    cmd = torch.zeros(n, 4, dtype=torch.float64)
    cmd[:, 0] = p.quad.mass * p.quad.gravity
    sim, contacts = make_step(p)(prev, cmd)
    return prev, sim, contacts


def test_the_kick_is_the_tilt_times_the_impulse_and_only_where_the_ball_hit() -> None:
    cfg = TaskConfig.preset("real")
    n, tilt = 8192, 2.0
    prev, sim, contacts = _falling_onto_racket(cfg, n, speed=4.0)
    hit = contacts.contact.any(dim=1)
    assert bool(hit[0::2].all()) and not bool(hit[1::2].any())
    tilted = task_step.tilt_rebounds(sim, prev, contacts, tilt, cfg.control_dt, cfg.sim.quad.gravity,
                                     torch.Generator().manual_seed(0))
    kick = tilted.ball_vel[:, :2] - sim.ball_vel[:, :2]
    assert torch.equal(kick[1::2], torch.zeros_like(kick[1::2]))  # no contact: untouched
    assert torch.equal(tilted.ball_vel[:, 2], sim.ball_vel[:, 2]) and torch.equal(tilted.ball_pos, sim.ball_pos)
    # closed form: the impulse's normal velocity change of a ball hitting a level racket at rest is
    # (1 + e) v_in (the 47 g ball barely moves the ~1 kg drone), so the kick is theta (1 + e) v_in
    e = contacts.restitution.amax(dim=1)[0::2]
    dv_n = (1.0 + e) * contacts.relative_speed.amax(dim=1)[0::2]
    theta = kick[0::2] / dv_n.unsqueeze(-1)
    assert theta.mean().abs().item() < 0.05 * math.radians(tilt)
    assert theta.std().item() == pytest.approx(math.radians(tilt), rel=0.1)
    # the two horizontal axes are independent draws
    assert abs(torch.corrcoef(theta.T)[0, 1].item()) < 0.05


def test_the_tilt_deflects_real_rebounds_and_is_validated() -> None:
    base = apply_task_overrides(TaskConfig.preset("real"), ["dr.ball_z=1.5,1.5", "dr.ball_xy=0,0"])
    tilted = replace(base, dr=replace(base.dr, racket_tilt_deg=3.0))
    lateral = {}
    for name, cfg in (("level", base), ("tilted", tilted)):
        env = JuggleEnv(cfg, 64, seed=3)
        for _ in range(40):  # a ball released 1.5 m above the racket lands within 0.6 s
            env.step(env.hover_action.expand(64, 4))
        lateral[name] = env.state.ball_vel[:, :2]
    kick = (lateral["tilted"] - lateral["level"]).norm(dim=-1)  # same seed, same flight up to the hit
    assert float(kick.median()) > 0.1  # ~3 deg of a (1 + e) 5 m/s impulse is ~0.45 m/s
    with pytest.raises(ValueError, match="racket_tilt_deg"):
        apply_task_overrides(base, ["dr.racket_tilt_deg=-1"])


def test_the_tilt_curriculum_ramps_linearly_and_is_validated() -> None:
    dr = replace(TaskConfig.preset("real").dr, racket_tilt_deg=2.0, racket_tilt_final_deg=3.5,
                 racket_tilt_ramp_start=100, racket_tilt_ramp_end=400)
    assert [racket_tilt_at(dr, s) for s in (None, 0, 100, 250, 400, 10_000)] == [2.0, 2.0, 2.0, 2.75, 3.5, 3.5]
    assert racket_tilt_at(replace(dr, racket_tilt_final_deg=0.0), 10_000) == 2.0  # off: the base std throughout
    assert racket_tilt_at(replace(dr, racket_tilt_ramp_start=0, racket_tilt_ramp_end=0), 1) == 3.5  # a step up
    step = replace(dr, racket_tilt_ramp_start=300, racket_tilt_ramp_end=200)  # end before start: a step at start
    assert [racket_tilt_at(step, s) for s in (250, 300, 301)] == [2.0, 2.0, 3.5]
    base = TaskConfig.preset("real")
    # either order of the two fields gives the same config (a saved config.yaml sets start first)
    assert (apply_task_overrides(base, ["dr.racket_tilt_ramp_start=5", "dr.racket_tilt_ramp_end=9"])
            == apply_task_overrides(base, ["dr.racket_tilt_ramp_end=9", "dr.racket_tilt_ramp_start=5"]))
    for bad, match in ((["dr.racket_tilt_final_deg=25"], "racket_tilt_final_deg must lie in"),
                       (["dr.racket_tilt_ramp_start=-5"], r"whole numbers of control steps >= 0 \(got \(-5, 0\)\)"),
                       (["dr.racket_tilt_ramp_end=-1"], "racket_tilt_ramp_start and racket_tilt_ramp_end")):
        with pytest.raises(ValueError, match=match):
            apply_task_overrides(base, bad)


def test_the_env_deflects_rebounds_with_the_curriculums_value(monkeypatch) -> None:
    cfg = apply_task_overrides(TaskConfig.preset("real"), ["dr.racket_tilt_deg=1.0", "dr.racket_tilt_final_deg=3.0",
                                                           "dr.racket_tilt_ramp_end=3", "dr.racket_tilt_ramp_start=1"])
    seen = []
    real = task_step.tilt_rebounds

    def spy(sim, prev, contacts, tilt_deg, *args):
        seen.append(tilt_deg)
        return real(sim, prev, contacts, tilt_deg, *args)

    monkeypatch.setattr(task_step, "tilt_rebounds", spy)
    env = JuggleEnv(cfg, 4, seed=0, compiled=False)
    for _ in range(5):
        env.step(env.hover_action.expand(4, 4))
    assert seen == [1.0, 1.0, 2.0, 3.0, 3.0]  # control steps 0..4: flat, ramp from step 1 to 3, flat
    env_eval = JuggleEnv(TaskConfig.preset("real"), 4, seed=0, compiled=False)
    env_eval.step(env_eval.hover_action.expand(4, 4))
    assert len(seen) == 5  # the preset as evaluated has no tilt at all
