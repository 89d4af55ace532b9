from dataclasses import replace

import pytest

from jugglerl.twin.config import (
    BASELINE_LATENCY_QUANTILES_S,
    LCP_LATENCY_QUANTILES_S,
    TWIN_PRESETS,
    SensingEffects,
    TwinConfig,
    dump_twin_config,
    load_twin,
    load_twin_config,
    sample_latency,
    twin_preset,
    with_changes,
)


def test_presets_and_switches():
    paper, ideal = twin_preset("paper"), twin_preset("ideal")
    assert paper == TwinConfig()
    for g in ("racket", "vehicle", "battery", "sensing", "transport"):
        assert getattr(paper, g).enabled and not getattr(ideal, g).enabled
    with pytest.raises(ValueError, match="valid: ideal, paper"):
        twin_preset("nope")


def test_yaml_round_trip_and_overrides(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text(dump_twin_config(twin_preset("paper")))
    assert load_twin_config(f) == twin_preset("paper")
    f.write_text("preset: ideal\nbattery: {enabled: true, flight_time_s: 100}\ntransport:\n  kind: baseline\n")
    cfg = load_twin_config(f)
    assert cfg.battery.enabled and cfg.battery.flight_time_s == 100 and not cfg.sensing.enabled
    assert cfg.transport.quantiles() == BASELINE_LATENCY_QUANTILES_S
    assert cfg.trial_limit_s() == 100


def test_estimator_mocap_delay_round_trip(tmp_path):
    cfg = with_changes(twin_preset("paper"), sensing={"mocap_latency_s": 0.015, "estimator_mocap_delay_s": 0.015})
    f = tmp_path / "t.yaml"
    f.write_text(dump_twin_config(cfg))
    assert load_twin_config(f) == cfg and load_twin_config(f).sensing.estimator_mocap_delay_s == 0.015
    f.write_text("sensing: {mocap_latency_s: 0.015}\n")  # the estimators are told no delay unless set
    assert load_twin_config(f).sensing.estimator_mocap_delay_s == 0.0
    for bad in (-0.001, float("nan"), 0.25):
        with pytest.raises(ValueError, match=r"^SensingEffects\.estimator_mocap_delay_s must be .*\[0, 0\.2\]"):
            SensingEffects(estimator_mocap_delay_s=bad)


@pytest.mark.parametrize("text, match", [("racket: {sweet_radiuss: 0.1}\n", "sweet_radiuss"),
                                         ("transport: {kind: tcp}\n", "TransportEffects.kind"),
                                         ("battery: {thrust_sag: 0.9}\n", "thrust_sag"),
                                         ("sensing: {estimator_mocap_delay_s: 0.5}\n",
                                          "SensingEffects.estimator_mocap_delay_s"),
                                         ("sensing: {mocap_latency_s: inf}\n",
                                          r"sensing\.mocap_latency_s must be a number \(got 'inf'; YAML writes "
                                          r"infinity and not-a-number as \.inf and \.nan\)"),
                                         ("safety: {brake_acc: fast}\n", r"safety\.brake_acc must be a number"),
                                         ("racket: {enabled: 1}\n", r"racket\.enabled must be true or false")])
def test_yaml_errors_name_the_field(tmp_path, text, match):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_twin_config(f)


def test_latency_samples_follow_the_table():
    import numpy as np

    u = np.random.default_rng(0).random(20000)
    for table in (LCP_LATENCY_QUANTILES_S, BASELINE_LATENCY_QUANTILES_S):
        s = np.array([sample_latency(table, float(x)) for x in u])
        assert np.percentile(s, 50) == pytest.approx(table[1][1], rel=0.1)
        assert np.percentile(s, 99) == pytest.approx(table[2][1], rel=0.15)
        assert s.max() <= table[-1][1]


def test_battery_model():
    b = TwinConfig().battery
    assert b.thrust_scale(0.0) == 1.0
    assert b.thrust_scale(b.flight_time_s) == pytest.approx(1.0 - b.thrust_sag)
    assert b.thrust_scale(b.flight_time_s / 2) == pytest.approx(1.0 - b.thrust_sag / 2)


def test_load_twin_takes_a_preset_name_or_a_yaml_file(tmp_path):
    for name in TWIN_PRESETS:
        assert load_twin(name) == twin_preset(name)
    cfg = replace(twin_preset("paper"), trial_cap_s=12.0)
    path = tmp_path / "mine.yaml"
    path.write_text(dump_twin_config(cfg))
    assert load_twin(str(path)) == cfg
    with pytest.raises(ValueError, match="--twin: unknown preset 'nope'; valid: ideal, paper or a YAML file"):
        load_twin("nope")
    with pytest.raises(FileNotFoundError):
        load_twin(str(tmp_path / "absent.yaml"))


@pytest.mark.parametrize("case", ["billion-laughs", "2MB", "directory", "truncated"])
def test_hostile_twin_files_are_one_line_errors(tmp_path, capsys, case):
    """``experiment --twin``: an alias bomb fails at once in bounded memory; a 2 MB file, a directory and a
    truncated file are one line naming the file (and the YAML error's line)."""
    from jugglerl.cli import main
    from tests.yaml_files import bad_yaml_files, bounded

    path, message = bad_yaml_files(tmp_path / "in", "transport", "latency_quantiles_s")[case]
    out = tmp_path / "exp"

    def argv(twin):
        return ["experiment", "real-world", "--twin", str(twin), "--trials", "1", "--no-progress", "--out", str(out)]

    assert main(argv(tmp_path / "missing.yaml")) == 2  # imports what the command needs, outside the bound
    capsys.readouterr()
    with bounded(seconds=10, megabytes=100):
        code = main(argv(path))
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith(f"jugglerl experiment: error: twin config file {path}") and message in err, err
    assert "\n" not in err and not out.exists()
