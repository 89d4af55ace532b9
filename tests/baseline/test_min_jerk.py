"""Minimum-jerk primitive: end states, analytic cost, feasibility check."""

import math

import pytest
import torch

from jugglerl.baseline.min_jerk import FeasibilityLimits, feasible, input_profile, min_jerk

D = torch.float64


def _states(b: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    r = lambda: torch.randn(b, 3, generator=g, dtype=D)  # noqa: E731
    return r(), r(), r(), 0.3 + torch.rand(b, generator=g, dtype=D), r(), r(), r()


def test_reaches_fixed_end_states_exactly():
    p0, v0, a0, t, pe, ve, ae = _states(64)
    traj = min_jerk(p0, v0, a0, t, pe, ve, ae)
    assert torch.allclose(traj.position(0.0), p0) and torch.allclose(traj.velocity(0.0), v0)
    assert torch.allclose(traj.acceleration(0.0), a0)
    assert torch.allclose(traj.position(t), pe, atol=1e-10)
    assert torch.allclose(traj.velocity(t), ve, atol=1e-10)
    assert torch.allclose(traj.acceleration(t), ae, atol=1e-10)


def test_free_end_states_satisfy_the_optimality_conditions():
    p0, v0, a0, t, pe, ve, _ = _states(64, seed=1)
    pv = min_jerk(p0, v0, a0, t, pe, ve)
    assert torch.allclose(pv.position(t), pe, atol=1e-10) and torch.allclose(pv.velocity(t), ve, atol=1e-10)
    t1 = t.unsqueeze(-1)
    jerk_end = pv.alpha * t1 * t1 / 2 + pv.beta * t1 + pv.gamma
    assert torch.allclose(jerk_end, torch.zeros_like(jerk_end), atol=1e-8)  # free a(T): j(T) = 0
    p = min_jerk(p0, v0, a0, t, pe)
    assert torch.allclose(p.position(t), pe, atol=1e-10)
    assert torch.allclose(p.alpha * t1 + p.beta, torch.zeros_like(p.beta), atol=1e-8)  # free v(T): j'(T) = 0
    # freeing an end state can only lower the optimal cost
    full = min_jerk(p0, v0, a0, t, pe, ve, _)
    assert bool((p.cost() <= pv.cost() + 1e-9).all()) and bool((pv.cost() <= full.cost() + 1e-9).all())


def test_cost_matches_numerical_integral():
    p0, v0, a0, t, pe, ve, ae = _states(16, seed=2)
    traj = min_jerk(p0, v0, a0, t, pe, ve, ae)
    s = torch.linspace(0.0, 1.0, 4001, dtype=D)
    times = t.unsqueeze(-1) * s  # (B, S)
    j2 = torch.stack([traj.jerk(times[:, i]).pow(2).sum(-1) for i in range(times.shape[1])], -1)
    numeric = torch.trapezoid(j2, times, dim=-1) / t
    assert torch.allclose(traj.cost(), numeric, rtol=1e-6)


def test_any_perturbation_of_the_jerk_costs_more():
    """Optimality: adding a jerk profile that keeps the end states (a polynomial vanishing to 3rd order
    at both ends, here t^3 (T - t)^3 differentiated 3 times) raises the numerical cost."""
    p0, v0, a0, t, pe, ve, ae = _states(1, seed=3)
    traj = min_jerk(p0, v0, a0, t, pe, ve, ae)
    tt = float(t)
    s = torch.linspace(0.0, tt, 4001, dtype=D)
    base = torch.stack([traj.jerk(torch.tensor([x], dtype=D))[0] for x in s])
    poly = torch.tensor([0, 0, 0, tt**3, -3 * tt**2, 3 * tt, -1], dtype=D)  # t^3 (T - t)^3 coefficients
    d3 = torch.tensor([math.factorial(k) / math.factorial(k - 3) * poly[k] for k in range(3, 7)], dtype=D)
    bump = sum(d3[i] * s**i for i in range(4))
    for eps in (1e-2, -1e-2):
        cost = torch.trapezoid((base + eps * bump.unsqueeze(-1)).pow(2).sum(-1), s)
        assert float(cost) > float(torch.trapezoid(base.pow(2).sum(-1), s))


def test_feasibility_rejects_thrust_and_rate_violations():
    z = torch.zeros(1, 3, dtype=D)
    hover = z.clone()
    lim = FeasibilityLimits(thrust_min=1.0, thrust_max=14.0, rate_max=3.0, samples=11)
    gentle = min_jerk(hover, z, z, torch.tensor([1.0], dtype=D), torch.tensor([[0.05, 0.0, 0.05]], dtype=D), z, z)
    ok, viol = feasible(gentle, lim)
    assert bool(ok) and float(viol) == 0.0
    # 0.5 m up in 0.5 s: peak acceleration 5.77 * 0.5 / 0.25 = 11.5 m/s^2 -> thrust 21 m/s^2 > 14
    climb = min_jerk(hover, z, z, torch.tensor([0.5], dtype=D), torch.tensor([[0.0, 0.0, 0.5]], dtype=D), z, z)
    f, _ = input_profile(climb, 11, 9.81)
    assert float(f.max()) > 14.0
    ok, viol = feasible(climb, lim)
    assert not bool(ok) and float(viol) > 0
    # 0.3 m sideways in 0.5 s: initial jerk 60 * 0.3 / 0.125 = 144 m/s^3 -> rate 14.7 rad/s > 3
    swing = min_jerk(hover, z, z, torch.tensor([0.5], dtype=D), torch.tensor([[0.3, 0.0, 0.0]], dtype=D), z, z)
    f, rate = input_profile(swing, 11, 9.81)
    assert float(f.max()) < 14.0 and float(rate.max()) > 3.0
    assert not bool(feasible(swing, lim)[0])


def test_rate_formula_matches_finite_differences_of_the_thrust_axis():
    p0, v0, a0, t, pe, ve, ae = _states(4, seed=4)
    traj = min_jerk(p0, v0, 0.3 * a0, t, 0.1 * pe, 0.1 * ve, 0.3 * ae)
    _, rate = input_profile(traj, 5, 9.81)
    g = torch.tensor([0.0, 0.0, 9.81], dtype=D)
    for i, s in enumerate(torch.linspace(0.0, 1.0, 5, dtype=D)[1:-1], start=1):
        h = 1e-6
        z = [(traj.acceleration(t * (s + d)) + g) for d in (-h, h)]
        z = [x / x.norm(dim=-1, keepdim=True) for x in z]
        numeric = (z[1] - z[0]).norm(dim=-1) / (2 * h * t)
        assert torch.allclose(rate[:, i], numeric, rtol=1e-4)


def test_bad_input_raises():
    z = torch.zeros(1, 3, dtype=D)
    with pytest.raises(ValueError, match="duration"):
        min_jerk(z, z, z, torch.zeros(1, dtype=D), z, z, z)
    with pytest.raises(ValueError, match="a_end"):
        min_jerk(z, z, z, torch.ones(1, dtype=D), z, None, z)
    with pytest.raises(ValueError, match="thrust_min"):
        FeasibilityLimits(thrust_min=20.0, thrust_max=14.0)
