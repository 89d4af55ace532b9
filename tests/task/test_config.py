from __future__ import annotations

import math

import pytest
import torch

from jugglerl.physics.state import ContactEvents
from jugglerl.task.config import PRESETS, DomainRandomization, TaskConfig
from jugglerl.task.events import HitTracker, update_events


def test_presets_and_unknown_name():
    real = TaskConfig.preset("real")
    assert real.apex_window == (1.6, 1.85) and real.dr.ball_z == (1.5, 2.0)
    sim = TaskConfig.preset("paper-sim")
    assert sim.apex_window == (2.85, 3.2) and sim.dr.ball_z[1] == 4.5
    with pytest.raises(ValueError, match="valid presets: .*real"):
        TaskConfig.preset("nope")
    assert set(PRESETS) >= {"real", "paper-sim"}


def test_cycle_limited_max():
    real = TaskConfig.preset("real")
    rise = 1.6 - (1.2 + 0.02)  # apex window bottom (ball centre) - (contact window top (racket surface) + radius)
    assert abs(real.min_rise - rise) < 1e-12
    t = 2 * math.sqrt(2 * rise / 9.81)
    assert abs(real.min_cycle_time - t) < 1e-9
    assert abs(real.cycle_limited_max_hits(60) - (60 / t + 0.5)) < 1e-9  # ~108.3 hits
    assert round(real.cycle_limited_max_hits(60), 1) == 108.3
    assert round(TaskConfig.preset("paper-sim").cycle_limited_max_hits(60), 1) == 52.5


def _counted_successes(task: TaskConfig, seconds: float, first_hit: torch.Tensor, rise: torch.Tensor) -> torch.Tensor:
    """(steps, n) successful hits the event counter has scored after each control step of ``seconds`` for n
    constructed drag-free juggles: the ball centre bounces at the highest legal contact (contact point at the
    top of the contact window, centre one radius above it) up to an apex ``rise`` (n,) m higher, first bounce
    at ``first_hit`` (n,) s (inside the first control step); the ball state is sampled at every control step."""
    n, dt, subs = first_hit.shape[0], task.control_dt, task.sim.substeps
    g = task.sim.quad.gravity
    z_contact = task.contact_window[1]
    zc, v0 = z_contact + task.sim.ball.radius, torch.sqrt(2.0 * g * rise)
    cycle = 2.0 * v0 / g

    def ball(t: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        bounces = torch.floor((t - first_hit) / cycle)
        tau = (t - first_hit) - bounces * cycle
        z, vz = zc + v0 * tau - 0.5 * g * tau**2, v0 - g * tau
        zeros = torch.zeros(n, dtype=torch.float64)
        return torch.stack((zeros, zeros, z), -1), torch.stack((zeros, zeros, vz), -1), bounces

    tracker = HitTracker.initial(n, torch.device("cpu"))
    successes = torch.zeros(n, dtype=torch.long)
    counted = []
    world = torch.zeros(n, subs, 3, dtype=torch.float64)
    world[:, :, 2] = z_contact
    zeros = torch.zeros(n, subs, dtype=torch.float64)
    pos, vel, bounces = ball(0.0)
    for k in range(1, int(round(seconds / dt)) + 1):
        t0, t1 = (k - 1) * dt, k * dt
        pos1, vel1, bounces1 = ball(t1)
        when = first_hit + bounces1 * cycle  # the bounce inside this step, where bounces1 > bounces
        sub = ((when - t0) / (dt / subs)).long().clamp(0, subs - 1)
        contact = torch.zeros(n, subs, dtype=torch.bool)
        contact[torch.arange(n), sub] = bounces1 > bounces
        events = ContactEvents(contact, torch.zeros(n, subs, 2, dtype=torch.float64), zeros, zeros, zeros, world)
        tracker, ev = update_events(tracker, events, pos, vel, vel1, task)
        successes = successes + ev.success
        counted.append(successes)
        pos, vel, bounces = pos1, vel1, bounces1
    return torch.stack(counted)


@pytest.mark.parametrize("preset", ["real", "paper-sim"])
def test_event_counter_cannot_beat_the_cycle_limited_max(preset: str):
    """Constructed juggles through the project's event counter: at the shortest legal cycle they score at most
    ``cycle_limited_max_hits`` in T seconds (so fraction_of_cycle_limit <= 1) and less than one hit fewer (the
    bound is tight); a higher apex or a later first hit scores no more. For `real` they beat the bound of the
    contact window measured at the ball centre (rise 0.40 m: 105.1 per 60 s) and T / C."""
    task = TaskConfig.preset(preset)
    rise = task.min_rise + 1e-6  # the apex 1 um above the window's bottom (no rounding at its edge)
    first_hit = torch.tensor([1e-4, 0.005, 0.0101, 0.0199, 1e-4], dtype=torch.float64)  # inside the first step
    rises = torch.tensor([rise] * 4 + [rise + 0.05], dtype=torch.float64)
    counted = _counted_successes(task, 60.0, first_hit, rises)
    for seconds in (10.0, 20.0, 33.3, 60.0):
        got = counted[int(round(seconds / task.control_dt)) - 1]
        bound = task.cycle_limited_max_hits(seconds)
        assert int(got.max()) <= bound, (preset, seconds, got.tolist(), bound)
        assert int(got[0]) > bound - 1.0 - 1e-3, (preset, seconds, got.tolist(), bound)
        assert bool((got[1:4] <= got[0]).all()) and int(got[4]) <= int(got[0])
    if preset == "real":
        assert int(got[0]) == 108  # 60 s
        assert int(got[0]) > 60.0 / (2.0 * math.sqrt(2.0 * 0.4 / 9.81)) + 1  # 105.1: the rise from the contact point
        assert int(got[0]) > 60.0 / task.min_cycle_time  # 107.8: T / C (the first hit needs only half a cycle)


def test_drag_lengthens_the_cycle():
    """The bound is drag-free: with the ball's quadratic drag a full cycle (fall from the apex to the contact
    and rise back) is longer, for the task's ball and a 5 g one (closed forms of the drag-affected flight)."""
    from jugglerl.params import drag_k

    task = TaskConfig.preset("real")
    g, h, ball = task.sim.quad.gravity, task.min_rise, task.sim.ball
    for mass in (ball.mass, 0.005):
        k = drag_k(mass, ball.radius, ball.drag_coefficient, ball.air_density)
        c = math.sqrt(g * k)
        up = math.atan(math.sqrt(math.expm1(2.0 * k * h))) / c
        down = math.acosh(math.exp(k * h)) / c
        assert up + down > task.min_cycle_time
        assert up > 0.99 * task.min_cycle_time / 2  # the first rise: under 1 % shorter than drag-free


def test_bad_config_values():
    with pytest.raises(ValueError, match="contact_window"):
        TaskConfig(contact_window=(1.2, 0.8))
    with pytest.raises(ValueError, match="more than the ball radius"):
        TaskConfig(apex_window=(1.21, 1.85))  # above the contact window's top, not above the ball centre there
    assert TaskConfig(apex_window=(1.23, 1.85)).min_rise == pytest.approx(0.01)
    with pytest.raises(ValueError, match="restitution"):
        TaskConfig(dr=DomainRandomization(restitution=(0.5, 1.5)))
    with pytest.raises(ValueError, match="ball_z"):
        TaskConfig(dr=DomainRandomization(ball_z=(2.0,)))


def test_unchanged_overrides_are_reported() -> None:
    from jugglerl.task.overrides import unchanged_overrides
    from jugglerl.training.config import RECIPES

    task = TaskConfig.preset("paper-sim")
    recipe = list(RECIPES["adaptive"])
    assert "dr.ball_xy=-0.12,0.12" in recipe
    extra = ["dr.ball_xy=-0.12,0.12", "rewards.near_miss=50", "rewards.near_miss=50", "dr.ball_xy=-0.16,0.16"]
    assert unchanged_overrides(task, recipe, extra) == ["dr.ball_xy=-0.12,0.12", "rewards.near_miss=50"]
    assert unchanged_overrides(task, [], ["episode_length=500"]) == ["episode_length=500"]  # the default


def test_short_drop_mixture_draws_the_stated_share_and_is_off_by_default() -> None:
    import torch

    from jugglerl.task.overrides import apply_task_overrides
    from jugglerl.task.step import sample_initial_state

    base = TaskConfig.preset("paper-sim")
    task = apply_task_overrides(base, ["dr.ball_z=3.0,4.5", "dr.ball_z_short=1.5,2.0", "dr.ball_z_short_prob=0.25"])
    n = 20000
    z = sample_initial_state(task, n, torch.Generator().manual_seed(0), torch.device("cpu")).ball_pos[:, 2]
    short = z < 2.5
    assert abs(float(short.float().mean()) - 0.25) < 0.02  # binomial std 0.003
    assert float(z[short].min()) >= 1.5 and float(z[short].max()) <= 2.0
    assert float(z[~short].min()) >= 3.0 and float(z[~short].max()) <= 4.5
    # off (the default): the random stream and every field are those of the plain config
    plain = apply_task_overrides(base, ["dr.ball_z=3.0,4.5"])
    off = apply_task_overrides(plain, ["dr.ball_z_short=1.5,2.0"])
    a = sample_initial_state(plain, 64, torch.Generator().manual_seed(1), torch.device("cpu"))
    b = sample_initial_state(off, 64, torch.Generator().manual_seed(1), torch.device("cpu"))
    assert torch.equal(a.ball_pos, b.ball_pos) and torch.equal(a.pos, b.pos)
    # on: only the release heights change, every other field keeps its draw
    c = sample_initial_state(task, 64, torch.Generator().manual_seed(1), torch.device("cpu"))
    assert torch.equal(a.ball_pos[:, :2], c.ball_pos[:, :2]) and torch.equal(a.pos, c.pos)
    assert torch.equal(a.e_sweet, c.e_sweet)
    assert not torch.equal(a.ball_pos[:, 2], c.ball_pos[:, 2])
    # a fixed release (eval's --release-height clears dr.ball_z) ignores the mixture
    fixed = apply_task_overrides(task, ["dr.ball_z=", "release_height=3.5"])
    z_fixed = sample_initial_state(fixed, 64, torch.Generator().manual_seed(2), torch.device("cpu")).ball_pos[:, 2]
    assert torch.all(z_fixed == 3.5)


def test_short_drop_mixture_bad_values() -> None:
    from jugglerl.task.overrides import apply_task_overrides

    base = TaskConfig.preset("paper-sim")
    for bad in (["dr.ball_z_short_prob=1.5"], ["dr.ball_z_short_prob=-0.1"], ["dr.ball_z_short_prob=0.5"],
                ["dr.ball_z_short=2.5,1.5", "dr.ball_z_short_prob=0.5"]):
        with pytest.raises(ValueError, match="ball_z_short"):
            apply_task_overrides(base, bad)


def test_low_restitution_mixture_draws_from_both_ranges() -> None:
    import torch

    from jugglerl.registry import make_task
    from jugglerl.task.overrides import apply_task_overrides
    from jugglerl.task.step import sample_initial_state

    base = TaskConfig.preset("real")
    task = apply_task_overrides(base, ["dr.restitution_low=0.55,0.7", "dr.restitution_low_prob=0.2"])
    e = sample_initial_state(task, 20000, torch.Generator().manual_seed(0), torch.device("cpu")).e_sweet
    low = e < 0.72
    assert abs(float(low.float().mean()) - 0.2) < 0.02  # binomial std 0.003
    assert float(e[low].min()) >= 0.55 and float(e[low].max()) <= 0.7
    lo, hi = base.dr.restitution
    assert float(e[~low].min()) >= lo and float(e[~low].max()) <= hi
    # off (the default): the random stream and every field are those of the plain config
    off = apply_task_overrides(base, ["dr.restitution_low=0.55,0.7"])
    a = sample_initial_state(base, 64, torch.Generator().manual_seed(1), torch.device("cpu"))
    b = sample_initial_state(off, 64, torch.Generator().manual_seed(1), torch.device("cpu"))
    assert torch.equal(a.e_sweet, b.e_sweet) and torch.equal(a.ball_pos, b.ball_pos)
    # on: only the restitutions change, every other field keeps its draw
    c = sample_initial_state(task, 64, torch.Generator().manual_seed(1), torch.device("cpu"))
    assert torch.equal(a.ball_pos, c.ball_pos) and torch.equal(a.pos, c.pos)
    assert not torch.equal(a.e_sweet, c.e_sweet)
    # both mixtures on: the release heights are those of the short-drop mixture alone
    both = apply_task_overrides(task, ["dr.ball_z_short=1.5,1.6", "dr.ball_z_short_prob=0.5"])
    short = apply_task_overrides(base, ["dr.ball_z_short=1.5,1.6", "dr.ball_z_short_prob=0.5"])
    d = sample_initial_state(both, 64, torch.Generator().manual_seed(1), torch.device("cpu"))
    s = sample_initial_state(short, 64, torch.Generator().manual_seed(1), torch.device("cpu"))
    assert torch.equal(d.ball_pos, s.ball_pos)
    # a fixed restitution (eval's --restitution clears dr.restitution) ignores the mixture
    fixed = make_task("real", restitution=0.8, overrides=["dr.restitution_low=0.55,0.7",
                                                           "dr.restitution_low_prob=0.5"])
    e_fixed = sample_initial_state(fixed, 64, torch.Generator().manual_seed(2), torch.device("cpu")).e_sweet
    assert torch.all(e_fixed == 0.8)


def test_low_restitution_mixture_bad_values() -> None:
    from jugglerl.task.overrides import apply_task_overrides

    base = TaskConfig.preset("real")
    for bad in (["dr.restitution_low_prob=1.5"], ["dr.restitution_low_prob=nan"], ["dr.restitution_low_prob=0.5"],
                ["dr.restitution_low=0.7,0.6", "dr.restitution_low_prob=0.5"],
                ["dr.restitution_low=-0.1,0.6", "dr.restitution_low_prob=0.5"],
                ["dr.restitution_low=0.6,1.5"]):
        with pytest.raises(ValueError, match="restitution_low"):
            apply_task_overrides(base, bad)


def test_mixture_start_is_a_curriculum_over_the_envs_control_steps() -> None:
    import torch

    from jugglerl.task.env import JuggleEnv
    from jugglerl.task.overrides import apply_task_overrides
    from jugglerl.task.step import sample_initial_state

    base = TaskConfig.preset("real")
    mix = apply_task_overrides(base, ["dr.ball_z_short=2.5,2.8", "dr.ball_z_short_prob=0.5"])
    late = apply_task_overrides(mix, ["dr.ball_z_short_start=3"])

    def draw(cfg: TaskConfig, step: int | None):
        return sample_initial_state(cfg, 256, torch.Generator().manual_seed(4), torch.device("cpu"), control_step=step)

    plain, on = draw(base, None), draw(mix, None)
    assert float(on.ball_pos[:, 2].max()) >= 2.5  # the mixture draws (p = 0.5 of 256)
    # before its start: the main range only, every field as without the mixture (the coin is still tossed,
    # so the draws after it are those of the mixture's config)
    before = draw(late, 2)
    assert float(before.ball_pos[:, 2].max()) <= base.dr.ball_z[1]
    assert torch.equal(before.ball_pos, plain.ball_pos) and torch.equal(before.e_sweet, plain.e_sweet)
    # from its start on (and with no step given: evaluation, the twin): the mixture's draws exactly
    for step in (3, 10_000, None):
        assert torch.equal(draw(late, step).ball_pos, on.ball_pos)
    # the env counts its steps and hands them to every reset
    env = JuggleEnv(late, 64, seed=0)
    assert env.control_steps == 0 and float(env.state.ball_pos[:, 2].max()) <= base.dr.ball_z[1]
    hover = env.hover_action.expand(64, -1)
    for _ in range(2):
        env.step(hover)
    assert env.control_steps == 2
    env.control_steps = 3  # past the start (what a resumed run sets): resets draw the mixture
    env.reset()
    assert float(env.state.ball_pos[:, 2].max()) >= 2.5


def test_mixture_start_bad_values() -> None:
    from jugglerl.task.overrides import apply_task_overrides

    base = TaskConfig.preset("real")
    for bad in ("-1", "1.5", "nan", "inf", "true"):
        with pytest.raises(ValueError, match="ball_z_short_start"):
            apply_task_overrides(base, [f"dr.ball_z_short_start={bad}"])
    with pytest.raises(ValueError, match="restitution_low_start"):
        apply_task_overrides(base, ["dr.restitution_low_start=-5"])
