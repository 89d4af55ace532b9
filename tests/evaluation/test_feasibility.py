"""The restitution floor of a steady juggle: closed form, drag, and a brute-force check of the
drone's speed bound."""

import itertools
import math
from dataclasses import replace

import pytest
import torch

from jugglerl.evaluation.feasibility import drag_free_floor, max_racket_speed, racket_speed_share, restitution_floor
from jugglerl.task.config import TaskConfig

G = 9.81


def _brute_force_speed(cycle_time: float, a_max: float, segments: int = 12, levels: int = 3) -> float:
    """Largest u over piecewise-constant vertical accelerations in [-g, a_max - g] (``segments`` equal
    pieces, the first ``segments - 1`` from a grid, the last one closing the velocity) that bring the
    drone back to the same height and speed u after ``cycle_time``: an independent search of the bound."""
    tau = cycle_time / segments
    lo, hi = -G, a_max - G
    grid = [lo + (hi - lo) * i / (levels - 1) for i in range(levels)]
    best = 0.0
    for accs in itertools.product(grid, repeat=segments - 1):
        last = -sum(accs)  # velocity back to u
        if not lo - 1e-12 <= last <= hi + 1e-12:
            continue
        vel, disp = 0.0, 0.0  # velocity relative to u, displacement beyond u * t
        for a in (*accs, last):
            disp += vel * tau + 0.5 * a * tau * tau
            vel += a * tau
        best = max(best, -disp / cycle_time)  # u * T + disp = 0 (same height)
    return best


@pytest.mark.parametrize("a_max", [12.0, 15.0, 25.0])
def test_racket_speed_bound_matches_a_brute_force_search(a_max):
    cycle = 0.6
    bound = max_racket_speed(cycle, a_max, G)
    found = _brute_force_speed(cycle, a_max)
    assert found <= bound * (1 + 1e-9)  # nothing beats bang-bang
    assert found >= 0.8 * bound  # and the search gets close to it (83-93 % here)


def test_drag_free_floor_is_the_closed_form_for_every_window_pair():
    task = TaskConfig.preset("real")
    task = replace(task, sim=replace(task.sim, ball_drag=False))
    floor = restitution_floor(task)
    assert floor.e_min == pytest.approx(G / (2 * 15.0 - G), abs=1e-6)
    assert floor.e_min_drag_free == pytest.approx(0.4859, abs=1e-4)
    # drag-free, the needed share of the speed limit is (1 - e) / (1 + e) / (1 - g / a_max) anywhere
    assert racket_speed_share(task, 0.7) == pytest.approx((0.3 / 1.7) / (1 - G / 15.0), rel=1e-6)


def test_drag_raises_the_floor_and_a_light_ball_more():
    task = TaskConfig.preset("real")
    nominal = restitution_floor(task)
    light = restitution_floor(task, ball_mass=0.005)
    assert nominal.e_min_drag_free < nominal.e_min < light.e_min < 0.6
    # the most favourable pair is the shortest flight: top of the contact window, bottom of the apex window
    assert (nominal.contact_z, nominal.apex_z) == (task.contact_window[1], task.apex_window[0])
    # at e_min the racket needs exactly the thrust-limited speed
    assert racket_speed_share(task, nominal.e_min) == pytest.approx(1.0, abs=1e-6)


def test_share_falls_with_restitution_and_a_bigger_thrust_cap_lowers_the_floor():
    task = TaskConfig.preset("real")
    shares = [racket_speed_share(task, e) for e in (0.45, 0.5, 0.6, 0.7, 0.8, 0.9)]
    assert shares == sorted(shares, reverse=True)
    assert shares[0] > 1.0 > shares[1]
    stronger = replace(task, thrust_max_acc=20.0)
    assert restitution_floor(stronger).e_min < restitution_floor(task).e_min
    assert drag_free_floor(G, G) == 1.0  # cannot climb: nothing can be juggled


def test_intrinsic_meaning_needs_a_higher_coefficient():
    task = TaskConfig.preset("real")
    intrinsic = replace(task, sim=replace(task.sim, racket=replace(task.sim.racket, restitution_meaning="intrinsic")))
    a, b = restitution_floor(task), restitution_floor(intrinsic)
    assert b.e_min > a.e_min
    assert racket_speed_share(intrinsic, b.e_min) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_bad_input_is_rejected(bad):
    task = TaskConfig.preset("real")
    with pytest.raises(ValueError):
        restitution_floor(task, ball_mass=bad)
    with pytest.raises(ValueError):
        racket_speed_share(task, bad if bad != 0.0 else 1.5)
    with pytest.raises(ValueError):
        max_racket_speed(torch.tensor(0.5), bad, G)
    with pytest.raises(ValueError):
        restitution_floor(task, grid=1)
