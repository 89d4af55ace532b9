"""Drop tests: sweet/outer restitution within 0.02 and the sweet-spot radius within 5 mm."""

from __future__ import annotations

import numpy as np
import pytest

from jugglerl.sysid.heatmap import plot_restitution_heatmap
from jugglerl.sysid.log_format import make_log
from jugglerl.sysid.restitution import fit_restitution, fit_zones


def test_zones_from_noisy_drop_tests(synth_logs, true_params, tmp_path):
    racket = true_params.racket
    fit = fit_restitution(synth_logs["drop"], true_params)
    assert abs(fit.e_sweet - racket.e_sweet) < 0.02
    assert abs(fit.e_outer - racket.e_outer) < 0.02
    assert abs(fit.sweet_radius - racket.sweet_radius) < 0.005
    assert fit.n_sweet >= 20 and fit.n_outer >= 20  # both zones well sampled
    # per bounce: the contact radius decides the zone (up to the ~1 mm noise of the contact point)
    far = [b for b in fit.bounces if abs(b.radius - racket.sweet_radius) > 0.003]
    expected = np.array([racket.e_sweet if b.radius < racket.sweet_radius else racket.e_outer for b in far])
    assert np.max(np.abs(np.array([b.e for b in far]) - expected)) < 0.05
    png = plot_restitution_heatmap(fit, racket.outer_radius, tmp_path / "heat.png")
    assert png.stat().st_size > 10_000


def test_too_few_bounces_and_missing_racket_pose_are_refused(synth_logs, true_params):
    drop = synth_logs["drop"]
    first = drop.t < 5.0  # the first few drops only
    short = make_log(drop.t[first], {k: v[first] for k, v in drop.columns.items()}, "few.csv")
    with pytest.raises(ValueError, match=r"few.csv: found \d usable bounces .* need >= 10"):
        fit_restitution(short, true_params)
    no_pose = make_log(drop.t, {k: v for k, v in drop.columns.items() if not k.startswith("quad_q")}, "np.csv")
    with pytest.raises(ValueError, match=r"lacks column\(s\) quad_qw, quad_qx, quad_qy, quad_qz needed by sysid "
                                         r"restitution \(ball marker track and the racket \(drone\) pose\)"):
        fit_restitution(no_pose, true_params)


def test_zone_fit_finds_the_step():
    r = np.linspace(0.0, 0.1, 41)
    e = np.where(r <= 0.05, 0.8, 0.6)
    sweet, e_s, e_o, n_in = fit_zones(r, e)
    assert sweet == pytest.approx(0.05125) and n_in == 21
    assert (e_s, e_o) == pytest.approx((0.8, 0.6))
    with pytest.raises(ValueError, match="need >= 6 bounces"):
        fit_zones(r[:4], e[:4])
