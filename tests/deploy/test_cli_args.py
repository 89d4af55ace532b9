"""Every flag of every ``jugglerl deploy`` sub-command given garbage (inf, nan, 0, -1, 1e9, '', a folder, a
read-only folder, a 5000-character name, a non-UTF-8 name, a port in use...): exit 2 with one error line
naming the flag, nothing written, at once (in-process through ``jugglerl.cli.main``)."""

from __future__ import annotations

import os
import socket
import subprocess
import time

import pytest

from jugglerl.cli import main

NUMBERS = ("inf", "nan", "0", "-1", "1e9", "")
FLOAT_FLAGS = {
    "run": ("--control-hz", "--stale-ms", "--seconds", "--max-clock-offset-ms"),
    "twin": ("--seconds", "--release-height", "--time-scale", "--max-clock-offset-ms"),
    "bench": ("--seconds", "--state-hz"),
}
INT_FLAGS = {"run": ("--realtime",), "twin": ("--seed", "--realtime"), "bench": ("--repeats", "--iters", "--realtime")}
VALID_INTS = {"--realtime": {"0"}, "--seed": {"0"}}
"""Values of the int flags that are valid (off / the default seed): not garbage."""


@pytest.fixture
def files(tmp_path):
    """A policy-shaped file, a key, and the folder every output goes to."""
    policy = tmp_path / "p.onnx"
    policy.write_bytes(b"not onnx")
    out = tmp_path / "out"
    out.mkdir()
    return {"policy": str(policy), "out": out, "dir": str(tmp_path)}


def _base(cmd: str, f: dict) -> list[str]:
    out = f["out"]
    if cmd == "run":
        return ["deploy", "run", "--policy", f["policy"], "--state", "lcp://127.0.0.1:0", "--command",
                "lcp://127.0.0.1:9", "--no-auth", "--telemetry", str(out / "t.csv")]
    if cmd == "twin":
        return ["deploy", "twin", "--state", "lcp://127.0.0.1:9", "--command", "lcp://127.0.0.1:0", "--no-auth",
                "--json", str(out / "r.json")]
    if cmd == "bench":
        return ["deploy", "bench", "onnx", "--policy", f["policy"], "--json", str(out / "b.json")]
    raise AssertionError(cmd)


def _tree(root) -> set[str]:
    return {os.path.join(d, n) for d, dirs, names in os.walk(root) for n in dirs + names}


def _fails_in_one_line(argv: list[str], capsys, flag: str, roots=()) -> str:
    """``main(argv)`` exits 2 with one line naming ``flag``, quickly, and writes nothing under ``roots``."""
    before = [_tree(r) for r in roots]
    t = time.monotonic()
    try:
        rc = main(argv)
        argparse_error = False
    except SystemExit as exc:  # argparse's own refusal of a non-number (usage line + error line)
        rc, argparse_error = exc.code, True
    err = capsys.readouterr().err
    assert rc == 2, (argv, err)
    assert time.monotonic() - t < 30.0, argv  # a refusal, not a hang waiting on a socket (generous: loaded CI)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    error_lines = [ln for ln in lines if "error:" in ln]
    assert len(error_lines) == 1 and flag in error_lines[0], (argv, err)
    assert "Traceback" not in err
    if not argparse_error:
        assert len(lines) == 1, (argv, err)
    for r, b in zip(roots, before, strict=True):
        assert _tree(r) == b, f"{argv} wrote {_tree(r) - b}"
    return error_lines[0]


@pytest.mark.parametrize("cmd", sorted(FLOAT_FLAGS))
def test_every_number_flag_refuses_garbage(cmd, files, capsys):
    for flag in FLOAT_FLAGS[cmd] + INT_FLAGS[cmd]:
        for value in NUMBERS:
            if value in VALID_INTS.get(flag, ()):
                continue
            _fails_in_one_line([*_base(cmd, files), f"{flag}={value}"], capsys, flag, [files["dir"]])


def test_max_thrust_must_be_a_plausible_scale_for_the_vehicle(onnx_path, tmp_path, capsys):
    """inf or 1e9 would send thrust 0 in every command (the failsafe hover too), 1e-9 full throttle."""
    base = ["deploy", "run", "--policy", str(onnx_path), "--state", "lcp://127.0.0.1:0", "--command",
            "mavlink://127.0.0.1:9", "--no-auth", "--telemetry", str(tmp_path / "t.csv")]
    for value in (*NUMBERS, "1e-9", "1.0", "500"):
        line = _fails_in_one_line([*base, f"--max-thrust={value}"], capsys, "--max-thrust", [tmp_path])
        if value in ("1.0", "500"):  # finite, but the hover thrust would be > 0.8 or < 0.15 of it
            assert "hover" in line


@pytest.fixture
def readonly_dir(tmp_path):
    """A folder nobody can write in, root included (immutable; else mode 0555, skipped if root can still write)."""
    d = tmp_path / "ro"
    d.mkdir()
    immutable = subprocess.run(["chattr", "+i", str(d)], capture_output=True).returncode == 0
    if not immutable:
        d.chmod(0o555)
    try:
        probe = d / "probe"
        try:
            probe.touch()
            probe.unlink()
            pytest.skip("cannot make a read-only folder here")
        except OSError:
            pass
        yield d
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(d)], check=False)
        d.chmod(0o755)


BAD_PATHS = ("", "DIR", "LONG", "NON_UTF8", "READONLY", "FILE_AS_FOLDER")


def _bad_path(kind: str, f: dict, readonly) -> str:
    out = f["out"]
    if kind == "DIR":
        return str(out)
    if kind == "LONG":
        return str(out / ("x" * 5000))
    if kind == "NON_UTF8":
        return os.fsdecode(os.fsencode(str(out)) + b"/\xff\xfe.out")
    if kind == "READONLY":
        return str(readonly / "x.out")
    if kind == "FILE_AS_FOLDER":
        return f["policy"] + "/x.out"
    return kind


OUTPUTS = [("run", "--telemetry"), ("twin", "--json"), ("bench", "--json"), ("bench", "--plot"),
           ("keygen", "--out"), ("plot", "--out")]
INPUTS = [("run", "--policy"), ("run", "--key"), ("twin", "--key"), ("twin", "--twin"), ("bench", "--policy"),
          ("plot", "telemetry")]


def _with(argv: list[str], flag: str, value: str) -> list[str]:
    if flag in argv:
        i = argv.index(flag)
        return [*argv[:i + 1], value, *argv[i + 2:]]
    return [*argv, flag, value]


def _argv(cmd: str, f: dict) -> list[str]:
    if cmd == "keygen":
        return ["deploy", "keygen", "--out", str(f["out"] / "k")]
    if cmd == "plot":
        csv = f["out"].parent / "t.csv"
        csv.write_text("cycle\n")
        return ["deploy", "plot", str(csv), "--out", str(f["out"] / "p.png")]
    return _base(cmd, f)


@pytest.mark.parametrize(("cmd", "flag"), OUTPUTS)
def test_every_output_path_is_checked_before_the_work_starts(cmd, flag, files, readonly_dir, capsys):
    for kind in BAD_PATHS:
        argv = _argv(cmd, files)
        if flag == "telemetry":
            argv[2] = _bad_path(kind, files, readonly_dir)
        else:
            argv = _with(argv, flag, _bad_path(kind, files, readonly_dir))
        _fails_in_one_line(argv, capsys, flag, [files["dir"]])


@pytest.mark.parametrize(("cmd", "flag"), INPUTS)
def test_every_input_file_is_checked(cmd, flag, files, readonly_dir, capsys):
    for kind in (*BAD_PATHS, "MISSING"):
        value = str(files["out"] / "missing") if kind == "MISSING" else _bad_path(kind, files, readonly_dir)
        argv = _argv(cmd, files)
        if flag == "telemetry":
            argv[2] = value
        else:
            if flag == "--key":
                argv.remove("--no-auth")
            argv = _with(argv, flag, value)
        _fails_in_one_line(argv, capsys, flag, [files["dir"]])


def test_addresses_and_ports_are_refused_with_a_reason(files, capsys):
    run = _base("run", files)
    twin = _base("twin", files)
    cases = [
        (run + ["--allow", ""], "--allow", "empty"),
        (run + ["--allow", "0.0.0.0"], "--allow", "not a sender address"),
        (run + ["--allow", "224.0.0.1"], "--allow", "not a sender address"),
        (run + ["--allow", "::1"], "--allow", "IPv6"),
        (_with(run, "--state", "lcp://[::1]:9000"), "--state", "IPv6"),
        (_with(run, "--command", "lcp://[::1]:9000"), "--command", "IPv6"),
        (_with(run, "--command", "lcp://127.0.0.1:0"), "--command", "port 0"),
        (_with(run, "--state", "lcp://127.0.0.1:70000"), "--state", "0..65535"),
        (_with(twin, "--state", "lcp://127.0.0.1:0"), "--state", "port 0"),
        (_with(twin, "--command", "mavlink://[::1]:14540"), "--command", "IPv6"),
    ]
    for argv, flag, why in cases:
        assert why in _fails_in_one_line(argv, capsys, flag, [files["dir"]])


def test_a_port_in_use_is_one_line(onnx_path, files, capsys):
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    try:
        run = _with(_with(_base("run", files), "--policy", str(onnx_path)), "--state", f"lcp://127.0.0.1:{port}")
        assert "in use" in _fails_in_one_line(run, capsys, "--state", [files["dir"]])
        twin = _with(_base("twin", files), "--command", f"lcp://127.0.0.1:{port}")
        assert "in use" in _fails_in_one_line(twin, capsys, "--command", [files["dir"]])
    finally:
        busy.close()


def test_keygen_refuses_a_symlink_and_writes_keys_atomically_with_mode_0600(tmp_path, capsys):
    target = tmp_path / "precious"
    target.write_text("do not overwrite\n")
    link = tmp_path / "lcp.key"
    link.symlink_to(target)
    _fails_in_one_line(["deploy", "keygen", "--out", str(link), "--force"], capsys, "--out", [tmp_path])
    assert target.read_text() == "do not overwrite\n" and link.is_symlink()
    key = tmp_path / "k2"
    assert main(["deploy", "keygen", "--out", str(key)]) == 0
    first = key.read_text()
    assert main(["deploy", "keygen", "--out", str(key), "--force"]) == 0
    assert key.read_text() != first and os.stat(key).st_mode & 0o777 == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k2", "lcp.key", "precious"]  # no temporary left
    capsys.readouterr()


def test_plot_refuses_a_file_that_is_not_telemetry(tmp_path, capsys):
    for text in (b"cycle\n", b"\xff\xfe\x00garbage", b""):
        bad = tmp_path / "t.csv"
        bad.write_bytes(text)
        line = _fails_in_one_line(["deploy", "plot", str(bad), "--out", str(tmp_path / "p.png")], capsys, "t.csv",
                                  [tmp_path])
        assert "not a telemetry CSV" in line


def test_estimator_mocap_delay_is_checked_and_needs_the_twin(files, capsys):
    base = _base("twin", files)
    for value in ("inf", "nan", "-1", "1e9", "201", ""):
        _fails_in_one_line([*base, "--twin", "paper", f"--estimator-mocap-delay-ms={value}"], capsys,
                           "--estimator-mocap-delay-ms", [files["dir"]])
    line = _fails_in_one_line([*base, "--estimator-mocap-delay-ms=5"], capsys, "--estimator-mocap-delay-ms",
                              [files["dir"]])
    assert "needs --twin" in line
