"""Ball EKF: convergence on a simulated ball track and covariance consistency (NEES)."""

import math

import pytest
import torch

from jugglerl.estimation.ball_filter import BallFilterConfig, BallKalmanFilter, ball_flight
from jugglerl.params import BallParams

K = BallParams().drag_k


def _track(n: int, seconds: float, rate: float, sigma: float, accel_sigma: float, gen: torch.Generator):
    """True ball states and noisy position measurements at ``rate`` Hz.

    The truth follows the simulator's integrator (1 ms steps) plus the filter's process-noise model:
    per measurement interval dt a kick drawn from q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per axis (the
    exact discretisation of white acceleration noise), so a consistent filter has NEES = 6 on average.
    """
    dt = 1.0 / rate
    qb = accel_sigma**2 * torch.tensor([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]], dtype=torch.float64)
    chol = torch.linalg.cholesky(qb)
    pos = torch.zeros(n, 3, dtype=torch.float64)
    pos[:, 2] = 1.0
    vel = torch.stack((0.5 * torch.randn(n, generator=gen, dtype=torch.float64),
                       0.5 * torch.randn(n, generator=gen, dtype=torch.float64),
                       6.0 + torch.rand(n, generator=gen, dtype=torch.float64)), dim=-1)
    steps = int(round(seconds * rate))
    truth, meas = [], []
    for _ in range(steps):
        pos, vel = ball_flight(pos, vel, dt, K, 9.81, max_substep=0.001)
        kick = torch.randn(n, 3, 2, generator=gen, dtype=torch.float64) @ chol.T  # (n, 3, [p, v])
        pos, vel = pos + kick[..., 0], vel + kick[..., 1]
        truth.append(torch.cat((pos, vel), -1))
        meas.append(pos + sigma * torch.randn(n, 3, generator=gen, dtype=torch.float64))
    return truth, meas


def test_converges_and_covariance_is_consistent():
    gen = torch.Generator().manual_seed(0)
    n, rate, sigma = 400, 120.0, 1e-3
    truth, meas = _track(n, 1.0, rate, sigma, 0.3, gen)
    cfg = BallFilterConfig(meas_sigma=sigma, accel_sigma=0.3, init_vel_sigma=10.0)
    kf = BallKalmanFilter(cfg, n, dtype=torch.float64)
    kf.reset(meas[0])
    nees = []
    for k in range(1, len(meas)):
        kf.predict(1.0 / rate)
        kf.update(meas[k])
        err = truth[k] - torch.cat((kf.pos, kf.vel), -1)
        nees.append((err[:, None, :] @ torch.linalg.solve(kf.cov, err[:, :, None])).squeeze())
    vel_err = (truth[-1][:, 3:] - kf.vel).norm(dim=-1)
    pos_err = (truth[-1][:, :3] - kf.pos).norm(dim=-1)
    assert float(vel_err.median()) < 0.1  # m/s (3-d), from a 10 m/s prior, after 1 s of 1 mm / 120 Hz data
    assert float(pos_err.median()) < 1.5e-3
    # consistency: the normalised estimation error squared averages the state dimension (6) when the
    # covariance matches the actual error (a 400-env mean has std ~0.2; the band leaves room for the
    # drag linearisation and the 1 ms vs 4 ms integrators)
    late = torch.stack(nees[len(nees) // 2:]).mean(0)  # per-env time average over the second half
    mean_nees = float(late.mean())
    assert 5.0 < mean_nees < 7.0, mean_nees
    # the reported std is not wildly larger than the actual error either
    v_std = kf.cov[:, 3:, 3:].diagonal(dim1=1, dim2=2).sum(-1).sqrt()
    ratio = float(vel_err.pow(2).mean().sqrt() / v_std.pow(2).mean().sqrt())
    assert 0.8 < ratio < 1.25, ratio


def test_predict_matches_drag_free_ballistics_without_drag():
    cfg = BallFilterConfig(drag_k=0.0, accel_sigma=0.0)
    kf = BallKalmanFilter(cfg, 2, dtype=torch.float64)
    kf.reset(torch.zeros(2, 3, dtype=torch.float64), vel=torch.tensor([[1.0, 0.0, 5.0], [0.0, -2.0, 3.0]],
                                                                        dtype=torch.float64))
    kf.predict(0.37)
    t = 0.37
    assert torch.allclose(kf.pos[0], torch.tensor([t, 0.0, 5 * t - 0.5 * 9.81 * t * t], dtype=torch.float64))
    assert torch.allclose(kf.vel[1], torch.tensor([0.0, -2.0, 3 - 9.81 * t], dtype=torch.float64))
    # no process noise: position variance after t with velocity std s is sigma^2 + s^2 t^2
    expected = cfg.meas_sigma**2 + cfg.init_vel_sigma**2 * t * t
    assert math.isclose(float(kf.cov[0, 2, 2]), expected, rel_tol=1e-9)


def test_masks_leave_other_rows_alone():
    kf = BallKalmanFilter(BallFilterConfig(), 3)
    kf.reset(torch.zeros(3, 3))
    kf.predict(0.02)
    before = kf.pos.clone(), kf.cov.clone()
    mask = torch.tensor([True, False, True])
    kf.update(torch.ones(3, 3), mask)
    assert torch.equal(kf.pos[1], before[0][1]) and torch.equal(kf.cov[1], before[1][1])
    assert not torch.equal(kf.pos[0], before[0][0])
    kf.reset(torch.full((3, 3), 2.0), mask=torch.tensor([False, True, False]))
    assert torch.equal(kf.pos[1], torch.full((3,), 2.0)) and torch.equal(kf.vel[1], torch.zeros(3))


def test_bad_input_raises():
    with pytest.raises(ValueError, match="meas_sigma"):
        BallFilterConfig(meas_sigma=0.0)
    kf = BallKalmanFilter(BallFilterConfig(), 2)
    with pytest.raises(ValueError, match="pos_meas"):
        kf.update(torch.zeros(3, 3))
    with pytest.raises(ValueError, match="mask"):
        kf.reset(torch.zeros(2, 3), mask=torch.ones(3, dtype=torch.bool))
