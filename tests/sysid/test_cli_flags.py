"""Every flag of every `jugglerl sysid` tool with bad values: one line `jugglerl sysid...: error: ...` naming the
flag, exit 2, nothing written, before any work (each case returns in milliseconds; none simulates or fits).

Values: inf, nan, 0, -1, 1e9 and '' for every numeric flag (the ones a flag accepts, e.g. --seed 0, are left
out); for FILE flags '', a folder, a 5000-character name, a file used as a folder, a read-only folder (outputs)
and missing files named inf, nan, ... (inputs; as output names they are ordinary file names); for the ROS 2
topic flags 0, -1, 1e9 and '' (inf and nan are valid topic names).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from jugglerl import cli
from jugglerl.cli import main
from jugglerl.commands import sysid as sysid_command
from jugglerl.sysid import limits

HOVER = ("t,quad_x,quad_y,quad_z,quad_qw,quad_qx,quad_qy,quad_qz,throttle\n0.0,0,0,1,1,0,0,0,0.5\n"
         "0.01,0,0,1,1,0,0,0,0.5\n")

BASE = {
    "thrust": ["--log", "{log}", "--step-log", "{log}", "--params", "{params}", "--out", "{w}/cal.yaml",
               "--json", "{w}/t.json"],
    "restitution": ["--log", "{log}", "--params", "{params}", "--out", "{w}/r.yaml", "--plot", "{w}/h.png",
                    "--json", "{w}/r.json"],
    "drag": ["--log", "{log}", "--params", "{params}", "--out", "{w}/d.yaml", "--json", "{w}/d.json"],
    "synth": ["hover", "--out", "{w}/s.csv", "--params", "{params}"],
    "accuracy": ["--params", "{params}", "--json", "{w}/a.json"],
    "convert": ["--log", "{log}", "--out", "{w}/c.csv"],
    "params": ["--out", "{w}/p.yaml"],
}
"""A valid command line of each tool; one flag at a time is replaced by a bad value."""

NUMERIC = {"thrust": ["--mass", "--omega-max"], "restitution": ["--outer-radius", "--min-bounces"],
           "synth": ["--segments", "--seed", "--noise", "--mocap-hz", "--dropout"], "accuracy": ["--seeds", "--noise"]}
VALID = {("synth", "--seed", "0"), ("synth", "--noise", "0"), ("synth", "--dropout", "0"), ("accuracy", "--noise", "0")}
INPUTS = {"thrust": ["--log", "--step-log", "--params"], "restitution": ["--log", "--params"],
          "drag": ["--log", "--params"], "synth": ["--params"], "accuracy": ["--params"], "convert": ["--log"]}
OUTPUTS = {"thrust": ["--out", "--json"], "restitution": ["--out", "--plot", "--json"], "drag": ["--out", "--json"],
           "synth": ["--out"], "accuracy": ["--json"], "convert": ["--out"], "params": ["--out"]}
TOPICS = ("--quad-topic", "--ball-topic", "--throttle-topic")
VALUES = ("inf", "nan", "0", "-1", "1e9", "")


def _cases() -> list[tuple[str, str, str]]:
    cases = [(tool, flag, v) for tool, flags in NUMERIC.items() for flag in flags for v in VALUES
             if (tool, flag, v) not in VALID]
    cases += [(tool, flag, v) for tool, flags in INPUTS.items() for flag in flags
              for v in (*VALUES, "<folder>", "<long>", "<file-as-folder>")]
    cases += [(tool, flag, v) for tool, flags in OUTPUTS.items() for flag in flags
              for v in ("", "<folder>", "<long>", "<file-as-folder>", "<read-only>")]
    cases += [(tool, flag, v) for tool in ("thrust", "restitution", "drag", "convert") for flag in TOPICS
              for v in ("0", "-1", "1e9", "")]
    return cases


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The inputs, a folder, and ``ro``: a folder nobody can write in, root included (immutable; else mode
    0555, and the read-only cases are skipped where root still writes in it)."""
    d = tmp_path_factory.mktemp("flags")
    (d / "hover.csv").write_text(HOVER)
    (d / "base.yaml").write_text("quad:\n  mass: 1.09\n")
    (d / "folder").mkdir()
    ro = d / "ro"
    ro.mkdir()
    immutable = subprocess.run(["chattr", "+i", str(ro)], capture_output=True).returncode == 0
    if not immutable:
        ro.chmod(0o555)
    yield d
    if immutable:
        subprocess.run(["chattr", "-i", str(ro)], check=False)
    ro.chmod(0o755)


def _writable(folder: Path) -> bool:
    try:
        (folder / "probe").touch()
    except OSError:
        return False
    (folder / "probe").unlink()
    return True


@pytest.fixture(scope="module")
def parser():
    return cli.build_parser()


def _listing(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize(("tool", "flag", "value"), _cases(), ids=[f"{t} {f} {v!r}" for t, f, v in _cases()])
def test_bad_flag_value_is_one_line_exit_2_and_writes_nothing(tool, flag, value, files, parser, tmp_path, capsys,
                                                              monkeypatch):
    monkeypatch.setattr(cli, "build_parser", lambda: parser)  # built once: parsing holds no state between calls
    monkeypatch.chdir(tmp_path)
    read_only = files / "ro"
    if value == "<read-only>" and _writable(read_only):
        pytest.skip("cannot make a read-only folder here")
    bad = {"<folder>": str(files / "folder"), "<long>": str(tmp_path / ("n" * 5000)),
           "<file-as-folder>": str(files / "base.yaml" / "x.out"), "<read-only>": str(read_only / "x.png")}
    argv = [a.format(log=files / "hover.csv", params=files / "base.yaml", w=tmp_path) for a in BASE[tool]]
    v = bad.get(value, value)
    if flag in argv:
        i = argv.index(flag)
        argv[i + 1] = v
    else:
        argv += [flag, v]
    before = _listing(tmp_path) | _listing(files)
    try:
        code = main(["sysid", tool, *argv])
    except SystemExit as exc:  # argparse: not a number, an empty path
        code = exc.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("jugglerl sysid") and ": error: " in lines[0], err
    assert flag in lines[0], err
    assert len(lines[0]) < 400, lines[0]
    assert _listing(tmp_path) | _listing(files) == before


def test_synth_sizes_are_checked_before_anything_is_allocated(tmp_path, capsys):
    out = tmp_path / "big.csv"
    assert main(["sysid", "synth", "hover", "--segments", "10000", "--mocap-hz", "2000", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--segments 10000 x 12000 samples per hover segment" in err and "at most 1000000" in err
    assert not out.exists()
    from jugglerl.sysid.synth import SynthConfig

    with pytest.raises(ValueError, match=r"rate_hz must be a finite number in \[10, 2000\] Hz"):
        SynthConfig(rate_hz=1e9)
    with pytest.raises(ValueError, match="a log holds at most 1000000"):
        SynthConfig(kind="hover", segments=5000, rate_hz=2000.0)
    with pytest.raises(ValueError, match=r"noise_m must be a finite number in \[0, 0.1\] m"):
        SynthConfig(noise_m=float("inf"))
    with pytest.raises(ValueError, match=r"quat_noise_rad must be a finite number"):
        SynthConfig(quat_noise_rad=float("nan"))
    with pytest.raises(ValueError, match=r"segment_s must be a finite number"):
        SynthConfig(segment_s=float("inf"))
    assert SynthConfig(kind="drop", segments=80).samples == 9600


def test_fit_thrust_refuses_implausible_physical_parameters():
    import numpy as np

    from jugglerl.sysid.log_format import make_log
    from jugglerl.sysid.thrust import fit_thrust

    t = np.arange(3) * 0.01
    one, zero = np.ones(3), np.zeros(3)
    hover = make_log(t, {"throttle": 0.5 * one, "quad_z": one, "quad_qw": one, "quad_qx": zero, "quad_qy": zero,
                         "quad_qz": zero})
    for mass in (1e9, 0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"mass must be a finite number in \[0.1, 10\] kg"):
            fit_thrust(hover, mass, 1356.6)
    for omega_max in (1e9, 0.0, float("inf")):
        with pytest.raises(ValueError, match=r"omega_max must be a finite number in \[100, 10000\] rad/s"):
            fit_thrust(hover, 1.09, omega_max)


def test_the_ranges_are_in_the_help_and_the_docs():
    parser = sysid_command.add_parser(__import__("argparse").ArgumentParser().add_subparsers())
    tools = next(a for a in parser._actions if a.dest == "tool").choices
    helps = {(t, a.option_strings[0]): a.help for t, p in tools.items() for a in p._actions if a.option_strings}
    assert "0.1 to 10" in helps["thrust", "--mass"] and "100 to 10000" in helps["thrust", "--omega-max"]
    assert "0.01 to 0.5" in helps["restitution", "--outer-radius"]
    assert "10 to 2000" in helps["synth", "--mocap-hz"] and "0 to 0.1" in helps["synth", "--noise"]
    docs = (Path(__file__).resolve().parents[2] / "docs" / "sysid.md").read_text()
    for text in ("0.1–10 kg", "100–10000 rad/s", "0.01–0.5 m", "10–2000 Hz"):
        assert text in docs, text
    assert limits.MASS_RANGE_KG == (0.1, 10.0) and limits.RATE_RANGE_HZ == (10.0, 2000.0)


def test_topic_names():
    from jugglerl.sysid.log_import import valid_topic

    for name in ("/quad/pose", "inf", "nan", "/vicon/ball_1/ball_1", "quad"):
        assert valid_topic(name), name
    for name in ("", "0", "-1", "1e9", "/a//b", "/a/", "/1a", "/a b", "/" + "a" * 300):
        assert not valid_topic(name), name


def test_thrust_checks_the_parameter_file_mass_too(tmp_path, capsys):
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text("quad:\n  mass: 50.0\n")
    log = tmp_path / "hover.csv"
    log.write_text(HOVER)
    assert main(["sysid", "thrust", "--log", str(log), "--params", str(heavy), "--out", str(tmp_path / "o.yaml")]) == 2
    assert "quad.mass of --params must be a finite number in [0.1, 10] kg (got 50)" in capsys.readouterr().err
    assert not (tmp_path / "o.yaml").exists()
