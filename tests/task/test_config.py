from __future__ import annotations

import math

import pytest

from jugglerl.task.config import PRESETS, DomainRandomization, TaskConfig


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
    rise = 1.6 - 1.2
    t = 2 * math.sqrt(2 * rise / 9.81)
    assert abs(real.min_cycle_time - t) < 1e-9
    assert abs(real.cycle_limited_max_hits(60) - 60 / t) < 1e-9  # ~105 hits


def test_bad_config_values():
    with pytest.raises(ValueError, match="contact_window"):
        TaskConfig(contact_window=(1.2, 0.8))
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
