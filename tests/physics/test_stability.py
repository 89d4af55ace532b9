"""Long random rollouts stay finite with unit quaternions; determinism; float32 vs float64."""

from __future__ import annotations

import pytest
import torch

from jugglerl.params import SimParams
from jugglerl.physics import make_step, reset

from .helpers import F64, ctbr_from_action, drop_state, hover_command


def _random_rollout(mode: str, n: int = 4096, steps: int = 250, seed: int = 0) -> None:
    """n x steps env-steps (10^6 by default) of random or saturated (+-1) CTBR actions."""
    p = SimParams()
    gen = torch.Generator().manual_seed(seed)
    pos = torch.zeros(n, 3)
    pos[:, 2] = 1.0
    ball = pos + torch.tensor([0.0, 0.0, 0.3]) + 0.03 * torch.randn(n, 3, generator=gen)
    state = reset(p, pos, ball)
    fn = make_step(p)
    contacts = 0
    for k in range(steps):
        a = torch.rand(n, 4, generator=gen) * 2 - 1
        if mode == "extreme":
            a = a.sign()
        state, ev = fn(state, ctbr_from_action(a, p))
        if k % 25 == 24:
            contacts += int(ev.contact.sum())
            for name in ("pos", "quat", "vel", "omega", "rotor_speed", "ball_pos", "ball_vel"):
                assert torch.isfinite(getattr(state, name)).all(), name
            assert ((state.quat.norm(dim=1) - 1).abs() < 1e-5).all()
            assert (state.rotor_speed >= 0).all() and (state.rotor_speed <= p.quad.omega_max * 1.0001).all()
            assert (state.rate_integral.abs() <= p.controller.integral_limit + 1e-6).all()
            assert torch.isfinite(ev.world_position).all() and torch.isfinite(ev.relative_speed).all()
    assert contacts > 0 or mode == "extreme"


def test_random_commands_million_env_steps() -> None:
    _random_rollout("random")


def test_saturated_commands_million_env_steps() -> None:
    _random_rollout("extreme")


def test_same_seed_same_trajectory() -> None:
    def rollout(seed: int) -> list[torch.Tensor]:
        p = SimParams()
        gen = torch.Generator().manual_seed(seed)
        state = drop_state(p, 64, torch.rand(64, generator=gen, dtype=F64) * 0.5, dtype=torch.float32)
        out = []
        for _ in range(40):
            a = torch.rand(64, 4, generator=gen) * 2 - 1
            state, ev = make_step(p)(state, ctbr_from_action(a * 0.3, p))
            out += [state.pos, state.quat, state.ball_pos, ev.relative_speed]
        return out

    a, b, c = rollout(7), rollout(7), rollout(8)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(a, c, strict=True))


def test_float32_matches_float64_over_a_short_horizon() -> None:
    """0.5 s of gentle random commands with a bounce: float32 tracks float64."""
    p = SimParams()
    n = 32
    gen = torch.Generator().manual_seed(1)
    s64 = drop_state(p, n, 0.15 + 0.1 * torch.rand(n, generator=gen, dtype=F64), xy=(0.01, 0.0))
    s32 = s64.to(dtype=torch.float32)
    contacts = 0
    for _ in range(25):
        cmd = hover_command(p, n) + torch.cat(
            (0.5 * torch.randn(n, 1, generator=gen, dtype=F64), 0.2 * torch.randn(n, 3, generator=gen, dtype=F64)), 1
        )
        s64, e64 = make_step(p)(s64, cmd)
        s32, e32 = make_step(p)(s32, cmd.float())
        assert torch.equal(e64.contact, e32.contact)
        contacts += int(e64.contact.sum())
    assert contacts >= n
    # measured: ~1e-6 (drone), ~1e-5 (ball velocity after impacts)
    for name, tol in (("pos", 1e-5), ("vel", 1e-5), ("quat", 1e-5), ("omega", 2e-5), ("ball_pos", 2e-5),
                      ("ball_vel", 2e-4)):
        err = (getattr(s32, name).double() - getattr(s64, name)).abs().max()
        assert err < tol, f"{name}: {err:.2e}"


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_device_and_dtype_follow_the_inputs(dtype: torch.dtype) -> None:
    p = SimParams()
    state = drop_state(p, 3, 0.2, dtype=dtype)
    new, ev = make_step(p)(state, hover_command(p, 3, dtype))
    for name in ("pos", "quat", "vel", "omega", "rotor_speed", "ball_pos", "ball_vel", "e_sweet"):
        t = getattr(new, name)
        assert t.dtype == dtype and t.device == state.device and t.shape == getattr(state, name).shape
    assert ev.relative_speed.dtype == dtype and ev.contact.dtype == torch.bool
    assert new.pos.T.is_contiguous()  # fields are transposed views of the rows storage
    assert new.pos.reshape(-1).shape == (9,)


def test_where_selects_rows_and_keeps_the_layout() -> None:
    p = SimParams()
    a = drop_state(p, 6, 0.3)
    b, _ = make_step(p)(a, hover_command(p, 6) * 1.1)
    mask = torch.tensor([True, False, True, False, False, True])
    for first, second in ((b, a), (a, b)):
        mixed = first.where(mask, second)
        for name in ("pos", "quat", "ball_vel", "e_sweet"):
            got, x, y = getattr(mixed, name), getattr(first, name), getattr(second, name)
            assert torch.equal(got[mask], y[mask]) and torch.equal(got[~mask], x[~mask])
    assert b.where(mask, a).pos.T.is_contiguous()  # stepping the result needs no transpose


def test_outputs_are_ordinary_tensors() -> None:
    """The eager step runs in inference mode internally but returns normal tensors: they can be
    updated in place and used in autograd; inputs that require grad are differentiated through."""
    p = SimParams()
    state, ev = make_step(p)(drop_state(p, 4, 0.3, dtype=torch.float32), hover_command(p, 4, torch.float32))
    for t in (state.pos, state.quat, state.ball_vel, ev.relative_speed, ev.contact):
        assert not t.is_inference()
    state.pos[0, 2] += 1.0  # in-place works
    layer = torch.nn.Linear(3, 1)
    layer(state.ball_pos).sum().backward()  # can be saved for backward
    thrust = torch.tensor(p.quad.mass * p.quad.gravity, requires_grad=True)
    cmd = torch.cat((thrust.expand(4, 1), torch.zeros(4, 3)), 1)
    new, _ = make_step(p)(drop_state(p, 4, 5.0, dtype=torch.float32), cmd)
    new.pos[:, 2].sum().backward()
    assert thrust.grad is not None and thrust.grad > 0
    with torch.inference_mode():  # inside inference mode no copy is made
        s, _ = make_step(p)(drop_state(p, 4, 0.3, dtype=torch.float32), hover_command(p, 4, torch.float32))
        assert s.pos.is_inference()
