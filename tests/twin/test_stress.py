import json
from dataclasses import replace

import numpy as np
import pytest

from jugglerl.cli import main
from jugglerl.twin import stress
from jugglerl.twin.config import twin_preset, with_changes
from jugglerl.twin.stress import AXES, changes, check_axes, envelope_points, run_stress, variant

PAPER = twin_preset("paper")

EXPECTED = {
    ("mocap_latency_ms", 10): {"sensing.mocap_latency_s": 0.010},
    ("compute_latency_ms", 2.5): {"transport.compute_s": 0.9e-3 + 2.5e-3},
    ("command_latency_ms", 5): {"transport.command_latency_s": 82e-6 + 5e-3},
    ("loop_latency_ms", 10): {"sensing.mocap_latency_s": 0.010, "sensing.mocap_latency_jitter_s": 2e-3,
                              "transport.compute_jitter_s": 1e-3},
    ("loop_latency_ms", 18): {"sensing.mocap_latency_s": 0.015, "transport.compute_s": 0.9e-3 + 1.5e-3,
                              "transport.command_latency_s": 82e-6 + 1.5e-3, "sensing.mocap_latency_jitter_s": 2e-3,
                              "transport.compute_jitter_s": 1e-3},
    ("loop_latency_ms", 25): {"sensing.mocap_latency_s": 0.015, "transport.compute_s": 0.9e-3 + 5e-3,
                              "transport.command_latency_s": 82e-6 + 5e-3, "sensing.mocap_latency_jitter_s": 2e-3,
                              "transport.compute_jitter_s": 1e-3},
    ("mocap_jitter_ms", 5): {"sensing.mocap_latency_jitter_s": 5e-3},
    ("compute_jitter_ms", 2): {"transport.compute_jitter_s": 2e-3},
    ("racket_e_sweet", 0.88): {"racket.e_sweet_measured": 0.88},
    ("racket_e_outer", 0.58): {"racket.e_outer_measured": 0.58},
    ("racket_tilt_deg", 3): {"racket.normal_tilt_deg": 3.0},
    ("dropout_pct", 10): {"sensing.mocap_dropout": 0.10, "sensing.ball_dropout": 0.10},
    ("position_noise_mm", 3): {"sensing.mocap_pos_sigma": 3e-3, "sensing.ball_marker_sigma": 3e-3},
    ("rotor_lag_pct", -25): {"vehicle.motor_time_constant_scale": 0.75},
    ("thrust_spread_pct", 8): {"vehicle.thrust_spread_pattern": 0.08},
    ("mass_pct", 5): {"vehicle.mass_scale": 1.05},
    ("battery_sag_pct", 20): {"battery.thrust_sag": 0.20},
    ("ball_mass_g", 5): {"task.sim.ball.mass": 0.005},
}
"""(axis, point) -> the twin fields it changes relative to the paper preset."""

PRESET_POINTS = {"mocap_latency_ms": 0, "compute_latency_ms": 0, "command_latency_ms": 0, "loop_latency_ms": 0,
                 "mocap_jitter_ms": 0, "compute_jitter_ms": 0, "racket_e_sweet": 0.82, "racket_e_outer": 0.64,
                 "racket_tilt_deg": 1, "position_noise_mm": 1, "rotor_lag_pct": 0, "thrust_spread_pct": 0,
                 "mass_pct": 0, "battery_sag_pct": 10, "ball_mass_g": 47.2}
"""The point of each axis equal to the paper preset's own value (dropout_pct has none: the preset's drone and
ball dropouts differ, 1 % and 2 %)."""


def test_unknown_axis_is_refused_with_the_list():
    with pytest.raises(ValueError, match="unknown stress axis 'nope'; valid: mocap_latency_ms, ") as exc:
        check_axes(["racket_tilt_deg", "nope"])
    assert all(name in str(exc.value) for name in AXES)
    with pytest.raises(ValueError, match="unknown stress axis"):
        run_stress(axes=["nope"])
    with pytest.raises(ValueError, match="unknown stress axis"):
        variant(PAPER, {"nope": 1.0})


def test_every_axis_is_covered_and_its_default_points_build_valid_twins():
    assert {a for a, _ in EXPECTED} == set(AXES)
    assert set(PRESET_POINTS) == set(AXES) - {"dropout_pct"}
    for name, axis in AXES.items():
        for x in axis.points:
            v = axis.apply((PAPER, None), x)
            assert set(changes(PAPER, v)) <= set(axis.fields), (name, x)
            assert v[0].sensing.estimator_mocap_delay_s == PAPER.sensing.estimator_mocap_delay_s  # not told


@pytest.mark.parametrize(("axis", "x"), list(EXPECTED), ids=[f"{a}={x}" for a, x in EXPECTED])
def test_a_point_sets_its_twin_fields(axis, x):
    got = changes(PAPER, AXES[axis].apply((PAPER, None), x))
    want = EXPECTED[(axis, x)]
    assert set(got) == set(want)
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k


@pytest.mark.parametrize("axis", list(PRESET_POINTS))
def test_the_preset_s_own_value_gives_the_preset(axis):
    assert AXES[axis].apply((PAPER, None), PRESET_POINTS[axis]) == (PAPER, None)


def test_latency_axes_add_to_the_base_twin():
    base = with_changes(PAPER, sensing={"mocap_latency_s": 0.004}, transport={"compute_s": 0.002})
    assert AXES["mocap_latency_ms"].apply((base, None), 5)[0].sensing.mocap_latency_s == pytest.approx(0.009)
    assert AXES["compute_latency_ms"].apply((base, None), 0)[0] == base


def test_envelope_twins_lie_inside_the_envelope_and_follow_the_seed():
    a, b = envelope_points(5, 3), envelope_points(5, 3)
    assert a == b and a != envelope_points(5, 4) and len(a) == 5
    for d in a:
        for name, (lo, hi) in stress.ENVELOPE.items():
            assert lo <= d[name] <= hi
        assert d["compute_latency_ms"] == d["command_latency_ms"] <= 5.0
        tw, ball = variant(PAPER, d)
        assert ball is None
        extra = (tw.sensing.mocap_latency_s + tw.transport.compute_s + tw.transport.command_latency_s
                 - PAPER.transport.compute_s - PAPER.transport.command_latency_s)
        assert 0 <= extra <= 0.025 + 1e-12
        assert tw.sensing.mocap_latency_jitter_s == 2e-3 and tw.transport.compute_jitter_s == 1e-3


def _fake_point(calls):
    def run_point(twin, ball_mass_kg, controller, trials, seed, policy):
        calls.append((twin.racket.normal_tilt_deg, controller))
        hits = [int(10 - 2 * twin.racket.normal_tilt_deg) + (controller == "mbpp")] * trials
        ends = ["drone_out" if twin.racket.normal_tilt_deg > 2 else "trial_cap"] * trials
        latched = {"box": trials} if twin.racket.normal_tilt_deg > 2 else {}
        result = {"settings": {s: {"trials": hits, "mean": float(np.mean(hits)), "min": min(hits), "max": max(hits),
                                   "ends": ends, "safety_triggers": latched} for s in ("fixed", "varying")},
                  "wall_s": 0.0}
        return stress.summarise(result)
    return run_point


def test_the_cache_resumes_only_the_missing_points(tmp_path, monkeypatch):
    calls: list = []
    monkeypatch.setattr(stress, "run_point", _fake_point(calls))
    monkeypatch.setattr("jugglerl.twin.experiments.onnx_policy_file", lambda *a: "policy.onnx")
    kw = {"axes": ["racket_tilt_deg"], "trials": 2, "cap_s": 5.0, "out_dir": tmp_path}
    r1 = run_stress(points={"racket_tilt_deg": [1, 2]}, **kw)
    assert sorted(calls) == [(1.0, "mbpp"), (1.0, "policy"), (2.0, "mbpp"), (2.0, "policy")]  # 1 deg: the nominal
    pol = r1["axes"]["racket_tilt_deg"]["results"]["policy"]
    assert [p["value"] for p in pol] == [1.0, 2.0] and pol[0]["ratio"] == 1.0 and pol[1]["ratio"] == pytest.approx(0.75)
    assert r1["nominal"]["policy"]["mean"] == 8.0 and r1["nominal"]["mbpp"]["mean"] == 9.0
    # lose one point (a crash before it was written), add one: only those run
    (tmp_path / "cache" / pol[1]["key"] / "result.json").unlink()
    calls.clear()
    r2 = run_stress(points={"racket_tilt_deg": [1, 2, 3]}, **kw)
    assert sorted(calls) == [(2.0, "policy"), (3.0, "mbpp"), (3.0, "policy")]
    three = r2["axes"]["racket_tilt_deg"]["results"]["mbpp"][2]
    assert three["crashes"] == 4 and three["causes"]["drone_out"] == 4 and three["drops"] == 0
    assert three["latched"] == {"box": 4} and pol[0]["latched"] == {}
    assert "| 3 deg | mbpp | 5.0 | 5.0 | 0.56 | 4 | 0 | box 4 | drone_out 4 |" in stress.markdown(r2)
    assert r2["axes"]["racket_tilt_deg"]["results"]["policy"][:2] == pol
    calls.clear()
    assert run_stress(points={"racket_tilt_deg": [1, 2, 3]}, **kw) == r2 and calls == []
    # other trials: other points
    run_stress(points={"racket_tilt_deg": [1]}, **{**kw, "trials": 1})
    assert len(calls) == 2


def test_a_tiny_real_sweep_writes_json_md_png(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["experiment", "stress", "--axes", "racket_tilt_deg", "--points", "racket_tilt_deg=1,3",
                 "--controllers", "policy", "--trials", "1", "--cap", "3", "--out", str(out),
                 "--json", str(tmp_path / "r.json")]) == 0
    res = json.loads((tmp_path / "r.json").read_text())
    assert json.loads((out / "stress.json").read_text()) == res
    assert set(res) == {"protocol", "nominal", "axes", "envelope"}
    assert res["protocol"]["trial_cap_s"] == 3.0 and res["protocol"]["seed"] == 41
    assert list(res["nominal"]) == ["policy"]
    axis = res["axes"]["racket_tilt_deg"]
    assert axis["points"] == [1.0, 3.0] and axis["fields"] == ["racket.normal_tilt_deg"]
    p1, p3 = axis["results"]["policy"]
    assert p1["key"] == res["nominal"]["policy"]["key"] and p1["ratio"] == 1.0
    assert p3["changes"] == {"racket.normal_tilt_deg": 3.0}
    for p in (p1, p3):
        assert len(p["fixed"]["trials"]) == len(p["varying"]["trials"]) == 1
        assert sum(p["causes"].values()) == 2 and p["crashes"] == p["causes"]["drone_out"]
        assert p["mean"] == (p["fixed"]["mean"] + p["varying"]["mean"]) / 2
    md = (out / "stress.md").read_text()
    assert "## racket_tilt_deg" in md and "| 3 deg | policy |" in md
    assert (out / "stress.png").stat().st_size > 1000
    assert "stress: [" in capsys.readouterr().err


def _salts(monkeypatch):
    from jugglerl.twin.sensing import VehicleStreams

    salts: list[int] = []
    init = VehicleStreams.__init__

    def record(self, seeds, salt, *a, **k):
        salts.append(salt)
        init(self, seeds, salt, *a, **k)

    monkeypatch.setattr(VehicleStreams, "__init__", record)
    return salts


def test_jitter_draws_nothing_when_zero(monkeypatch):
    """No jitter stream exists (so no number is drawn) at jitter 0: the run is the one without the feature
    (checked against main's fixed-seed JSON when the feature was added)."""
    from jugglerl.twin.experiments import ExperimentConfig, run_experiment

    salts = _salts(monkeypatch)
    tw = replace(PAPER, trial_cap_s=1.0)
    cfg = ExperimentConfig(trials=1, seed=3)
    a, _ = run_experiment("lcp", tw, cfg)
    assert 0x717E not in salts and 0xC0DE not in salts
    jit = with_changes(tw, sensing={"mocap_latency_jitter_s": 0.02, "mocap_latency_s": 0.01},
                       transport={"compute_jitter_s": 0.01})
    b, _ = run_experiment("lcp", jit, cfg)
    assert 0x717E in salts and 0xC0DE in salts
    da, db = a["settings"]["lcp"]["details"][0], b["settings"]["lcp"]["details"][0]
    assert da != db


@pytest.mark.parametrize(("argv", "message"), [
    (["--axes", "nope"], "--axes: unknown stress axis 'nope'; valid: mocap_latency_ms, compute_latency_ms"),
    (["--axes", ","], "--axes must name at least one axis"),
    (["--points", "mocap_latency_ms"], "give AXIS=V1,V2"),
    (["--points", "mocap_latency_ms=a"], "the values must be numbers"),
    (["--points", "mocap_latency_ms=-5"], "--points mocap_latency_ms=-5: SensingEffects.mocap_latency_s"),
    (["--axes", "racket_tilt_deg", "--points", "mocap_latency_ms=1"], "not among --axes"),
    (["--controllers", "pid"], "--controllers: unknown 'pid'; valid: policy, mbpp"),
    (["--envelope", "-1"], "--envelope must be in [0, 1000]"),
])
def test_bad_stress_flags_are_one_line_errors(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(stress, "run_stress", lambda *a, **k: pytest.fail("the sweep started"))
    monkeypatch.chdir(tmp_path)
    assert main(["experiment", "stress", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("jugglerl experiment: error: ") and message in err, err
    assert list(tmp_path.iterdir()) == []


def test_stress_flags_belong_to_stress_only(capsys):
    assert main(["experiment", "real-world", "--axes", "racket_tilt_deg"]) == 2
    assert "--axes is only for 'jugglerl experiment stress'" in capsys.readouterr().err
