"""The bad-input list of issue 14: each becomes a one-line error, exit != 0, and nothing is written."""

from __future__ import annotations

import pytest

from jugglerl.cli import main


def _fails_cleanly(argv, capsys, *must_not_exist) -> str:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert code != 0, argv
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for p in must_not_exist:
        assert not p.exists(), p
    return err


@pytest.mark.parametrize("argv", [
    ["eval", "--seconds", "inf", "--episodes", "1"],
    ["eval", "--seconds", "nan", "--episodes", "1"],
    ["eval", "--episodes", "1000000000", "--seconds", "1"],
    ["eval", "--controller", "mbpp", "--episodes", "1000000000", "--seconds", "1"],
    ["play", "--seconds", "inf"],
    ["bench", "--steps", "0"],
    ["deploy", "run", "--policy", "p.onnx", "--state", "lcp://127.0.0.1:0", "--command", "lcp://127.0.0.1:9",
     "--no-auth", "--stale-ms", "inf"],
    ["deploy", "run", "--policy", "p.onnx", "--state", "lcp://no-such-host.invalid:9000", "--command",
     "lcp://127.0.0.1:9", "--no-auth"],
    ["deploy", "run", "--policy", "p.onnx", "--state", "lcp://0.0.0.0:9000", "--command", "lcp://127.0.0.1:9",
     "--no-auth"],
    ["deploy", "twin", "--state", "lcp://127.0.0.1:9", "--command", "lcp://127.0.0.1:0", "--no-auth",
     "--release-height", "nan"],
])
def test_bad_values_are_one_line_errors(argv, capsys):
    _fails_cleanly(argv, capsys)


@pytest.mark.parametrize("threads", ["0", "-1", "1000000000"])
@pytest.mark.parametrize("command", [
    ["eval", "--episodes", "1", "--seconds", "1"], ["bench", "--steps", "1"], ["play", "--seconds", "1", "--out"],
    ["compare", "heights", "--episodes", "1", "--out"], ["report", "--quick", "--out"],
    ["train", "--iterations", "1", "--out"],
])
def test_thread_counts_outside_the_machine_are_one_line_errors(tmp_path, capsys, command, threads):
    """A thread count must be one the machine has: 1000000000 would make torch start that many threads."""
    out = tmp_path / "out"
    argv = [*command, out] if command[-1] == "--out" else list(command)
    err = _fails_cleanly([*argv, "--threads", threads], capsys, out)
    assert "--threads must be between 1 and this machine's" in err, err


@pytest.mark.parametrize("extra", [
    ["--minutes", "nan"], ["--minutes", "inf"], ["--minutes", "0"], ["--minutes", "-1"],
    ["--iterations", "0"], ["--iterations", "-1"],
    ["--iterations", "1", "--envs", "1000000000"],
    ["--iterations", "1", "--set", "hidden_dims=0"],
    ["--iterations", "1", "--set", "entropy_coef=nan"],
    ["--iterations", "1", "--set", "learning_rate=inf"],
])
def test_train_rejects_bad_budgets_and_configs_before_writing(tmp_path, capsys, extra):
    out = tmp_path / "run"
    _fails_cleanly(["train", "--out", out, "--no-progress", *extra], capsys, out)


def test_file_arguments(tmp_path, capsys, onnx_file):
    d = tmp_path / "adir"
    d.mkdir()
    out = tmp_path / "p.onnx"
    assert "is a folder" in _fails_cleanly(["export", "--out", d], capsys)
    _fails_cleanly(["export", "--out", out, "--check", "-1"], capsys, out)
    _fails_cleanly(["sysid", "synth", "drop", "--segments", "0", "--out", tmp_path / "l.csv"], capsys,
                   tmp_path / "l.csv")
    assert "is a folder" in _fails_cleanly(
        ["deploy", "run", "--policy", onnx_file, "--state", "lcp://127.0.0.1:0", "--command", "lcp://127.0.0.1:9",
         "--no-auth", "--telemetry", d], capsys)


def test_parameter_files_are_limited(tmp_path, capsys):
    empty, bomb, big = tmp_path / "empty.yaml", tmp_path / "bomb.yaml", tmp_path / "big.yaml"
    empty.write_text("")
    bomb.write_text("".join(f'l{i}: &l{i} [{",".join([f"*l{i - 1}"] * 9)}]\n' if i else 'l0: &l0 ["x"]\n'
                            for i in range(9)))
    big.write_text("# " + "x" * (50 * 2**20) + "\n")
    for path, why in ((empty, "empty"), (bomb, "aliases"), (big, "at most")):
        assert why in _fails_cleanly(["eval", "--params", path, "--episodes", "1", "--seconds", "1"], capsys)


@pytest.fixture(scope="module")
def onnx_file(tmp_path_factory):
    from jugglerl.deploy.export import export_onnx

    path = tmp_path_factory.mktemp("onnx") / "policy.onnx"
    export_onnx("default", path, preset="real")
    return path
