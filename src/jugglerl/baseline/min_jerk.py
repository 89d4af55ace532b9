"""Minimum-jerk motion primitive for a quadrotor (Mueller, Hehn & D'Andrea, T-RO 2015), batched.

Derived here from the paper's problem statement. Per axis the position is driven by a triple
integrator s''' = j; minimising the cost J = (1/T) int_0^T j(t)^2 dt from a start state
(p0, v0, a0) over a fixed duration T gives (Pontryagin: costates linear/quadratic in t) a jerk that is
quadratic in time, j(t) = alpha t^2 / 2 + beta t + gamma, i.e. the 5th-order polynomial

    s(t) = alpha t^5 / 120 + beta t^4 / 24 + gamma t^3 / 6 + a0 t^2 / 2 + v0 t + p0.

With dp = pT - p0 - v0 T - a0 T^2 / 2, dv = vT - v0 - a0 T, da = aT - a0 the coefficients are

* fixed end position, velocity and acceleration ("pva"):
  alpha = 60 (T^2 da - 6 T dv + 12 dp) / T^5, beta = -24 (T^2 da - 7 T dv + 15 dp) / T^4,
  gamma = 3 (T^2 da - 8 T dv + 20 dp) / T^3
* free end acceleration ("pv"; costate condition j(T) = 0):
  alpha = 40 (8 dp - 3 T dv) / T^5, beta = 8 (9 T dv - 25 dp) / T^4, gamma = 4 (10 dp - 3 T dv) / T^3
* free end velocity and acceleration ("p"; j(T) = j'(T) = 0):
  alpha = 20 dp / T^5, beta = -20 dp / T^4, gamma = 10 dp / T^3

and the cost per axis is J = gamma^2 + beta gamma T + beta^2 T^2 / 3 + alpha gamma T^2 / 3
+ alpha beta T^3 / 4 + alpha^2 T^4 / 20; the axes add up (they decouple in this relaxation).

Input feasibility (the paper's thrust and body-rate constraints), checked at sampled times: the
mass-normalised collective thrust f = ||s'' + g e_z|| must lie in [f_min, f_max], and the roll/pitch
rate magnitude ||omega_xy|| = ||j - (j . z) z|| / f, with z = (s'' + g e_z) / f the thrust axis, must
not exceed the rate limit. (The paper bounds these by recursive interval tests; sampling is what the
controller needs at 50 Hz and is exact at the samples.)
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

END_CONSTRAINTS = ("pva", "pv", "p")
"""Which end states are fixed: position+velocity+acceleration, position+velocity, position only."""


@dataclass
class MinJerkTrajectory:
    """A batch of 3-axis minimum-jerk primitives. Leading shape B (any), last dim 3 = world x, y, z."""

    p0: torch.Tensor
    """(B, 3) start position, m."""
    v0: torch.Tensor
    """(B, 3) start velocity, m/s."""
    a0: torch.Tensor
    """(B, 3) start acceleration, m/s^2."""
    alpha: torch.Tensor
    """(B, 3) jerk coefficient of t^2 / 2, m/s^5."""
    beta: torch.Tensor
    """(B, 3) jerk coefficient of t, m/s^4."""
    gamma: torch.Tensor
    """(B, 3) initial jerk, m/s^3."""
    duration: torch.Tensor
    """(B,) duration T, s."""

    def _split(self, t: torch.Tensor | float) -> tuple[torch.Tensor, torch.Tensor]:
        """(time clamped to [0, T], time past T), both (B, 1)."""
        t = torch.as_tensor(t, dtype=self.p0.dtype, device=self.p0.device)
        t = t.expand(self.duration.shape).unsqueeze(-1)
        end = self.duration.unsqueeze(-1)
        tc = t.clamp_min(0.0).minimum(end)
        return tc, (t - end).clamp_min(0.0)

    def _acc(self, t: torch.Tensor) -> torch.Tensor:
        return ((self.alpha * t / 6 + self.beta / 2) * t + self.gamma) * t + self.a0

    def position(self, t: torch.Tensor | float) -> torch.Tensor:
        """(B, 3) position at time t ((B,) or scalar, s from the start). Beyond T the motion continues
        with the end acceleration (so look-ahead past the end stays bounded)."""
        t, past = self._split(t)
        p = (((self.alpha * t / 120 + self.beta / 24) * t + self.gamma / 6) * t + self.a0 / 2) * t * t \
            + self.v0 * t + self.p0
        v = (((self.alpha * t / 24 + self.beta / 6) * t + self.gamma / 2) * t + self.a0) * t + self.v0
        return p + v * past + 0.5 * self._acc(t) * past * past

    def velocity(self, t: torch.Tensor | float) -> torch.Tensor:
        """(B, 3) velocity at time t, m/s (constant end acceleration beyond T)."""
        t, past = self._split(t)
        v = (((self.alpha * t / 24 + self.beta / 6) * t + self.gamma / 2) * t + self.a0) * t + self.v0
        return v + self._acc(t) * past

    def acceleration(self, t: torch.Tensor | float) -> torch.Tensor:
        """(B, 3) acceleration at time t, m/s^2 (held at its end value beyond T)."""
        t, _ = self._split(t)
        return self._acc(t)

    def jerk(self, t: torch.Tensor | float) -> torch.Tensor:
        """(B, 3) jerk at time t, m/s^3 (zero beyond T)."""
        t, past = self._split(t)
        return torch.where(past > 0, 0.0, (self.alpha * t / 2 + self.beta) * t + self.gamma)

    def cost(self) -> torch.Tensor:
        """(B,) analytic cost J = (1/T) int_0^T ||j||^2 dt, summed over the three axes, m^2/s^6."""
        a, b, g = self.alpha, self.beta, self.gamma
        t = self.duration.unsqueeze(-1)
        per_axis = g * g + b * g * t + b * b * t * t / 3 + a * g * t * t / 3 + a * b * t**3 / 4 \
            + a * a * t**4 / 20
        return per_axis.sum(-1)

    def select(self, index: torch.Tensor) -> MinJerkTrajectory:
        """Pick one primitive per row: fields of shape (N, K, ...) -> (N, ...) with index (N,) in [0, K)."""
        def pick(x: torch.Tensor) -> torch.Tensor:
            idx = index.view(-1, *([1] * (x.dim() - 1))).expand(-1, 1, *x.shape[2:])
            return x.gather(1, idx).squeeze(1)
        return MinJerkTrajectory(*(pick(getattr(self, f)) for f in
                                   ("p0", "v0", "a0", "alpha", "beta", "gamma", "duration")))


def min_jerk(p0: torch.Tensor, v0: torch.Tensor, a0: torch.Tensor, duration: torch.Tensor,
             p_end: torch.Tensor, v_end: torch.Tensor | None = None, a_end: torch.Tensor | None = None,
             ) -> MinJerkTrajectory:
    """Closed-form minimum-jerk primitive from (p0, v0, a0) to the given end states in ``duration`` s.

    p0, v0, a0, p_end, v_end, a_end: (B, 3); duration: (B,) > 0. ``a_end`` None: free end
    acceleration; ``v_end`` and ``a_end`` None: free end velocity and acceleration.
    """
    if v_end is None and a_end is not None:
        raise ValueError("min_jerk: a fixed a_end needs a fixed v_end (END_CONSTRAINTS: pva, pv, p)")
    t = duration.unsqueeze(-1)
    if bool((duration <= 0).any()):
        raise ValueError("min_jerk: duration must be > 0")
    dp = p_end - p0 - v0 * t - 0.5 * a0 * t * t
    t2, t3 = t * t, t * t * t
    t4, t5 = t2 * t2, t2 * t3
    if v_end is None:
        alpha, beta, gamma = 20 * dp / t5, -20 * dp / t4, 10 * dp / t3
    else:
        dv = v_end - v0 - a0 * t
        if a_end is None:
            alpha = 40 * (8 * dp - 3 * t * dv) / t5
            beta = 8 * (9 * t * dv - 25 * dp) / t4
            gamma = 4 * (10 * dp - 3 * t * dv) / t3
        else:
            da = a_end - a0
            alpha = 60 * (t2 * da - 6 * t * dv + 12 * dp) / t5
            beta = -24 * (t2 * da - 7 * t * dv + 15 * dp) / t4
            gamma = 3 * (t2 * da - 8 * t * dv + 20 * dp) / t3
    return MinJerkTrajectory(p0, v0, a0, alpha, beta, gamma, duration)


@dataclass(frozen=True)
class FeasibilityLimits:
    """Input limits of the feasibility check (mass-normalised thrust, roll/pitch body rate)."""

    thrust_min: float = 1.0
    """Lowest allowed collective thrust acceleration, m/s^2 (keeps attitude control authority)."""
    thrust_max: float = 14.0
    """Highest allowed collective thrust acceleration, m/s^2 (the CTBR cap is 15)."""
    rate_max: float = 3.0
    """Highest allowed roll/pitch body-rate magnitude, rad/s (the CTBR cap is pi)."""
    samples: int = 5
    """Sample times per primitive (evenly spaced over [0, T], ends included)."""
    gravity: float = 9.81
    """Gravity magnitude, m/s^2."""

    def __post_init__(self) -> None:
        if not 0 <= self.thrust_min < self.thrust_max:
            raise ValueError(f"FeasibilityLimits.thrust_min must be in [0, thrust_max) (got {self.thrust_min})")
        if self.rate_max <= 0:
            raise ValueError(f"FeasibilityLimits.rate_max must be > 0 (got {self.rate_max})")
        if self.samples < 2:
            raise ValueError(f"FeasibilityLimits.samples must be >= 2 (got {self.samples})")


def input_profile(traj: MinJerkTrajectory, samples: int, gravity: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Thrust acceleration f (B, S) in m/s^2 and roll/pitch rate magnitude (B, S) in rad/s at S samples.

    With the sample times t = T s_i, s_i evenly spaced in [0, 1], acceleration and jerk are the
    time-scaled coefficients times a fixed basis: a = [a0, gamma T, beta T^2, alpha T^3] @ [1, s, s^2/2,
    s^3/6] and j = [gamma, beta T, alpha T^2] @ [1, s, s^2/2] (one small matmul each).
    """
    dtype, device = traj.p0.dtype, traj.p0.device
    s = torch.linspace(0.0, 1.0, samples, dtype=dtype, device=device)
    basis_a = torch.stack((torch.ones_like(s), s, s * s / 2, s**3 / 6))  # (4, S)
    t = traj.duration.unsqueeze(-1)
    a0 = traj.a0.clone()
    a0[..., 2] += gravity
    coef_a = torch.stack((a0, traj.gamma * t, traj.beta * t * t, traj.alpha * t**3), -1)  # (B, 3, 4)
    coef_j = torch.stack((traj.gamma, traj.beta * t, traj.alpha * t * t), -1)  # (B, 3, 3)
    acc = coef_a @ basis_a  # (B, 3, S), thrust vector per mass
    jerk = coef_j @ basis_a[:3]
    ax, ay, az = acc.unbind(-2)  # explicit sums: reductions over a size-3 dim are slow on CPU
    jx, jy, jz = jerk.unbind(-2)
    f2 = ax * ax + ay * ay + az * az
    j2 = jx * jx + jy * jy + jz * jz
    ja = jx * ax + jy * ay + jz * az
    f = f2.sqrt()
    f2c = f2.clamp_min(1e-6)
    rate = (j2 - ja * ja / f2c).clamp_min(0.0).sqrt() / f2c.sqrt()
    return f, rate


def feasible(traj: MinJerkTrajectory, limits: FeasibilityLimits) -> tuple[torch.Tensor, torch.Tensor]:
    """Sampled input feasibility. Returns (ok (B,) bool, violation (B,) >= 0, 0 where feasible).

    The violation is max over samples of the thrust excess (m/s^2) plus the rate excess (rad/s), so a
    planner can fall back to the least infeasible candidate.
    """
    f, rate = input_profile(traj, limits.samples, limits.gravity)
    thrust_excess = torch.maximum(limits.thrust_min - f, f - limits.thrust_max).clamp_min(0.0)
    rate_excess = (rate - limits.rate_max).clamp_min(0.0)
    violation = thrust_excess.amax(-1) + rate_excess.amax(-1)
    return violation <= 0, violation
